"""The reported 95 % intervals hold the truth in about 95 % of seeded trials.

Tolerance band: coverage in [0.88, 0.995] over 150 trials per constraint (binomial sd 1.8 %),
AND the intervals are not just wide: the empirical 95 % quantile of the error is 0.75-1.25
times the median reported half-width. Noise: BENCH_NOISE without bursts (the covariance
assumes independent residuals; correlated bursts off the path bias the radius, see docs).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from services.identifier import identify
from services.identifier.synthetic import BENCH_NOISE, GroundTruth, make_truth, synthesize

TRIALS = 150
NOISE = replace(BENCH_NOISE, excursion_fraction=0.0)


def _errors(truth: GroundTruth) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out: dict[str, list[tuple[float, float]]] = {"axis": [], "radius": [], "pitch": []}
    for seed in range(TRIALS):
        demo = synthesize(truth, NOISE, np.random.default_rng(10_000 + seed), n=300)
        e = identify(demo.poses, demo.wrenches)
        u = e.uncertainty
        ax = float(np.rad2deg(np.arccos(np.clip(e.base.axis @ truth.axis, -1, 1))))
        out["axis"].append((ax, u.axis_deg))
        if truth.radius is not None:
            assert e.base.radius is not None and u.radius_m is not None
            assert e.evidence.pitch_fit is not None and u.pitch_m_per_rad is not None
            assert truth.pitch is not None
            out["radius"].append((abs(e.base.radius - truth.radius), u.radius_m))
            out["pitch"].append((abs(e.evidence.pitch_fit - truth.pitch), u.pitch_m_per_rad))
    return {k: (np.array(v)[:, 0], np.array(v)[:, 1]) for k, v in out.items() if v}


@pytest.mark.parametrize(
    "truth",
    [
        make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40)),
        make_truth("helical", [0, 0, -1.0], 0.077, 4.8e-3, np.deg2rad(90)),
        make_truth("prismatic", [-1.0, 0, 0], travel=0.2),
    ],
    ids=["revolute", "helical", "prismatic"],
)
def test_95_percent_intervals_are_calibrated(truth: GroundTruth) -> None:
    for name, (err, half) in _errors(truth).items():
        coverage = float(np.mean(err <= half))
        width = float(np.quantile(err, 0.95) / np.median(half))
        assert 0.88 <= coverage <= 0.995, f"{name}: coverage {coverage:.3f}"
        assert 0.75 <= width <= 1.25, f"{name}: 95 % error / half-width = {width:.2f}"
