"""Correlated residuals (AR(1) pose noise plus a slow wobble): the delete-block jackknife.

With neighbouring samples erring alike, the delete-one sandwich (independent residuals)
underestimates sigma_h and calls a revolute door helical; the block covariance with its
Student t reference must not, and a real small pitch must still be resolved.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from services.identifier import ConstraintKind, IdentifierConfig, identify
from services.identifier.fit import block_count, block_covariance, correlation_time
from services.identifier.synthetic import (
    NOISE_FREE,
    CorrelatedNoise,
    add_correlated_noise,
    make_truth,
    synthesize,
)

# 0.2 mm / 0.1 deg AR(1) with phi = 0.9 (tau = 19 samples) plus a 0.2 mm / 0.1 deg wobble.
NOISE = CorrelatedNoise(
    position=0.2e-3, orientation=np.deg2rad(0.1), phi=0.9,
    wobble_position=0.2e-3, wobble_orientation=np.deg2rad(0.1),
)
DELETE_ONE = IdentifierConfig(block_factor=1e-9, min_blocks=10**9)  # G = n: the old sandwich
SEEDS = range(10)


def _kinds(truth, config=None):  # type: ignore[no-untyped-def]
    kinds: Counter[ConstraintKind] = Counter()
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        d = synthesize(truth, NOISE_FREE, rng)  # wrench noise only; pose noise added below
        e = identify(add_correlated_noise(d.poses, NOISE, rng), d.wrenches, config)
        kinds[e.kind] += 1
    return kinds


def test_revolute_with_correlated_residuals_is_revolute() -> None:
    door = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    assert _kinds(door) == Counter({ConstraintKind.REVOLUTE: len(SEEDS)})
    # the same data under the independent-residual covariance: spurious pitches
    assert _kinds(door, DELETE_ONE)[ConstraintKind.HELICAL] >= 3


def test_small_real_pitch_with_correlated_residuals_is_helical() -> None:
    """1.5 mm/rad (a 9.4 mm lead) at r = 7.7 cm, 90 deg, under the correlated noise."""
    screw = make_truth("helical", [0, 0, -1.0], 0.077, 1.5e-3, np.deg2rad(90))
    assert _kinds(screw) == Counter({ConstraintKind.HELICAL: len(SEEDS)})


def test_correlation_time_of_white_and_ar1_noise() -> None:
    """tau = 1 for white noise, (1 + phi) / (1 - phi) for AR(1)."""
    rng = np.random.default_rng(0)
    assert 0.8 < correlation_time(rng.normal(size=(5000, 5))) < 1.3
    phi = 0.8
    x = np.zeros((20000, 3))
    e = rng.normal(size=x.shape)
    for i in range(1, len(x)):
        x[i] = phi * x[i - 1] + e[i]
    tau = correlation_time(x)
    assert abs(tau - (1 + phi) / (1 - phi)) < 1.5, tau
    assert block_count(20000, tau, 3.0, 5) == 20000 // int(np.ceil(3.0 * tau))
    assert block_count(100, 40.0, 3.0, 5) == 5  # never fewer than min_blocks


def test_block_covariance_of_ar1_sums_matches_monte_carlo() -> None:
    """Var(sum x) estimated from blocks of one AR(1) record (phi = 0.9) agrees with the spread
    of the sum over 300 records; the delete-one estimate (G = n) is low by the factor tau."""
    rng = np.random.default_rng(1)
    phi, n = 0.9, 1200
    sums, est_block, est_one = [], [], []
    for _ in range(300):
        x = np.zeros(n)
        x[0] = rng.normal() / np.sqrt(1 - phi**2)
        e = rng.normal(size=n)
        for i in range(1, n):
            x[i] = phi * x[i - 1] + e[i]
        sums.append(x.sum())
        xc = (x - x.mean())[:, None]  # influence rows sum to zero, as in fit_line
        est_block.append(block_covariance(xc, block_count(n, correlation_time(xc), 3.0, 5))[0, 0])
        est_one.append(block_covariance(xc, n)[0, 0])
    true = float(np.var(sums))
    assert 0.7 < np.mean(est_block) / true < 1.15, np.mean(est_block) / true
    assert np.mean(est_one) / true < 0.1  # 1/tau = 0.053
