"""The plant: the driver's robot in MuJoCo (`robot.DriverRobot`: indy7's MJCF by default, or
a registry robot's URDF), stepped at 1 kHz by the torque it is given, and its F/T sensor read
in the contract's wrench convention.

Wrench convention (docs/driver-contract.md): the wrench the environment exerts on the tool,
at the sensor origin, in the sensor frame, (f, n), tool weight removed. MuJoCo's sensors
``ft_force``/``ft_torque`` give the parent-on-child wrench in the sensor site's frame,
including the weight of everything below the sensing plane. At rest the tool subtree is in
equilibrium, parent-on-child + weight + environment = 0, so

    f_env = -f_mj - m R^T g,    n_env = -n_mj - c x (m R^T g)

with m and c (in the sensor frame) the mass and centre of mass below the sensor's cut (the
subtree of the body holding the site ``ft_sensor``: indy7's tool; a URDF robot's flange link
with what the sidecar adds to it), identified once at start-up (here from the model; a real
driver identifies them from readings in a few poses) and R the sensor's orientation in the
base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from drivers.mujoco_torque.robot import DriverRobot, driver_robot

Array = NDArray[np.float64]

SENSOR_SITE = "ft_sensor"


@dataclass(frozen=True)
class Sample:
    """One step's outputs: the joint state after it and the wrench measured during it."""

    q: Array
    dq: Array
    force: Array
    moment: Array


class MujocoArm:
    """The arm alone (base fixed, no scene), starting at rest at `q0` (default: the robot's
    home); `robot` default: indy7."""

    def __init__(self, robot: DriverRobot | None = None, q0: Array | None = None) -> None:
        self.robot = robot if robot is not None else driver_robot()
        spec = self.robot.mjcf_spec()
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        if abs(self.dt - 1e-3) > 1e-12:
            raise ValueError(f"the MJCF's timestep is {self.dt} s, the driver ticks at 1 kHz")
        n = self.robot.n_joints
        if self.model.nq != n or self.model.nu != n:
            raise ValueError(f"{self.robot.name}: the plant has {self.model.nq} joints and "
                             f"{self.model.nu} motors, the robot {n} joints")
        self.data.qpos[:] = self.robot.home_q if q0 is None else np.asarray(q0, dtype=float)
        mujoco.mj_forward(self.model, self.data)
        m = self.model
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, SENSOR_SITE)
        tool = int(m.site_bodyid[self._site])
        fs = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")]
        ts = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")]
        self._force_adr, self._torque_adr = int(fs), int(ts)
        # what is below the sensing plane, identified once (at rest, at start-up)
        self.tool_mass = float(m.body_subtreemass[tool])
        R = self.data.site_xmat[self._site].reshape(3, 3)
        self.tool_com = R.T @ (self.data.subtree_com[tool] - self.data.site_xpos[self._site])
        self._gravity = np.array(m.opt.gravity, dtype=float)

    @property
    def q(self) -> Array:
        return np.array(self.data.qpos, dtype=float)

    @property
    def dq(self) -> Array:
        return np.array(self.data.qvel, dtype=float)

    def step(self, tau: Array) -> Sample:
        """Apply `tau` [N m] for one step; the wrench is the one of this step (measured at its
        start, with `tau` applied), the joint state the one at its end."""
        self.data.ctrl[:] = tau
        mujoco.mj_step(self.model, self.data)
        return Sample(self.q, self.dq, *self.wrench())

    def wrench(self) -> tuple[Array, Array]:
        """(f, n) of the environment on the tool, sensor frame, tool weight removed."""
        d = self.data
        f_mj = np.array(d.sensordata[self._force_adr:self._force_adr + 3], dtype=float)
        n_mj = np.array(d.sensordata[self._torque_adr:self._torque_adr + 3], dtype=float)
        R = d.site_xmat[self._site].reshape(3, 3)
        weight = self.tool_mass * (R.T @ self._gravity)
        return -f_mj - weight, -n_mj - np.cross(self.tool_com, weight)
