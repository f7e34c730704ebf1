"""The paper's Algorithm 1 as printed (services/identifier/paper.py): exact on exact data,
the MED acceptance rule, the threshold schedule, the type given."""

from __future__ import annotations

import numpy as np
import pytest

from services.identifier.estimate import ConstraintKind
from services.identifier.paper import PAPER_SAMPLES, algorithm1, fit, lambdas
from services.identifier.synthetic import NoiseModel, make_truth, synthesize

EXACT = NoiseModel(position=0.0, orientation=0.0, force=1.0, moment=0.1,
                   excursion_fraction=0.0)
"""Poses on the constraint (the wrench is noise: weights only)."""


def _deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b),
                                              -1.0, 1.0))))


@pytest.mark.parametrize("kind", ["revolute", "helical"])
def test_exact_screw_motion_is_recovered_exactly(kind: str) -> None:
    pitch = 0.03 / (2 * np.pi) if kind == "helical" else 0.0
    truth = make_truth(kind, (0.0, 0.0, -1.0), radius=0.077, pitch=pitch,
                       travel=np.deg2rad(85.0))
    demo = synthesize(truth, EXACT, np.random.default_rng(0))
    est = algorithm1(demo.poses, demo.wrenches, kind)
    assert est.kind is ConstraintKind(kind)
    assert _deg(est.axis_base, truth.axis) < 1e-6  # oriented along the motion
    assert est.radius == pytest.approx(0.077, abs=1e-9)
    assert est.pitch == pytest.approx(pitch, abs=1e-9)
    assert est.h_eq12 == pytest.approx(pitch / np.linalg.norm(est.line[:3]), abs=1e-12)
    assert len(est.fits) == 8  # 85 deg past 10, 20, ..., 80 deg
    assert est.med < 1e-9


def test_prismatic_axis_is_eta() -> None:
    truth = make_truth("prismatic", (-1.0, 0.2, 0.0), travel=0.25)
    demo = synthesize(truth, EXACT, np.random.default_rng(1))
    est = algorithm1(demo.poses, demo.wrenches, "prismatic")
    assert _deg(est.axis_base, truth.axis) < 1e-6
    assert est.radius is None and est.pitch is None and est.q is None
    assert len(est.fits) == 2  # 25 cm past 10 and 20 cm


def test_a_line_is_kept_only_when_its_med_is_smaller() -> None:
    truth = make_truth("revolute", (0.0, 0.0, 1.0), radius=0.3, travel=np.deg2rad(60.0))
    demo = synthesize(truth, NoiseModel(), np.random.default_rng(2))
    est = algorithm1(demo.poses, demo.wrenches, "revolute")
    best = np.inf
    for f in est.fits:
        assert f.accepted == (f.med < best)
        best = min(best, f.med)
    assert est.med == best == min(f.med for f in est.fits)
    kept = [f for f in est.fits if f.accepted][-1]
    np.testing.assert_array_equal(est.line, kept.line)
    assert 1 <= est.accepted <= len(est.fits)
    assert len(est.fits) in (5, 6)  # 60 deg past 10, ..., 50 deg (the noise may pass 60)


def test_each_fit_takes_the_papers_n_samples_weighted_by_the_wrench() -> None:
    truth = make_truth("helical", (0.0, 0.0, 1.0), radius=0.1, pitch=0.005,
                       travel=np.deg2rad(30.0))
    demo = synthesize(truth, EXACT, np.random.default_rng(3), n=400)
    _, lam = lambdas(demo.poses)
    idx = np.linspace(0, len(lam) - 1, PAPER_SAMPLES).round().astype(int)
    F = demo.wrenches[idx].copy()
    off = lam[idx].copy()
    off[50] += 0.05  # one sample off the line ...
    line0, _, _ = fit(off, F)
    F[50] *= 1e4  # ... pushing hard on the fixture: eq. 7 weighs it out
    line1, _, med1 = fit(off, F)
    true = lam[-1] / np.linalg.norm(lam[-1])
    assert _deg(line1, true) < 0.01 < _deg(line0, true)
    assert med1 < 1e-4


def test_the_type_must_be_given_and_the_threshold_passed() -> None:
    truth = make_truth("revolute", (0.0, 0.0, 1.0), radius=0.3, travel=np.deg2rad(8.0))
    demo = synthesize(truth, EXACT, np.random.default_rng(4))
    with pytest.raises(ValueError, match="type given"):
        algorithm1(demo.poses, demo.wrenches, "unknown")
    with pytest.raises(ValueError, match="never passed the threshold"):
        algorithm1(demo.poses, demo.wrenches, "revolute")
    with pytest.raises(ValueError, match="wrenches"):
        algorithm1(demo.poses, demo.wrenches[:-1], "revolute", threshold=0.05)
