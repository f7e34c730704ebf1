"""Algorithm 1 fed one sample at a time: triggers, sampling, the keep-the-better criterion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import se3
from services.identifier import ConstraintKind, IdentifierConfig, OnlineIdentifier
from services.identifier.identify import fit_samples
from services.identifier.synthetic import (
    BENCH_NOISE,
    NOISE_FREE,
    VISION_NOISE,
    make_truth,
    start_pose,
    synthesize,
)
from services.identifier.unwrap import plan_anchors


def feed(ident: OnlineIdentifier, demo, wrench: bool = True) -> list:  # type: ignore[no-untyped-def]
    events = []
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        if ident.push(float(t), T, F if wrench else None) is not None:
            events.append(ident.estimate)
    return events


def test_refits_every_10_cm_of_travel() -> None:
    demo = synthesize(make_truth("prismatic", [1.0, 0, 0], travel=0.35), NOISE_FREE,
                      np.random.default_rng(0))
    ident = OnlineIdentifier()
    feed(ident, demo)
    assert ident.fits == 3  # at 10, 20 and 30 cm
    assert ident.estimate is not None and ident.estimate.kind is ConstraintKind.PRISMATIC


def test_refits_every_10_degrees_of_rotation() -> None:
    # Radius 5 cm: 35 deg is 3 cm of travel, so only rotation can trigger.
    demo = synthesize(make_truth("revolute", [0, 0, 1.0], 0.05, 0.0, np.deg2rad(35)), NOISE_FREE,
                      np.random.default_rng(0))
    ident = OnlineIdentifier()
    feed(ident, demo)
    assert ident.fits == 3


def test_thresholds_are_configurable() -> None:
    demo = synthesize(make_truth("prismatic", [1.0, 0, 0], travel=0.37), NOISE_FREE,
                      np.random.default_rng(0))
    ident = OnlineIdentifier(IdentifierConfig(refit_translation=0.05, samples_per_fit=40))
    feed(ident, demo)
    assert ident.fits == 7
    assert ident.estimate is not None and ident.estimate.samples_used == 40


def test_noise_alone_does_not_trigger_refits() -> None:
    """Vision noise (2 cm, 3 deg per frame) on a still tool: path length grows, travel does not."""
    for seed in range(20):
        demo = synthesize(make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, 0.0), VISION_NOISE,
                          np.random.default_rng(seed), n=300)
        ident = OnlineIdentifier()
        feed(ident, demo, wrench=False)
        assert ident.fits == 0 and ident.estimate is None


def test_online_fit_equals_batch_fit_on_the_same_samples() -> None:
    """The paper's draw (bin_means=False): N samples evenly spaced by index."""
    truth = make_truth("helical", [0, 0, -1.0], 0.077, 4.8e-3, np.deg2rad(90))
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(2))
    ident = OnlineIdentifier(IdentifierConfig(bin_means=False))
    feed(ident, demo)
    est = ident.refit()  # at the end of the demonstration: all samples since T0
    assert est is not None
    cfg = ident.config
    plan = plan_anchors(demo.poses[0], demo.poses, demo.wrenches, cfg.anchor_angle,
                        cfg.anchor_window, cfg.force_floor, cfg.moment_floor)
    idx = np.unique(np.round(np.linspace(0, len(demo.poses) - 1, 100)).astype(np.int64))
    assert ident.fits >= 2
    # Same samples, same reference (T0 of the estimate = the reference of this re-fit): identical.
    T_ref, fit, _ = fit_samples(demo.poses[0], demo.poses, demo.wrenches, plan, idx, cfg,
                                T_ref=est.T0, iterations=0)
    np.testing.assert_allclose(est.line_fit, fit.line, atol=1e-12)
    # And the batch fit from the first sample with the refinement agrees to the noise level.
    _, fit_batch, _ = fit_samples(demo.poses[0], demo.poses, demo.wrenches, plan, idx, cfg)
    np.testing.assert_allclose(est.line_fit, fit_batch.line, atol=3e-3)
    assert est.t_last == pytest.approx(demo.t[-1])


def test_keeps_the_line_with_the_smaller_direction_error() -> None:
    """A good 40-degree door, then the operator wobbles the handle off the arc: the
    candidates fitted on the wobbly data have a larger direction error and are not kept."""
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    demo = synthesize(truth, replace(BENCH_NOISE, excursion_fraction=0.0),
                      np.random.default_rng(3), n=400)
    ident = OnlineIdentifier()
    feed(ident, demo)
    kept = ident.estimate
    assert kept is not None and kept.kind is ConstraintKind.REVOLUTE
    sigmas = []
    rng = np.random.default_rng(4)
    T_end = demo.poses[-1]
    for k in range(1, 400):  # 2-DoF wobble: +-12 cm, +-15 deg, in and out of the arc
        s = k / 400
        V = np.array([0.12 * np.sin(6 * np.pi * s), 0.12 * np.sin(4 * np.pi * s), 0, 0,
                      np.deg2rad(15) * np.sin(10 * np.pi * s), 0])
        T = T_end @ se3.exp(V + rng.normal(0, 1e-4, 6))
        ident.push(float(demo.t[-1] + 0.01 * k), T, np.zeros(6))
        if ident.last_candidate is not None:
            sigmas.append(ident.last_candidate.direction_sigma)
    assert ident.fits > 4
    assert ident.last_candidate is not None and not ident.last_candidate.accepted
    assert ident.estimate is kept


def test_invalid_samples_are_rejected_with_context() -> None:
    ident = OnlineIdentifier()
    T = start_pose()
    ident.push(0.0, T, np.zeros(6))
    with pytest.raises(ValueError, match="sample 1: time 0.0 is not after"):
        ident.push(0.0, T, np.zeros(6))
    with pytest.raises(ValueError, match="not a finite rigid"):
        bad = T.copy()
        bad[0, 0] = np.nan
        ident.push(1.0, bad, np.zeros(6))
    with pytest.raises(ValueError, match="wrench missing"):
        ident.push(1.0, T, None)
    with pytest.raises(ValueError, match="wrench must be 6 finite"):
        ident.push(1.0, T, np.zeros(5))
    assert ident.samples == 1
    ident.reset()
    assert ident.samples == 0 and ident.T_start is None


def test_bins_cover_every_sample_between_n_and_2n_points() -> None:
    """Bin means (bins.py): every sample in exactly one bin, N..2N bins, sizes 2^k."""
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    demo = synthesize(truth, NOISE_FREE, np.random.default_rng(0), n=1000)
    ident = OnlineIdentifier(IdentifierConfig(samples_per_fit=50))
    for k, (t, T, F) in enumerate(zip(demo.t, demo.poses, demo.wrenches, strict=True)):
        ident.push(float(t), T, F)
        bins = ident._bins  # noqa: SLF001 - white-box check of the buffer
        n = k + 1
        if n >= 100:
            assert 50 <= bins.closed < 100
        assert bins.closed * bins.bin_size <= n < (bins.closed + 1) * bins.bin_size
    assert ident._bins.bin_size == 16  # noqa: SLF001 - 1000 samples: 62 bins of 16 + 8 open
    # noise-free: the bin means lie on the path, so the fit is exact
    ident.refit()
    est = ident.last_candidate.estimate if ident.last_candidate else None
    assert est is not None and est.samples_used == 50
    assert abs(est.base.radius - 0.3) < 1e-6  # type: ignore[operator]


def test_bin_means_beat_the_paper_draw_online() -> None:
    """Same demonstrations, final re-fit on N = 100 points: bins (all data) vs samples."""
    truth = make_truth("revolute", [0, 0, 1.0], 0.35, 0.0, np.deg2rad(40))
    err: dict[bool, list[float]] = {True: [], False: []}
    for seed in range(6):
        demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(seed))
        for bm in (True, False):
            ident = OnlineIdentifier(IdentifierConfig(bin_means=bm))
            feed(ident, demo)
            ident.refit()
            est = ident.last_candidate.estimate if ident.last_candidate else None
            assert est is not None and est.kind is ConstraintKind.REVOLUTE
            err[bm].append(abs(est.base.radius - 0.35))  # type: ignore[operator]
    assert np.mean(err[True]) < 0.8 * np.mean(err[False])
