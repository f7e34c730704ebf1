"""Grasp compliance: the tilt that grows with a door's angle is not a pitch (classify.py, 5)."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.identifier import ConstraintKind, IdentifierConfig, OnlineIdentifier, identify
from services.identifier.compliance import grasp_config, object_poses, wrench_at_tcp
from services.identifier.synthetic import (
    compliant_demonstration,
    grasp_deflected,
    make_truth,
)

K = (3.0e4, 300.0)  # [N/m, N m/rad] the simulated grasp's stated stiffness (mismatch.DEFAULT)
SLOPE = 1.0  # [N m/rad] moment trend: tilt 3.3 mrad/rad -> fake pitch ~ 0.3 m x 3.3 mrad
DOOR = make_truth("revolute", [0, 0, -1.0], 0.30, 0.0, np.deg2rad(60.0))
SEEDS = range(5)
RIGID = IdentifierConfig(estimate_compliance=False)  # the poses as measured, no stiffness
DRAWER = make_truth("prismatic", [1.0, 0.2, 0.0], travel=0.3)


def test_wrench_moved_to_tcp_by_the_lever_arm() -> None:
    """Oracle: a force f at the sensor origin o (TCP frame) has the moment o x f about the TCP."""
    w = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.5]])
    out = wrench_at_tcp(w, (0.0, 0.0, -0.13))
    np.testing.assert_allclose(out, [[1.0, 0.0, 0.0, 0.0, -0.13, 0.5]], atol=1e-15)


def _mujoco_grasp_deflection(wrench_on_handle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The simulator's grasp (services/simulator/fixtures.py: slides and a ball joint with
    the DEFAULT mismatch's springs between the door's mount and the handle), the door held by
    its joint limits at 0 (+-0.1 mrad), a constant wrench (f, n) [world frame] on the handle
    at the grip centre, run until settled. Returns (T_handle, T_mount), base frame."""
    import mujoco

    from services.simulator.fixtures import (
        HANDLE_BODY,
        FixtureKind,
        FixtureSpec,
        GraspCompliance,
        add_fixture,
    )
    from services.simulator.mismatch import DEFAULT

    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    fx = FixtureSpec(FixtureKind.REVOLUTE, (0.0, 0.0, 1.0), (0.5, 0.3, 0.3),
                     ((0.5, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)), coord_range=(-1e-4, 1e-4))
    add_fixture(spec, fx, GraspCompliance(DEFAULT.attachment_stiffness,
                                          DEFAULT.attachment_damping))
    model = spec.compile()
    data = mujoco.MjData(model)
    handle = model.body(HANDLE_BODY).id
    mujoco.mj_forward(model, data)
    # xfrc_applied acts at the body's centre of mass (the handle's is off the grip): move the
    # moment so that the wrench about the grip centre is the one given
    f, n = wrench_on_handle[:3], wrench_on_handle[3:]
    lever = data.xpos[handle] - data.xipos[handle]
    data.xfrc_applied[handle] = np.concatenate([f, n + np.cross(lever, f)])
    for _ in range(3000):  # 3 s: the springs' damped modes settle in well under 0.1 s
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    T_h = np.eye(4)
    T_h[:3, :3], T_h[:3, 3] = data.xmat[handle].reshape(3, 3), data.xpos[handle]
    site = model.site("fx_mount").id
    T_m = np.eye(4)
    T_m[:3, :3], T_m[:3, 3] = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]
    return T_h, T_m


@pytest.mark.parametrize("wrench", [
    (20.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (0.0, -15.0, 10.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.8, 0.0),
    (10.0, 5.0, -5.0, 0.5, -0.3, 0.4),
])
def test_correction_matches_the_simulators_grasp(wrench: tuple[float, ...]) -> None:
    """MuJoCo's grasp, not our model: the handle (tool) deflects from the mount (object) under
    the robot's wrench; the measured wrench (environment on tool = minus the robot's, in the
    TCP frame) and the stated stiffness give back the mount's pose."""
    w_world = np.asarray(wrench)
    T_handle, T_mount = _mujoco_grasp_deflection(w_world)
    R = T_handle[:3, :3]
    measured = -np.concatenate([R.T @ w_world[:3], R.T @ w_world[3:]])[None]  # TCP frame
    deflection = se3.log(se3.inverse(T_mount) @ T_handle)
    assert np.linalg.norm(deflection[:3]) > 0.2e-3 or np.linalg.norm(deflection[3:]) > 1e-3
    back = object_poses(T_handle[None], measured, IdentifierConfig(grasp_stiffness=K))[0]
    error = se3.log(se3.inverse(T_mount) @ back)
    # left after the correction: a few % of the deflection (first order; the ball joint's
    # spring acts on the quaternion's vector part; the door creeps inside its +-0.1 mrad)
    assert np.linalg.norm(error[:3]) < 0.03 * np.linalg.norm(deflection[:3]) + 5e-6, error
    assert np.linalg.norm(error[3:]) < 0.03 * np.linalg.norm(deflection[3:]) + 3e-4, error
    # and the synthetic grasp model (used to build the demonstrations below) agrees with it
    synth = grasp_deflected(T_mount[None], measured, K)[0]
    np.testing.assert_allclose(synth[:3, 3], T_handle[:3, 3], atol=0.03 * np.linalg.norm(
        deflection[:3]) + 5e-6)


def test_grasp_config_uses_the_wrist_description() -> None:
    cfg = grasp_config(K)
    assert cfg.grasp_stiffness == K
    assert cfg.wrench_origin_in_tcp == pytest.approx((0.0, 0.0, -0.13))
    assert grasp_config(None).grasp_stiffness is None


@pytest.mark.parametrize("seed", SEEDS)
def test_door_tilting_with_its_angle_is_revolute_with_the_correction(seed: int) -> None:
    """The failure case: the tool tilts by dn/k_r as the moment grows along the arc."""
    demo = compliant_demonstration(DOOR, K, SLOPE, np.random.default_rng(seed))
    raw = identify(demo.poses, demo.wrenches, RIGID)
    assert raw.kind is ConstraintKind.HELICAL  # the tilt really looks like a pitch ...
    assert raw.evidence.pitch_fit is not None and abs(raw.evidence.pitch_fit) > 0.7e-3
    est = identify(demo.poses, demo.wrenches, IdentifierConfig(grasp_stiffness=K))
    assert est.kind is ConstraintKind.REVOLUTE, est.evidence.reason  # ... and is not one
    assert est.evidence.pitch_removed_by_compliance is not None
    assert abs(est.evidence.pitch_removed_by_compliance) > 0.7e-3
    assert est.base.radius is not None and abs(est.base.radius - 0.30) < 0.5e-3


@pytest.mark.parametrize("seed", SEEDS)
def test_helix_of_the_same_fake_pitch_without_moment_trend_stays_helical(seed: int) -> None:
    """A real 1 mm/rad helix (the door's fake pitch) with no moment trend: dh ~ 0, no floor."""
    helix = make_truth("helical", [0, 0, -1.0], 0.30, 1.0e-3, np.deg2rad(60.0))
    demo = compliant_demonstration(helix, K, 0.0, np.random.default_rng(seed))
    est = identify(demo.poses, demo.wrenches, IdentifierConfig(grasp_stiffness=K))
    assert est.kind is ConstraintKind.HELICAL, est.evidence.reason
    assert est.evidence.pitch_fit is not None and abs(est.evidence.pitch_fit - 1.0e-3) < 0.2e-3
    assert est.evidence.pitch_floor is not None and est.evidence.pitch_floor < 0.3e-3


@pytest.mark.parametrize("factor", [0.7, 1.4])
def test_floor_covers_a_misstated_stiffness(factor: float) -> None:
    """Stiffness stated 30 % low / 40 % high: the correction leaves 0.4-0.3 of the fake pitch,
    the floor eps |dh| (eps = 0.5) is above it, so the door stays revolute."""
    demo = compliant_demonstration(DOOR, K, 2.0 * SLOPE, np.random.default_rng(7))
    stated = (K[0] * factor, K[1] * factor)
    est = identify(demo.poses, demo.wrenches, IdentifierConfig(grasp_stiffness=stated))
    assert est.evidence.pitch_fit is not None and abs(est.evidence.pitch_fit) > 0.4e-3
    assert est.kind is ConstraintKind.REVOLUTE, est.evidence.reason
    # without the floor (eps = 0) the residual pitch would be called helical
    bare = identify(demo.poses, demo.wrenches,
                    IdentifierConfig(grasp_stiffness=stated, grasp_stiffness_uncertainty=0.0))
    assert bare.kind is ConstraintKind.HELICAL


# --- no stated stiffness: the compliance regressed from the data -------------------------


@pytest.mark.parametrize("slope", [SLOPE, 2.0 * SLOPE])
@pytest.mark.parametrize("seed", SEEDS)
def test_door_without_stated_stiffness_is_revolute(seed: int, slope: float) -> None:
    """No stiffness given: the deviation from the fitted motion regressed on the wrench gives
    the grasp's compliance, the correction removes the fake pitch, the rest is below the
    floor the compliance's uncertainty leaves."""
    demo = compliant_demonstration(DOOR, K, slope, np.random.default_rng(seed))
    assert identify(demo.poses, demo.wrenches, RIGID).kind is ConstraintKind.HELICAL
    est = identify(demo.poses, demo.wrenches)
    assert est.kind is ConstraintKind.REVOLUTE, est.evidence.reason
    c = est.evidence.grasp_compliance
    assert c is not None
    # measured: the regressed stiffness within 17 % of the grasp's (seeds 0-4)
    assert 1.0 / c[0] == pytest.approx(K[0], rel=0.3) and 1.0 / c[1] == pytest.approx(
        K[1], rel=0.3), c
    assert est.evidence.pitch_removed_by_compliance is not None
    assert abs(est.evidence.pitch_removed_by_compliance) > 0.7e-3 * slope / SLOPE
    assert est.base.radius is not None and abs(est.base.radius - 0.30) < 0.5e-3
    assert "grasp compliance from the data" in est.evidence.reason


@pytest.mark.parametrize("slope", [0.0, SLOPE])
@pytest.mark.parametrize("seed", SEEDS)
def test_true_helix_without_stated_stiffness_stays_helical(seed: int, slope: float) -> None:
    """A real 1 mm/rad helix through the same compliant grasp, with and without the moment
    trend: the correction takes out the tilt only, the true pitch stays and is resolved."""
    helix = make_truth("helical", [0, 0, -1.0], 0.30, 1.0e-3, np.deg2rad(60.0))
    demo = compliant_demonstration(helix, K, slope, np.random.default_rng(seed))
    est = identify(demo.poses, demo.wrenches)
    assert est.kind is ConstraintKind.HELICAL, est.evidence.reason
    assert est.evidence.pitch_fit is not None and abs(est.evidence.pitch_fit - 1.0e-3) < 0.2e-3
    assert est.evidence.pitch_floor is not None and est.evidence.pitch_floor < 0.5e-3


@pytest.mark.parametrize("seed", range(3))
def test_drawer_tilting_with_its_travel_stays_prismatic(seed: int) -> None:
    """A drawer pushed with a moment that grows with the travel (20 N m per m): the tool
    tilts 1.1 deg over 0.3 m, so the poses as measured rotate along the line; with the
    compliance regressed from the data the rotation is gone."""
    demo = compliant_demonstration(DRAWER, K, 20.0, np.random.default_rng(seed))
    assert identify(demo.poses, demo.wrenches, RIGID).kind is not ConstraintKind.PRISMATIC
    est = identify(demo.poses, demo.wrenches)
    assert est.kind is ConstraintKind.PRISMATIC, est.evidence.reason
    assert est.evidence.line_rotation < np.deg2rad(0.3)


def test_rigid_grasp_regresses_no_compliance() -> None:
    """A grasp that does not deflect (the poses are the object's): no compliance is
    significant, nothing is corrected, the helix keeps its pitch."""
    helix = make_truth("helical", [0, 0, -1.0], 0.30, 1.0e-3, np.deg2rad(60.0))
    demo = compliant_demonstration(helix, (1e12, 1e12), SLOPE, np.random.default_rng(11))
    est = identify(demo.poses, demo.wrenches)
    assert est.evidence.grasp_compliance == (0.0, 0.0)
    assert est.kind is ConstraintKind.HELICAL, est.evidence.reason
    bare = identify(demo.poses, demo.wrenches, RIGID)
    assert est.evidence.pitch_fit == pytest.approx(bare.evidence.pitch_fit, rel=1e-9)


def test_compliance_estimate_needs_a_varying_wrench() -> None:
    """Zero wrench columns (a tracker without F/T): nothing to regress on."""
    demo = compliant_demonstration(DOOR, K, 0.0, np.random.default_rng(1))
    est = identify(demo.poses, np.zeros_like(demo.wrenches))
    assert est.evidence.grasp_compliance is None


def test_online_identifier_corrects_the_grasp() -> None:
    demo = compliant_demonstration(DOOR, K, SLOPE, np.random.default_rng(3))
    ident = OnlineIdentifier(IdentifierConfig(grasp_stiffness=K))
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        ident.push(float(t), T, F)
    ident.refit()
    assert ident.estimate is not None
    assert ident.estimate.kind is ConstraintKind.REVOLUTE, ident.estimate.evidence.reason
    assert ident.T_start is not None
    np.testing.assert_array_equal(ident.T_start, demo.poses[0])  # the measured first sample


@pytest.mark.parametrize("kwargs", [
    {"grasp_stiffness": (0.0, 300.0)},
    {"grasp_stiffness": (3e4,)},
    {"grasp_stiffness_uncertainty": 1.0},
    {"wrench_origin_in_tcp": (0.0, 0.0)},
])
def test_bad_grasp_config_rejected(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        IdentifierConfig(**kwargs)  # type: ignore[arg-type]
