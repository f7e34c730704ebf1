"""The robot the driver drives, by registry name (`screwrail robot list`): its MuJoCo plant,
its nominal model (for safe hold), its home configuration, torque limits and safe-hold damping.

- ``indy7`` (the default) is the in-code description (`robots.indy7`: the MJCF and Pinocchio
  model its URDF is generated from), exactly the plant and model the driver always had.
- Every other robot is its URDF and sidecar (`robots.registry`): MuJoCo's import of the URDF
  with the sidecar's bodies, the sites ``flange``/``ft_sensor``/``tcp``, a motor per joint and
  the F/T sensors on ``ft_sensor``; the same URDF in Pinocchio for g(q).

The home configuration and torque limits are the sidecar's (indy7's equal `robots.indy7`'s
bit for bit). The safe-hold damping D is the contract's, by role: indy7's
``(20, 20, 10, 4, 4, 2)`` N m s/rad for the joint of the same role (``bound_c.indy7_roles``
of the sidecar), docs/driver-contract.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robots import indy7
from robots.registry import DEFAULT_ROBOT, robot, sidecar
from robots.sidecar import Sidecar

Array = NDArray[np.float64]

INDY7_HOLD_DAMPING = np.array([20.0, 20.0, 10.0, 4.0, 4.0, 2.0])
"""[N m s/rad] the contract's D of safe hold for indy7's joints; another robot's joint takes
the value of the indy7 joint of the same role."""


class DriverRobotError(ValueError):
    """A robot the driver cannot drive (its sidecar lacks what the driver needs)."""


@dataclass(frozen=True, eq=False)
class DriverRobot:
    """What the driver needs of its robot; arrays are (n,) for n joints."""

    name: str
    joint_names: tuple[str, ...]
    home_q: Array  # [rad]
    torque_limits: Array  # [N m] each command is clipped to these
    hold_damping: Array  # [N m s/rad] D of safe hold g(q) - D dq
    mjcf_spec: Callable[[], mujoco.MjSpec]
    """A fresh MjSpec of the plant: 1 ms step, motors ``motor0..``, sites and F/T sensors."""
    model: indy7.RobotModel
    """The nominal Pinocchio model (g(q) of safe hold); not thread-safe."""

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)


def hold_damping(s: Sidecar) -> Array:
    """D of safe hold: indy7's for the joint of the same role (the sidecar's roles)."""
    if len(s.indy7_roles) != s.n_joints:
        raise DriverRobotError(
            f"{s.name}: its sidecar has no bound_c.indy7_roles; safe hold's damping is "
            "indy7's by role (docs/driver-contract.md)")
    return np.array(INDY7_HOLD_DAMPING[list(s.indy7_roles)], dtype=float)


def driver_robot(name: str = DEFAULT_ROBOT) -> DriverRobot:
    """The robot ``name`` of the registry as the driver drives it (UnknownRobotError for an
    unknown name, MissingRobotDataError when its URDF's package is not installed)."""
    s = sidecar(name)
    home = np.array(s.value("home_q"), dtype=float)
    limits = np.array(s.value("torque_limits"), dtype=float)
    if name == "indy7":
        return DriverRobot(name, s.joints, home, limits, hold_damping(s),
                           indy7.mjcf_spec, indy7.RobotModel())
    r = robot(name)
    return DriverRobot(name, s.joints, home, limits, hold_damping(s), r.mujoco_spec,
                       indy7.RobotModel(r.pinocchio_model()))
