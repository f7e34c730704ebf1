"""The type rule (classify.py): right type when the motion is clear, "unknown" otherwise."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

import se3
from services.identifier import ConstraintKind, identify
from services.identifier.synthetic import (
    BENCH_NOISE,
    VISION_NOISE,
    make_truth,
    start_pose,
    synthesize,
)

CLEAN = replace(BENCH_NOISE, excursion_fraction=0.0)


@pytest.mark.parametrize("pitch", [0.3e-3, 1e-3, 4.8e-3])
def test_small_real_pitch_is_helical(pitch: float) -> None:
    """A 0.3 mm/rad pitch (a 1.9 mm lead: a fine thread) is resolved, not rounded to revolute."""
    truth = make_truth("helical", [0, 0, -1.0], 0.077, pitch, np.deg2rad(90))
    kinds: Counter[ConstraintKind] = Counter()
    for seed in range(10):
        e = identify(*_demo(truth, seed))
        kinds[e.kind] += 1
        assert e.evidence.pitch_fit is not None and e.uncertainty.pitch_sigma is not None
        assert abs(e.evidence.pitch_fit - pitch) < 5 * e.uncertainty.pitch_sigma
    assert kinds[ConstraintKind.HELICAL] == 10, kinds


def test_revolute_gets_no_spurious_pitch() -> None:
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    for seed in range(20):
        e = identify(*_demo(truth, seed, BENCH_NOISE))
        assert e.kind is ConstraintKind.REVOLUTE, e.evidence.reason
        assert e.base.pitch == 0.0 and e.body.pitch == 0.0
        assert e.evidence.pitch_z is not None and e.evidence.pitch_z <= e.evidence.pitch_z_critical


def _demo(truth, seed, noise=CLEAN, **kw):  # type: ignore[no-untyped-def]
    d = synthesize(truth, noise, np.random.default_rng(seed), **kw)
    return d.poses, d.wrenches


@pytest.mark.parametrize(
    ("truth", "kind"),
    [
        (make_truth("prismatic", [1.0, 0, 0], travel=0.3), ConstraintKind.PRISMATIC),
        (make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(60)), ConstraintKind.REVOLUTE),
        (make_truth("helical", [0, 0, -1.0], 0.077, 0.024, np.pi), ConstraintKind.HELICAL),
    ],
    ids=["drawer", "door", "valve"],
)
@pytest.mark.parametrize(
    "noise",
    [VISION_NOISE, replace(VISION_NOISE, position=0.03, orientation=np.deg2rad(2.0)),
     replace(VISION_NOISE, position=0.01, orientation=np.deg2rad(3.0))],
    ids=["2cm-3deg", "3cm-2deg", "1cm-3deg"],
)
def test_vision_grade_noise_still_gives_the_type(truth, kind, noise) -> None:  # type: ignore[no-untyped-def]
    """Marker tracking at 30 Hz for 5 s, 1-3 cm and 2-3 deg white noise frame to frame."""
    for seed in range(10):
        d = synthesize(truth, noise, np.random.default_rng(seed), n=150, duration=5.0)
        e = identify(d.poses)  # no F/T sensor: uniform weights
        assert e.kind is kind, e.evidence.reason


def test_short_motion_is_unknown() -> None:
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(2.0))  # 1 cm, 2 deg
    e = identify(*_demo(truth, 0, BENCH_NOISE))
    assert e.kind is ConstraintKind.UNKNOWN and e.evidence.reason.startswith("too short")


def test_standing_still_is_unknown() -> None:
    for noise in (BENCH_NOISE, VISION_NOISE):
        truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, 0.0)
        e = identify(*_demo(truth, 1, noise))
        assert e.kind is ConstraintKind.UNKNOWN, e.evidence.reason


def test_pure_noise_is_unknown() -> None:
    """Poses scattered +-5 cm / +-11 deg around a point, independent from sample to sample."""
    rng = np.random.default_rng(2)
    V = np.concatenate([rng.uniform(-0.05, 0.05, (600, 3)), rng.uniform(-0.2, 0.2, (600, 3))], 1)
    e = identify(start_pose() @ se3.exp(V))
    assert e.kind is ConstraintKind.UNKNOWN
    assert e.evidence.reason.startswith("no motion above noise")


def test_random_walk_is_unknown() -> None:
    rng = np.random.default_rng(3)
    steps = np.concatenate([rng.normal(0, 2e-3, (600, 3)), rng.normal(0, 0.01, (600, 3))], 1)
    e = identify(start_pose() @ se3.exp(np.cumsum(steps, axis=0)))
    assert e.kind is ConstraintKind.UNKNOWN and "not one-dimensional" in e.evidence.reason


def test_planar_two_dof_motion_is_unknown() -> None:
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 1.0, 600)
    poses = np.repeat(start_pose()[None], 600, axis=0)
    poses[:, 0, 3] += 0.10 * np.sin(2 * np.pi * t)
    poses[:, 1, 3] += 0.08 * np.sin(4 * np.pi * t + 0.3)
    poses[:, :3, 3] += rng.normal(0, 5e-4, (600, 3))
    e = identify(poses)
    assert e.kind is ConstraintKind.UNKNOWN and "not one-dimensional" in e.evidence.reason
    assert e.singular_value_ratio > 0.5


def test_door_plus_drawer_is_unknown() -> None:
    """A door turned 40 deg while the handle also slides 10 cm up and back: 2-DoF in se(3)."""
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    poses, wrenches = _demo(truth, 5)
    poses[:, 2, 3] += 0.10 * np.sin(np.linspace(0, np.pi, len(poses))) ** 2
    e = identify(poses, wrenches)
    assert e.kind is ConstraintKind.UNKNOWN and "not one-dimensional" in e.evidence.reason


def test_too_noisy_is_unknown() -> None:
    """A 25 deg door arc, 40 frames under 3 cm / 3 deg noise: pitch unresolved (+-80 mm/rad)."""
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(25))
    noise = replace(VISION_NOISE, position=0.03)
    d = synthesize(truth, noise, np.random.default_rng(7), n=40, duration=5.0)
    e = identify(d.poses)
    assert e.kind is ConstraintKind.UNKNOWN and e.evidence.reason.startswith("too noisy")


def test_identical_poses_give_unknown_without_nan() -> None:
    with np.errstate(all="raise"):
        e = identify(np.repeat(start_pose()[None], 20, axis=0), np.zeros((20, 6)))
    assert e.kind is ConstraintKind.UNKNOWN and e.evidence.reason.startswith("too short")
    assert np.all(np.isfinite(e.line)) and np.isfinite(e.uncertainty.axis_deg)
