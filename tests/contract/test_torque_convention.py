"""The torque command is the full joint torque, gravity included: commanding the model's
g(q) holds the arm, commanding zero lets it fall the way gravity pulls."""

from __future__ import annotations

import numpy as np
from contract_harness import PHYSICAL_FREE, DriverFactory

STEPS = 200
HOLD_DRIFT_RAD = 0.01
"""Largest joint drift [rad] over STEPS steps of pure g(q) (the plant differs from the
nominal model: friction, payload, inertia; a driver adding its own gravity on top, or
ignoring the command, moves far more)."""
FALL_FACTOR = 10.0
"""Under zero torque the arm must move at least this many times more than under g(q)."""


def test_gravity_torque_holds_and_zero_torque_falls(drivers: DriverFactory) -> None:
    c = drivers(PHYSICAL_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 100)  # at rest
    held = c.run_law_ok(laws.g, STEPS, recover=laws.hold)
    assert all(s.status == "ok" for s in held[1:]), [s.status for s in held]
    drift = np.asarray(held[-1].q) - np.asarray(held[0].q)
    fall = c.run_law_ok(laws.zero, STEPS, recover=laws.hold)
    assert all(s.status == "ok" for s in fall[1:]), [s.status for s in fall]
    q0 = np.asarray(fall[0].q)
    dq_fall = np.asarray(fall[-1].q) - q0
    c.run_law(laws.hold, 300)  # catch the arm again
    assert np.max(np.abs(drift)) < HOLD_DRIFT_RAD, f"g(q) did not hold the arm: drift {drift}"
    assert np.linalg.norm(dq_fall) > FALL_FACTOR * max(float(np.linalg.norm(drift)), 1e-4), (
        f"zero torque did not make the arm fall: {dq_fall} (drift under g(q) {drift})")
    g = laws.gravity(q0)
    # the potential energy V (dV/dq = g) decreases: dV ~ g . dq < 0
    assert float(g @ dq_fall) < 0.0, f"fell against gravity: g {g}, dq {dq_fall}"
    # and along the free-fall direction -M^-1 g (friction may stop joints with small g)
    down = -np.linalg.solve(laws.mass_matrix(q0), g)
    cos = float(down @ dq_fall / (np.linalg.norm(down) * np.linalg.norm(dq_fall)))
    assert cos > 0.8, f"fall {dq_fall} is not along -M^-1 g {down} (cos {cos:.2f})"
