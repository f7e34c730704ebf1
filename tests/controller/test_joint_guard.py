"""The joint guard's per-step float path equals its numpy form bitwise (oracle)."""

from __future__ import annotations

import numpy as np

from robots import indy7
from services.controller.safety import JointGuard


def test_float_guard_equals_numpy_guard_bitwise() -> None:
    lim = indy7.POSITION_LIMITS
    guard = JointGuard(lim[:, 0], lim[:, 1], indy7.VELOCITY_LIMITS)
    rng = np.random.default_rng(7)
    active_seen = 0
    for _ in range(500):
        # positions around the margins of both limits, velocities around the fraction
        q = rng.uniform(lim[:, 0] - 0.05, lim[:, 1] + 0.05)
        edge = rng.random(6) < 0.5
        q[edge] = np.where(rng.random(edge.sum()) < 0.5, lim[edge, 0], lim[edge, 1]) + \
            rng.uniform(-0.3, 0.3, edge.sum())
        dq = rng.uniform(-1.0, 1.0, 6) * indy7.VELOCITY_LIMITS
        dq[rng.random(6) < 0.2] = 0.0
        A = rng.normal(size=(6, 6))
        M = A @ A.T + np.eye(6)
        tau, active = guard.torque(q, dq, M)
        ref, ref_active = guard.torque_numpy(q, dq, M)
        assert active == ref_active
        np.testing.assert_array_equal(tau, ref)
        active_seen += active
    assert active_seen > 100  # the active branch was exercised


def test_guard_with_nan_takes_the_numpy_path() -> None:
    lim = indy7.POSITION_LIMITS
    guard = JointGuard(lim[:, 0], lim[:, 1], indy7.VELOCITY_LIMITS)
    q = np.zeros(6)
    q[2] = np.nan
    tau, _ = guard.torque(q, np.zeros(6), np.eye(6))
    assert np.isnan(tau[2])
