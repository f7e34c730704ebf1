"""Measure what MuJoCo's soft equalities really realise: the helix pitch and the grasp stiffness.

Both run a short simulation of the real plant (with its mismatch) and return the measured
values, which the simulator publishes as ground truth next to the commanded ones.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from robots import indy7
from services.simulator.core import SimConfig, Simulator
from services.simulator.fixtures import HINGE_JOINT, SLIDE_JOINT, FixtureKind
from services.simulator.mismatch import ZERO6, ModelMismatch
from services.simulator.safety import ProtectiveLimits
from services.simulator.scenes import Scene

Array = NDArray[np.float64]

_NO_STOP = SimConfig(limits=ProtectiveLimits(force=1e9, torque=1e9), attached=True)


class PitchMeasurement(NamedTuple):
    commanded: float  # [m/rad]
    realised: float  # [m/rad] slide / hinge after the turn
    rotation: float  # [rad] hinge angle reached
    drive_torque: float  # [N m] about the axis


class WeldStiffness(NamedTuple):
    force: float  # [N] applied to the tool
    translational: float  # [N/m]
    moment: float  # [N m] applied to the tool
    rotational: float  # [N m/rad]


def _passive_arm(sim: Simulator, robot: indy7.RobotModel, damping: float) -> Array:
    st = sim.joint_state()
    return np.asarray(robot.gravity(st.q) - damping * st.dq)


def measure_realised_pitch(
    scene: Scene,
    mismatch: ModelMismatch,
    drive_torque: float = 3.0,
    duration: float = 1.5,
    arm_damping: float = 2.0,
) -> PitchMeasurement:
    """Turn the valve by a torque about its axis, the arm attached and passive (g comp)."""
    if scene.fixture.kind is not FixtureKind.HELICAL:
        raise ValueError(f"scene {scene.name!r} is {scene.fixture.kind}, not helical")
    sim = Simulator(scene, mismatch, _NO_STOP)
    robot = indy7.RobotModel()
    moving = sim.model.body("fx_moving").id
    sim.data.xfrc_applied[moving, 3:] = drive_torque * np.asarray(scene.fixture.axis)
    for _ in range(int(round(duration / sim.dt))):
        sim.step(_passive_arm(sim, robot, arm_damping))
    fq = sim.fixture_q()
    return PitchMeasurement(
        scene.fixture.pitch, fq[SLIDE_JOINT] / fq[HINGE_JOINT], fq[HINGE_JOINT], drive_torque
    )


def _relative_pose(sim: Simulator) -> tuple[Array, Array]:
    """TCP position and rotation relative to the handle's rest mount on the fixture."""
    d, ix = sim.data, sim.index
    mujoco.mj_kinematics(sim.model, d)
    mount = sim.model.site("fx_mount").id
    dp = d.site_xpos[ix.tcp_site] - d.site_xpos[mount]
    dR = d.site_xmat[ix.tcp_site].reshape(3, 3) @ d.site_xmat[mount].reshape(3, 3).T
    rot = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    return dp, rot


def measure_weld_stiffness(
    scene: Scene,
    mismatch: ModelMismatch,
    force: float = 20.0,
    moment: float = 2.0,
    settle: float = 2.0,
    arm_damping: float = 20.0,
) -> WeldStiffness:
    """Grasp stiffness (compliance + weld in series) from a static push/twist on the tool.

    The arm is passive (gravity compensation + damping) and friction-free for the
    measurement, so the whole load goes through the grasp into the fixture; loads are applied
    perpendicular to the fixture's free motion, and deflections are taken relative to an
    unloaded run (the nominal model's gravity error preloads the grasp).
    """
    plant = replace(mismatch, joint_damping=ZERO6, joint_coulomb=ZERO6)
    free = np.asarray(scene.fixture.axis)
    perp = np.cross(free, [0.0, 0.0, 1.0])
    if np.linalg.norm(perp) < 1e-6:
        perp = np.cross(free, [1.0, 0.0, 0.0])
    perp /= np.linalg.norm(perp)
    poses = []
    for load in ("none", "force", "moment"):
        sim = Simulator(scene, plant, _NO_STOP)
        robot = indy7.RobotModel()
        if load == "force":
            sim.data.xfrc_applied[sim.index.tool_body, :3] = force * perp
        elif load == "moment":  # about an axis neither the slide nor the hinge can follow
            sim.data.xfrc_applied[sim.index.tool_body, 3:] = moment * perp
        for _ in range(int(round(settle / sim.dt))):
            sim.step(_passive_arm(sim, robot, arm_damping))
        poses.append(_relative_pose(sim))
    dp = float((poses[1][0] - poses[0][0]) @ perp)
    dr = float((poses[2][1] - poses[0][1]) @ perp)
    return WeldStiffness(force, force / max(abs(dp), 1e-12), moment, moment / max(abs(dr), 1e-12))


class RealisedConstants(NamedTuple):
    """Ground-truth constants of a scene's plant as MuJoCo realises them (measured)."""

    pitch_commanded: float | None  # [m/rad]; None unless helical
    pitch_realised: float | None  # [m/rad]
    grasp_translational: float  # [N/m]
    grasp_rotational: float  # [N m/rad]


@cache
def realised_constants(scene: Scene, mismatch: ModelMismatch) -> RealisedConstants:
    """Measure (once per scene and mismatch) the realised pitch and grasp stiffness."""
    h_cmd = h_real = None
    if scene.fixture.kind is FixtureKind.HELICAL:
        m = measure_realised_pitch(scene, mismatch)
        h_cmd, h_real = m.commanded, m.realised
    k = measure_weld_stiffness(scene, mismatch)
    return RealisedConstants(h_cmd, h_real, k.translational, k.rotational)
