"""Reshaper configuration: every rate, time and angle of the reshaper in one place."""

from __future__ import annotations

import math
from dataclasses import dataclass

from schemas import budgets

DEFAULT_STALE_AFTER = budgets.OPERATOR_STALE_S  # [s] older operator commands: hold
DEFAULT_REANCHOR_ANGLE = math.pi / 2  # [rad] re-anchor T0 when the path rotation passes this
DEFAULT_HANDOVER_MIN_TIME = 0.3  # [s] shortest hand-over blend
DEFAULT_HANDOVER_LINEAR_SPEED = 0.05  # [m/s] fastest extra TCP speed a hand-over adds
DEFAULT_HANDOVER_ANGULAR_SPEED = 0.5  # [rad/s] fastest extra rotation rate a hand-over adds
MAX_REANCHOR_ANGLE = 0.75 * math.pi  # [rad] leaves >= pi/4 of margin to the branch cut of log


@dataclass(frozen=True)
class ReshaperConfig:
    """Tunables of `Reshaper` (SI units).

    stale_after: an accepted operator command older than this [s] (receiver's time) is stale;
        the reshaper then holds its last setpoint.
    reanchor_angle: when the rotation of the path point in force relative to the anchor T0
        exceeds this [rad], T0 is moved along the line (ConstraintLine.reanchored), so every
        log stays on the principal branch (rotation <= pi). Must leave margin to pi for the
        operator's off-path rotation plus one update's motion.
    handover_min_time: shortest blend [s] from the previous setpoint to a new target (a
        constraint arrives or changes, the mode switches, commands resume after a hold).
    handover_linear_speed, handover_angular_speed: the blend is stretched so that it adds at
        most this translational [m/s] and rotational [rad/s] speed to the target's own motion.
    """

    stale_after: float = DEFAULT_STALE_AFTER
    reanchor_angle: float = DEFAULT_REANCHOR_ANGLE
    handover_min_time: float = DEFAULT_HANDOVER_MIN_TIME
    handover_linear_speed: float = DEFAULT_HANDOVER_LINEAR_SPEED
    handover_angular_speed: float = DEFAULT_HANDOVER_ANGULAR_SPEED

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stale_after) and self.stale_after > 0):
            raise ValueError(f"stale_after must be a positive time [s], got {self.stale_after}")
        if not 0 < self.reanchor_angle <= MAX_REANCHOR_ANGLE:
            raise ValueError(
                f"reanchor_angle must be in (0, {MAX_REANCHOR_ANGLE:.4f}] rad, "
                f"got {self.reanchor_angle}"
            )
        if not (math.isfinite(self.handover_min_time) and self.handover_min_time >= 0):
            raise ValueError(
                f"handover_min_time must be >= 0 [s], got {self.handover_min_time}"
            )
        for name in ("handover_linear_speed", "handover_angular_speed"):
            value = getattr(self, name)
            if not value > 0:  # inf allowed: no speed limit, only handover_min_time
                raise ValueError(f"{name} must be positive, got {value}")
