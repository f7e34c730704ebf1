"""The eight constraints of the paper's Table I, synthesised with noise and bursts off the path.

Noise (services.identifier.synthetic.BENCH_NOISE): position sigma 0.5 mm, orientation sigma
0.2 deg, wrench noise 1 N / 0.1 Nm, 10 % of samples in bursts pushed up to 15 mm / 2 deg off
the path with the environment's reaction wrench (2000 N/m, 300 Nm/rad). Travel: 0.20 m
(prismatic), 40 deg (revolute), 90 deg (helical); 600 samples over 6 s.
The paper's h unit is ambiguous: both readings are tested (cm per revolution -> h = lead/2pi,
and cm per radian).
"""

from __future__ import annotations

import numpy as np
import pytest

from services.identifier import ConstraintKind, OnlineIdentifier, identify
from services.identifier.synthetic import BENCH_NOISE, GroundTruth, synthesize, table1_truths

# The project's aims (docs/identification.md, Bench): the paper's Table I worst errors / 5,
# pitch in the per-rev reading: axis 0.10 deg, radius 0.36 mm, helical pitch 0.194 mm/rad,
# revolute spurious pitch 0.385 mm/rad. Documented batch results (10 seeds, worst row
# median / worst trial): axis 0.062 / 0.091 deg, radius 0.144 / 0.43 mm, pitch 0.040 / 0.114,
# spurious 0.204 / 0.46 mm/rad. Bound per single trial: aim x BATCH_MARGIN.
# The online estimate at the last 10 cm / 10 deg trigger misses the motion after it (a
# door's last quarter; documented worst trial 0.288 deg, 1.35 mm, 0.179, 1.17 mm/rad):
# bound aim x ONLINE_MARGIN. Measured at these seeds: batch 0.055 deg, 0.33 mm, 0.049 and
# 0.27 mm/rad; online 0.118 deg, 0.34 mm, 0.123 and 0.68 mm/rad.
PAPER = 5.0
AIM_AXIS_DEG = 0.50 / PAPER
AIM_RADIUS_M = 1.8e-3 / PAPER
AIM_PITCH_M_PER_RAD = 6.1e-3 / (2 * np.pi) / PAPER
AIM_SPURIOUS_PITCH_M_PER_RAD = 12.1e-3 / (2 * np.pi) / PAPER
BATCH_MARGIN = 1.5
ONLINE_MARGIN = 2.0

ROWS = [(unit, rid, truth) for unit in ("per_rev", "per_rad") for rid, truth in table1_truths(unit)]


def axis_error_deg(axis: np.ndarray, truth: GroundTruth) -> float:
    return float(np.rad2deg(np.arccos(np.clip(axis @ truth.axis, -1.0, 1.0))))


def check(estimate, truth: GroundTruth, margin: float, sigmas: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    assert estimate.kind == ConstraintKind(truth.kind), estimate.evidence.reason
    unc = estimate.uncertainty
    ax = axis_error_deg(estimate.base.axis, truth)
    assert ax < margin * AIM_AXIS_DEG and ax < sigmas / 2 * unc.axis_deg, (ax, unc.axis_deg)
    if truth.kind == "prismatic":
        assert estimate.base.point is None and estimate.base.pitch is None
        return
    assert truth.radius is not None and truth.pitch is not None
    dr = abs(estimate.base.radius - truth.radius)
    assert dr < margin * AIM_RADIUS_M and dr < sigmas * unc.radius_sigma, (dr, unc.radius_sigma)
    dh = abs(estimate.evidence.pitch_fit - truth.pitch)
    bound = AIM_SPURIOUS_PITCH_M_PER_RAD if truth.kind == "revolute" else AIM_PITCH_M_PER_RAD
    assert dh < margin * bound and dh < sigmas * unc.pitch_sigma, (dh, unc.pitch_sigma)
    # The reported point lies on the true axis.
    rel = estimate.base.point - truth.point
    off_axis = np.linalg.norm(rel - (rel @ truth.axis) * truth.axis)
    assert off_axis < margin * AIM_RADIUS_M
    if truth.kind == "revolute":
        assert estimate.base.pitch == 0.0  # snapped: no spurious pitch
        assert abs(estimate.line[:3] @ estimate.line[3:]) < 1e-12


@pytest.mark.parametrize(("unit", "rid", "truth"), ROWS, ids=[f"{u}-row{r}" for u, r, _ in ROWS])
def test_batch_identifies_table1_row(unit: str, rid: int, truth: GroundTruth) -> None:
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(100 + rid))
    estimate = identify(demo.poses, demo.wrenches)
    check(estimate, truth, BATCH_MARGIN)
    assert estimate.samples_used == len(demo.poses)
    # The estimate's path passes through the true poses (the one path function, eq. 16).
    path = estimate.constraint_line()
    for k in (0, 300, 599):
        guess = float(path.alpha_of(path.lambda_of_pose(demo.true_poses[k])))
        dist, _ = path.distance(demo.true_poses[k, :3, 3], guess, 0.5)
        assert dist < 1e-3


@pytest.mark.parametrize(("unit", "rid", "truth"), ROWS, ids=[f"{u}-row{r}" for u, r, _ in ROWS])
def test_online_identifies_table1_row(unit: str, rid: int, truth: GroundTruth) -> None:
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(200 + rid))
    ident = OnlineIdentifier()
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        ident.push(float(t), T, F)
    assert ident.fits >= 1 and ident.estimate is not None
    assert ident.estimate.samples_used == 100
    check(ident.estimate, truth, ONLINE_MARGIN)


def test_wrench_weighting_beats_uniform_weights() -> None:
    """Bursts off the path with a large wrench: eq. 7's weights cut the errors several-fold.

    Measured (these 3 seeds x 8 rows, mean): axis 0.031 vs 0.099 deg, radius 0.13 vs 0.97 mm,
    pitch 0.10 vs 0.27 mm/rad (weighted vs uniform).
    """
    errors: dict[bool, list[tuple[float, float, float]]] = {True: [], False: []}
    for seed in range(3):
        for _, truth in table1_truths():
            demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(seed))
            for weighted in (True, False):
                e = identify(demo.poses, demo.wrenches if weighted else None)
                dr = dh = np.nan
                h_fit = e.evidence.pitch_fit
                if truth.radius is not None and e.base.radius is not None:
                    assert truth.pitch is not None and h_fit is not None
                    dr = abs(e.base.radius - truth.radius)
                    dh = abs(h_fit - truth.pitch)
                errors[weighted].append((axis_error_deg(e.base.axis, truth), dr, dh))
    weighted = np.nanmean(np.array(errors[True]), axis=0)
    uniform = np.nanmean(np.array(errors[False]), axis=0)
    msg = f"weighted {weighted} vs uniform {uniform} (axis deg, radius m, pitch m/rad)"
    assert np.all(weighted < 0.5 * uniform), msg
