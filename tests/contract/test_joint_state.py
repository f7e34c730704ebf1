"""Joint state and wrench streams: seq counting up, the declared fields, units and frames."""

from __future__ import annotations

import math

import numpy as np
from contract_harness import PHYSICAL_FREE, STATUSES, DriverFactory

TOOL_WEIGHT_TOL_N = 1.5
"""|f| at rest in free space [N]: the nominal tool alone weighs 0.6 kg * 9.81 = 5.9 N, so an
uncompensated (or sign-flipped) tool weight cannot pass; a sensor's residual bias can."""
TOOL_MOMENT_TOL_NM = 0.15


def test_joint_state_seq_fields_and_units(drivers: DriverFactory) -> None:
    """seq counts up by one per step, sim_step with it; a gap (a wall-time plant's periods the
    driver's stalled process could not serve) is counted in ``missed_cycles``; q, dq,
    tau_measured are n finite numbers (n = the robot's joint count) in rad, rad/s, N m inside
    the robot's limits; status is a contract word."""
    d = drivers(PHYSICAL_FREE)
    c = d.client
    laws = c.laws()
    before = c.latest_counters()
    states = c.run_law_ok(laws.hold, 60, recover=laws.hold)
    seqs = [s.seq for s in states]
    assert len(seqs) >= 2, seqs
    if d.cfg.clock == "lockstep":  # no period passes unserved: every step is published
        assert len(seqs) == 61, seqs
    assert all(s.sim_step - s.seq == states[0].sim_step - seqs[0] for s in states), (
        "seq and sim_step do not move together", [(s.seq, s.sim_step) for s in states])
    gaps = [b - a - 1 for a, b in zip(seqs, seqs[1:], strict=False)]
    assert all(g >= 0 for g in gaps), f"seq not counting up: {seqs}"
    if sum(gaps):
        missed = c.fresh_counters().get("missed_cycles", 0) - before.get("missed_cycles", 0)
        assert missed >= sum(gaps), (
            f"{sum(gaps)} periods skipped in {seqs[0]}..{seqs[-1]}, only {missed} counted as "
            "missed cycles")
    lo, hi = laws.position_limits[:, 0], laws.position_limits[:, 1]
    for s in states:
        for name in ("q", "dq", "tau_measured"):
            v = getattr(s, name)
            assert len(v) == laws.n and all(math.isfinite(x) for x in v), (name, s)
        q = np.asarray(s.q)
        assert np.all(q >= lo) and np.all(q <= hi), f"q outside the limits [rad]: {s}"
        assert np.all(np.abs(s.dq) <= laws.velocity_limits), f"dq above limits: {s}"
        assert np.all(np.abs(s.tau_measured) <= laws.torque_limits + 1e-9), s
        assert s.status in STATUSES
    # gravity included [N m]: held at rest, the applied torque is the model's g(q) (+- model
    # error), not 0 and not in other units
    last = states[-1]
    g = laws.gravity(last.q)
    assert np.linalg.norm(np.asarray(last.tau_measured) - g) < 0.05 * np.linalg.norm(g) + 0.5


def test_wrench_per_step_with_state_seq(drivers: DriverFactory) -> None:
    """One Wrench per joint state, state_seq naming it, (f, n) 3 + 3 finite numbers."""
    c = drivers(PHYSICAL_FREE).client
    states = c.run_law(c.laws().hold, 40)
    for s in states[1:]:
        w = c.wait_wrench(s.seq)
        assert len(w.force) == 3 and len(w.torque) == 3
        assert all(math.isfinite(x) for x in (*w.force, *w.torque)), w


def test_wrench_tool_weight_compensated_at_rest(drivers: DriverFactory) -> None:
    """In free space at rest the wrench is ~0: bias- and tool-weight-compensated."""
    c = drivers(PHYSICAL_FREE).client
    laws = c.laws()
    states = c.run_law_ok(laws.hold, 200, recover=laws.hold)
    tail = states[-50:]
    assert max(float(np.max(np.abs(s.dq))) for s in tail) < 0.02, "arm not at rest"
    ws = [c.wait_wrench(s.seq) for s in tail]
    f = np.mean([w.force for w in ws], axis=0)
    n = np.mean([w.torque for w in ws], axis=0)
    assert np.linalg.norm(f) < TOOL_WEIGHT_TOL_N, f"|f| at rest {f} N: tool weight not removed"
    assert np.linalg.norm(n) < TOOL_MOMENT_TOL_NM, f"|n| at rest {n} N m"
