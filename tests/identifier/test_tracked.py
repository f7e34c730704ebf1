"""Tracked data (config.tracked_config): type at real noise with flips, open-and-close and
pauses, correlated and systematic error (synthetic.tracked_demonstration); geometry from the
positions; position-only input."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from services.identifier import ConstraintKind, IdentifierConfig, identify
from services.identifier.config import TRACKER_PRIOR, tracked_config
from services.identifier.positions import circle_about_axis
from services.identifier.synthetic import (
    NoiseModel,
    TrackerNoise,
    make_truth,
    synthesize,
    tracked_demonstration,
    tracked_truths,
)

SEEDS = range(20)


def test_tracker_prior_floors() -> None:
    """2 deg per 0.5 m and 1 cm per 60 deg, times the margin 3: 12 deg/m and 28.6 mm/rad."""
    cfg = tracked_config()
    assert cfg.sensor_prior == TRACKER_PRIOR and cfg.prior_margin == 3.0
    assert np.rad2deg(cfg.prior_margin * TRACKER_PRIOR[0]) == pytest.approx(12.0)
    assert cfg.prior_margin * TRACKER_PRIOR[1] == pytest.approx(0.028648, rel=1e-4)
    assert IdentifierConfig().sensor_prior is None  # a robot's kinematics: no prior


def test_false_rates_at_15_mm_and_6_deg() -> None:
    """20 random drawers, doors and helices each, opened and closed with a pause, AR(1)
    noise 15 mm / 6 deg, 2 % flips of 16-45 deg, systematic error at half the prior: at most
    5 % (1 of 20) of each class may be typed wrong (unknown counts as wrong)."""
    noise = TrackerNoise()
    outcome: dict[str, Counter[str]] = {k: Counter() for k in ("prismatic", "revolute", "helical")}
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        for truth in tracked_truths(rng):
            e = identify(tracked_demonstration(truth, noise, rng).poses, None, tracked_config())
            outcome[truth.kind][e.kind.value] += 1
    for kind, counts in outcome.items():
        assert counts[kind] >= len(SEEDS) - 1, (kind, dict(counts))


def test_flips_are_rejected() -> None:
    noise = TrackerNoise(flip_fraction=0.05)
    rng = np.random.default_rng(3)
    door = tracked_truths(rng)[1]
    demo = tracked_demonstration(door, noise, rng)
    flips = int(demo.excursion.sum())
    e = identify(demo.poses, None, tracked_config())
    assert e.kind is ConstraintKind.REVOLUTE, e.evidence.reason
    assert flips >= 5 and flips * 0.6 <= e.samples_rejected <= flips + 5
    assert e.samples_used + e.samples_rejected == len(demo.poses)


def test_radius_follows_precise_positions_when_orientation_is_compressed() -> None:
    """1 mm positions, 4 deg orientations that report 90 % of each rotation: the radius stays
    within 1 cm of a plain circle fit to the positions (the se(3) line alone is ~10 % long)."""
    noise = TrackerNoise(position=0.001, orientation=np.deg2rad(4.0), compression=0.9,
                         depth_scale=0.0)
    off = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        door = tracked_truths(rng)[1]
        demo = tracked_demonstration(door, noise, rng)
        e = identify(demo.poses, None, tracked_config())
        assert e.kind is ConstraintKind.REVOLUTE and e.base.radius is not None
        circle = circle_about_axis(demo.poses[:, :3, 3], e.base.axis)
        off.append(abs(e.base.radius - circle.radius))
    assert max(off) < 0.01, off


def _axis_gap(a, b, at: np.ndarray) -> float:  # type: ignore[no-untyped-def]
    """[m] distance from axis line a (at the foot of `at`) to axis line b (ScrewParameters)."""
    foot = a.point + ((at - a.point) @ a.axis) * a.axis
    rel = foot - b.point
    return float(np.linalg.norm(rel - (rel @ b.axis) * b.axis))


def test_geometry_agrees_with_the_circle_of_the_positions_at_1_mm() -> None:
    """Doors of the tracked generator at 1 mm / 2 deg (AR(1), flips, depth scale, drift and
    95 % compression): radius and axis within 1 cm of the position-only circle fit of the
    same demonstration (bench/identify.py `agreement`: 40/40, max 1.6 / 1.8 mm), while the
    se(3) line's own radius is off by centimetres (the compressed rotations)."""
    noise = TrackerNoise(position=0.001, orientation=np.deg2rad(2.0))
    for seed in range(10):
        rng = np.random.default_rng(seed)
        door = tracked_truths(rng)[1]
        demo = tracked_demonstration(door, noise, rng)
        e = identify(demo.poses, None, tracked_config())
        c = identify(demo.poses, None, tracked_config(), has_orientation=False)
        assert e.kind is ConstraintKind.REVOLUTE and c.kind is ConstraintKind.REVOLUTE
        assert e.base.radius is not None and c.base.radius is not None
        at = demo.true_poses[:, :3, 3].mean(axis=0)
        assert abs(e.base.radius - c.base.radius) < 0.01, seed
        assert _axis_gap(e.base, c.base, at) < 0.01, seed


def test_angles_that_disagree_with_the_positions_lose() -> None:
    """A lever arm on compressed angles (80 %) is biased by a fifth of the radius: when it
    disagrees with the circle of the positions beyond their combined uncertainty, the circle
    gives the geometry, even if the lever arm's jackknife error is the smaller."""
    from services.identifier.positions import best_arc

    rng = np.random.default_rng(5)
    r, arc = 0.5, np.deg2rad(80.0)
    th = np.linspace(0.0, arc, 300)
    p = np.stack([r * np.cos(th), r * np.sin(th), np.zeros_like(th)], axis=1)
    p += rng.normal(0.0, 0.004, p.shape)
    axis = np.array([0.0, 0.0, 1.0])
    arm, source, s_c, s_l = best_arc(p, 0.8 * th, axis, False, p[0])
    assert s_l < s_c  # the lever arm looks better determined ...
    assert source == "positions (the angles disagree)"  # ... but is inconsistent
    assert abs(arm.radius - r) < 3 * s_c
    # angles that are right: the lever arm wins on its smaller error
    arm, source, _, _ = best_arc(p, th, axis, False, p[0])
    assert source == "positions on angles" and abs(arm.radius - r) < 0.005


@pytest.mark.parametrize(("kind", "axis", "radius", "pitch", "travel"), [
    ("prismatic", [1.0, 0.0, 0.0], None, None, 0.4),
    ("revolute", [0.0, 0.0, 1.0], 0.3, 0.0, np.deg2rad(70.0)),
    ("helical", [0.0, 0.0, 1.0], 0.08, 0.05, np.deg2rad(300.0)),
])
def test_position_only(kind: str, axis: list[float], radius: float | None,
                       pitch: float | None, travel: float) -> None:
    """5 mm position noise, no orientation: a helix shows as a circle with an axial advance."""
    truth = make_truth(kind, axis, radius, pitch, travel)
    demo = synthesize(truth, NoiseModel(0.005, 0.0, 0.0, 0.0, 0.0), np.random.default_rng(0),
                      n=300)
    e = identify(demo.poses, None, tracked_config(), has_orientation=False)
    assert e.kind.value == kind, e.evidence.reason
    assert np.rad2deg(np.arccos(min(1.0, abs(float(e.base.axis @ truth.axis))))) < 3.0
    if radius is not None:
        assert e.base.radius is not None and abs(e.base.radius - radius) < 0.01
    if kind == "helical":
        assert e.base.pitch is not None and abs(e.base.pitch - 0.05) < 0.005
