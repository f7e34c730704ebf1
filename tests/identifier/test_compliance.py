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
    start_pose,
)

K = (3.0e4, 300.0)  # [N/m, N m/rad] the simulated grasp's stated stiffness (mismatch.DEFAULT)
SLOPE = 1.0  # [N m/rad] moment trend: tilt 3.3 mrad/rad -> fake pitch ~ 0.3 m x 3.3 mrad
DOOR = make_truth("revolute", [0, 0, -1.0], 0.30, 0.0, np.deg2rad(60.0))
SEEDS = range(5)


def test_wrench_moved_to_tcp_by_the_lever_arm() -> None:
    """Oracle: a force f at the sensor origin o (TCP frame) has the moment o x f about the TCP."""
    w = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.5]])
    out = wrench_at_tcp(w, (0.0, 0.0, -0.13))
    np.testing.assert_allclose(out, [[1.0, 0.0, 0.0, 0.0, -0.13, 0.5]], atol=1e-15)


def test_object_pose_undoes_the_grasp_deflection() -> None:
    rng = np.random.default_rng(0)
    T = np.stack([start_pose() @ se3.exp(rng.normal(0, 0.3, 6)) for _ in range(20)])
    w = np.concatenate([rng.normal(0, 20, (20, 3)), rng.normal(0, 2, (20, 3))], axis=1)
    cfg = IdentifierConfig(grasp_stiffness=K)
    back = object_poses(grasp_deflected(T, w, K), w, cfg)
    np.testing.assert_allclose(back, T, atol=1e-12)
    # and the deflection has the stated size: 20 N on 3e4 N/m = 0.67 mm
    d = grasp_deflected(T[:1], np.array([[20.0, 0, 0, 0, 0, 0]]), K)
    np.testing.assert_allclose(np.linalg.norm(d[0, :3, 3] - T[0, :3, 3]), 20.0 / K[0], rtol=1e-9)


def test_grasp_config_uses_the_wrist_description() -> None:
    cfg = grasp_config(K)
    assert cfg.grasp_stiffness == K
    assert cfg.wrench_origin_in_tcp == pytest.approx((0.0, 0.0, -0.13))
    assert grasp_config(None).grasp_stiffness is None


@pytest.mark.parametrize("seed", SEEDS)
def test_door_tilting_with_its_angle_is_revolute_with_the_correction(seed: int) -> None:
    """The failure case: the tool tilts by dn/k_r as the moment grows along the arc."""
    demo = compliant_demonstration(DOOR, K, SLOPE, np.random.default_rng(seed))
    raw = identify(demo.poses, demo.wrenches)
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
