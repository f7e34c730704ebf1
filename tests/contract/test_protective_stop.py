"""Protective stop: a wrench above the limit (100 N / 30 N m) latches safe hold, publishes a
SafetyEvent(protective_stop) with the norms, sets status protective_stop; only an explicit
re-enable (ControllerMode enabled=true on controller/mode) releases it."""

from __future__ import annotations

import numpy as np
from contract_harness import PHYSICAL_PSTOP, DriverFactory, re_enable, same_torque

PUSH_N = 160.0  # ramped: crosses the 100 N limit part-way
FORCE_LIMIT_N = 100.0
MOMENT_LIMIT_NM = 30.0
LATCH_STEPS = 150
"""Steps of harmless commands after the stop during which it must stay latched."""


def test_protective_stop_latches_until_re_enabled(drivers: DriverFactory) -> None:
    c = drivers(PHYSICAL_PSTOP).client
    laws = c.laws()
    c.run_law(laws.hold, 100)
    n_ev = c.n_events()
    start = c.max_seq()
    c.set_law(laws.push(np.array([0.0, 0.0, -PUSH_N]), ramp_steps=300))
    try:
        first = c.wait(lambda: next((s for s in c.states_between(start, c.max_seq())
                                     if s.status == "protective_stop"), None),
                       "status protective_stop while pushing above the limit")
        ev = c.wait(lambda: next((e for e in c.events_since(n_ev)
                                  if e.kind == "protective_stop"), None),
                    "SafetyEvent protective_stop")
        c.wait(lambda: c.max_seq() >= first.seq + 50, "50 steps after the stop")
    finally:
        c.stop_answering()
    assert ev.values.get("force_norm_N", 0.0) > FORCE_LIMIT_N or \
        ev.values.get("moment_norm_Nm", 0.0) > MOMENT_LIMIT_NM, ev
    assert "force_norm_N" in ev.values and "moment_norm_Nm" in ev.values, ev.values
    pushing = [cmd.tau for cmd in c.sent if cmd.answers_state_seq >= first.seq - 5]
    after = c.states_between(first.seq + 1, first.seq + 50)
    for s in after:
        assert s.status == "protective_stop", f"not latched at state {s.seq}: {s.status}"
        assert not any(same_torque(s.tau_measured, t) for t in pushing), (
            f"state {s.seq}: a pushing command was applied during the protective stop")
    # harmless commands: still latched (no automatic release)
    calm = c.run_law(laws.hold, LATCH_STEPS)
    assert all(s.status == "protective_stop" for s in calm[1:]), \
        f"released without a re-enable: {sorted({s.status for s in calm})}"
    # explicit re-enable while the wrench is below the limit: released, event, commands apply
    n_ev = c.n_events()
    start = c.max_seq()
    c.set_law(laws.hold)
    try:
        ok = re_enable(c, start)
        c.wait(lambda: any(e.kind == "re_enabled" for e in c.events_since(n_ev)),
               "SafetyEvent re_enabled")
        c.wait(lambda: c.max_seq() >= ok.seq + 5, "steps after the release")
    finally:
        c.stop_answering()
    # applied again: lock-step applies the answer to the previous state, real time the
    # newest command received
    recent = [cmd.tau for cmd in c.sent[-400:]]
    for s in c.states_between(ok.seq + 1, ok.seq + 5):
        assert s.status == "ok" and any(same_torque(s.tau_measured, t) for t in recent), s

