"""Safe hold and protective stop: the safety behaviour the simulator (and a real driver) owns.

Safe hold = gravity compensation from the robot's OWN nominal model + joint damping:
tau = g_nominal(q) - D dq. The arm stops where it is (up to model error) without motion
commands. The protective stop latches safe hold when the measured wrench exceeds a limit;
only an explicit re-enable releases it. The watchdog (``watchdog.py``) uses the same safe hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from robots.indy7 import RobotModel

Array = NDArray[np.float64]

DEFAULT_HOLD_DAMPING = (20.0, 20.0, 10.0, 4.0, 4.0, 2.0)  # [N m s/rad]


class RobotStatus(StrEnum):
    """Same words as ``schemas.robot.RobotStatus``."""

    OK = "ok"
    SAFE_HOLD = "safe_hold"
    PROTECTIVE_STOP = "protective_stop"
    FAULT = "fault"


class EventKind(StrEnum):
    """Same words as ``schemas.supervision.SafetyEventKind``."""

    PROTECTIVE_STOP = "protective_stop"
    WATCHDOG_TRIP = "watchdog_trip"
    RE_ENABLED = "re_enabled"
    FAULT = "fault"


class SafetyEventRecord(NamedTuple):
    """A safety event raised by a core; the node publishes it on ``events/safety``."""

    t: float  # [s] simulated time
    sim_step: int
    kind: EventKind
    detail: str
    values: dict[str, float]


@dataclass(frozen=True)
class ProtectiveLimits:
    """Wrench norms above which the robot stops (default 100 N / 30 N m)."""

    force: float = 100.0  # [N]
    torque: float = 30.0  # [N m]

    def exceeded(self, wrench: Array) -> bool:
        """True if |f| or |n| of ``wrench`` (f, n) is above its limit."""
        f = float(np.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2))
        n = float(np.sqrt(wrench[3] ** 2 + wrench[4] ** 2 + wrench[5] ** 2))
        return f > self.force or n > self.torque


@dataclass
class SafeHold:
    """tau = g_nominal(q) - D dq, with the robot's own (nominal) model."""

    robot: RobotModel = field(default_factory=RobotModel)
    damping: Array = field(default_factory=lambda: np.array(DEFAULT_HOLD_DAMPING))

    def torque(self, q: Array, dq: Array) -> Array:
        """Safe-hold joint torque (6,) [N m] at joint state (q, dq)."""
        return np.asarray(self.robot.gravity(q) - self.damping * dq)


def safe_hold_torque(robot: RobotModel, q: Array, dq: Array, damping: Array) -> Array:
    """Gravity compensation + joint damping: g(q) - D dq (6,) [N m]."""
    return np.asarray(robot.gravity(q) - np.asarray(damping) * np.asarray(dq))
