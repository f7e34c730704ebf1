"""Fixtures: placement, no snap on attach, kinematics of each kind, realised pitch and grasp."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from robots import indy7
from services.simulator.calibration import (
    measure_realised_pitch,
    measure_weld_stiffness,
    realised_constants,
)
from services.simulator.core import SimConfig, Simulator
from services.simulator.fixtures import FixtureKind, FixtureSpec
from services.simulator.mismatch import DEFAULT, IDEAL
from services.simulator.safety import ProtectiveLimits
from services.simulator.scenes import (
    PitchConvention,
    get_scene,
    pitch_m_per_rad,
    scene_names,
    table1_scene,
    with_fixture,
)

NO_STOP = SimConfig(limits=ProtectiveLimits(1e9, 1e9))


def _grip_pose(sim: Simulator) -> np.ndarray:
    mujoco.mj_kinematics(sim.model, sim.data)
    T = np.eye(4)
    T[:3, :3] = sim.data.site_xmat[sim.index.grip_site].reshape(3, 3)
    T[:3, 3] = sim.data.site_xpos[sim.index.grip_site]
    return T


@pytest.mark.parametrize("name", scene_names())
def test_handle_is_at_the_tcp_and_attaching_does_not_snap(name: str) -> None:
    sim = Simulator(name, IDEAL, NO_STOP)
    assert np.abs(_grip_pose(sim) - sim.ground_truth().T_base_tcp).max() < 1e-9
    sim.attach()
    robot = indy7.RobotModel()
    for _ in range(200):
        st = sim.joint_state()
        _, w = sim.step(robot.gravity(st.q) - 5.0 * st.dq)
    # ideal plant, gravity compensation: nothing moves, nothing pushes
    assert np.abs(sim.joint_state().q - np.array(sim.scene.start_q)).max() < 1e-6
    assert np.abs(w.wrench).max() < 1e-3


def test_table1_geometry_matches_the_paper() -> None:
    expected_r = {2: 0.25, 3: 0.30, 4: 0.35, 5: 0.077, 6: 0.077, 7: 0.105, 8: 0.105}
    for row, r in expected_r.items():
        fx = table1_scene(row).fixture
        assert fx.radius == pytest.approx(r, abs=1e-9)
    assert table1_scene(1).fixture.axis == (-1.0, 0.0, 0.0)
    assert table1_scene(3).fixture.axis == (0.0, 0.0, 1.0)
    assert table1_scene(6).fixture.axis == (0.0, 0.0, -1.0)
    assert table1_scene(6).fixture.pitch == pytest.approx(0.15 / (2 * np.pi))
    per_rad = table1_scene(6, PitchConvention.PER_RAD)
    assert per_rad.fixture.pitch == pytest.approx(0.15)
    assert "per_rad" in per_rad.description
    assert pitch_m_per_rad(0.03, PitchConvention.LEAD_PER_REV) == pytest.approx(0.004774648)


def _drive(sim: Simulator, wrench_world: np.ndarray, steps: int) -> None:
    """Push the fixture's moving body; the arm attached and passive."""
    robot = indy7.RobotModel()
    body = sim.model.body("fx_moving").id
    sim.data.xfrc_applied[body] = wrench_world
    for _ in range(steps):
        st = sim.joint_state()
        sim.step(robot.gravity(st.q) - 2.0 * st.dq)


def test_prismatic_moves_along_its_axis() -> None:
    sim = Simulator("prismatic", IDEAL, NO_STOP)
    p0 = sim.ground_truth().T_base_tcp[:3, 3]
    _drive(sim, np.array([-8.0, 0, 0, 0, 0, 0]), 600)
    gt = sim.ground_truth()
    d = gt.T_base_tcp[:3, 3] - p0
    assert gt.fixture_q["fx_slide"] > 0.02  # pulled along S = -x
    assert d @ np.array([-1.0, 0, 0]) == pytest.approx(gt.fixture_q["fx_slide"], abs=1e-5)
    assert np.linalg.norm(d[1:]) < 1e-4


def test_revolute_keeps_the_handle_on_its_circle() -> None:
    scene = get_scene("revolute_r30")
    sim = Simulator(scene, IDEAL, NO_STOP)
    axis, point = np.array(scene.fixture.axis), np.array(scene.fixture.point)
    _drive(sim, np.array([0, 0, 0, *(-3.0 * axis)]), 800)
    gt = sim.ground_truth()
    assert gt.fixture_q["fx_hinge"] < -0.05
    v = gt.T_base_tcp[:3, 3] - point
    radial = v - (v @ axis) * axis
    assert np.linalg.norm(radial) == pytest.approx(0.30, abs=2e-4)
    assert gt.pitch_commanded is None and gt.pitch_realised is None


@pytest.mark.parametrize("name", ["helical_r7p7_h3", "helical_r10p5_h15"])
@pytest.mark.parametrize("mismatch", [IDEAL, DEFAULT], ids=lambda m: m.name)
def test_realised_pitch_is_measured_and_close(name: str, mismatch) -> None:  # type: ignore[no-untyped-def]
    scene = get_scene(name)
    m = measure_realised_pitch(scene, mismatch)
    assert abs(m.rotation) > 0.3  # it really turned
    assert m.realised == pytest.approx(m.commanded, rel=5e-3)
    # the simulator's own ground truth reports the same ratio during a run
    sim = Simulator(scene, mismatch, NO_STOP)
    _drive(sim, np.array([0, 0, 0, *(3.0 * np.array(scene.fixture.axis))]), 800)
    gt = sim.ground_truth()
    assert gt.pitch_realised is not None
    assert gt.pitch_realised == pytest.approx(gt.fixture_q["fx_slide"] / gt.fixture_q["fx_hinge"])
    assert gt.pitch_realised == pytest.approx(scene.fixture.pitch, rel=5e-3)


def test_grasp_stiffness_is_measured() -> None:
    rigid = measure_weld_stiffness(get_scene("revolute_r30"), IDEAL)
    assert rigid.translational > 1e6 and rigid.rotational > 1e4
    compliant = measure_weld_stiffness(get_scene("revolute_r30"), DEFAULT)
    kt, kr = DEFAULT.attachment_stiffness  # type: ignore[misc]
    assert compliant.translational == pytest.approx(kt, rel=0.05)
    assert compliant.rotational == pytest.approx(kr, rel=0.05)


def test_fixture_spec_rejects_nonsense() -> None:
    good = get_scene("revolute_r30").fixture
    with pytest.raises(ValueError, match="unit"):
        dataclasses.replace(good, axis=(0.0, 0.0, 2.0))
    with pytest.raises(ValueError, match="pitch"):
        dataclasses.replace(good, pitch=0.01)
    with pytest.raises(ValueError, match="non-zero pitch"):
        FixtureSpec(FixtureKind.HELICAL, (0, 0, 1), (0.5, 0.1, 0.3), good.handle_pose)
    with pytest.raises(KeyError, match="available"):
        get_scene("nope")


def test_fixture_friction_is_configurable() -> None:
    scene = with_fixture(get_scene("revolute_r30"), damping=5.0, frictionloss=1.0)
    sim = Simulator(scene, IDEAL)
    j = sim.model.joint("fx_hinge")
    assert sim.model.dof_damping[j.dofadr[0]] == 5.0
    assert sim.model.dof_frictionloss[j.dofadr[0]] == 1.0


def test_realised_constants_are_cached_ground_truth() -> None:
    scene = get_scene("helical_r7p7_h15")
    a = realised_constants(scene, DEFAULT)
    assert a is realised_constants(scene, DEFAULT)
    assert a.pitch_realised == pytest.approx(scene.fixture.pitch, rel=5e-3)
    assert a.grasp_translational == pytest.approx(3.0e4, rel=0.05)
    assert realised_constants(get_scene("prismatic"), DEFAULT).pitch_realised is None
