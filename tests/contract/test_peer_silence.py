"""Paced lock-step: a peer silent for the long limit (here 1 s) is a fault: SafetyEvent(fault),
safe hold, status fault; recovery needs fresh answers again AND an explicit re-enable."""

from __future__ import annotations

import numpy as np
from contract_harness import (
    LOCKSTEP_FAULT,
    DriverClient,
    DriverFactory,
    re_enable,
    same_torque,
)

QUIET_STEPS = 100


def _applied_any(c: DriverClient, lo: int, hi: int, since_answer: int) -> list[int]:
    taus = [cmd.tau for cmd in c.sent if cmd.answers_state_seq >= since_answer]
    return [s.seq for s in c.states_between(lo, hi)
            if any(same_torque(s.tau_measured, t) for t in taus[-400:])]


def test_silent_peer_is_a_fault_until_fresh_answers_and_re_enable(
    drivers: DriverFactory,
) -> None:
    c = drivers(LOCKSTEP_FAULT).client
    laws = c.laws()
    c.run_law(laws.stream, 20)
    n_ev = c.n_events()
    answered = c.stop_answering()
    ev = c.wait(lambda: next((e for e in c.events_since(n_ev) if e.kind == "fault"), None),
                "SafetyEvent fault after the controller fell silent", timeout=60.0)
    fault = c.wait(lambda: next((s for s in c.states_between(answered + 1, c.max_seq())
                                 if s.status == "fault"), None), "status fault")
    assert fault.seq <= answered + 2, f"stepped on after the silence: fault at {fault.seq}"
    c.wait(lambda: c.max_seq() >= fault.seq + QUIET_STEPS, "steps in safe hold")
    for s in c.states_between(fault.seq + 1, fault.seq + QUIET_STEPS):
        assert s.status == "fault", (s.seq, s.status)
        g = laws.gravity(s.q)
        expect = g - laws.hold_damping * np.asarray(s.dq)
        assert np.linalg.norm(np.asarray(s.tau_measured) - expect) < \
            0.05 * np.linalg.norm(g) + 0.5, f"state {s.seq}: not safe hold"
    print(f"fault event: {ev.detail}")

    # a re-enable without answers: refused
    mark = c.max_seq()
    n_ev = c.n_events()
    c.request_enable()
    c.wait(lambda: c.max_seq() >= mark + QUIET_STEPS, "steps after a premature re-enable")
    assert all(s.status == "fault" for s in c.states_between(mark, c.max_seq()))
    assert not any(e.kind == "re_enabled" for e in c.events_since(n_ev))

    # fresh answers alone: still faulted, nothing applied
    mark = c.max_seq()
    c.set_law(laws.stream)
    c.wait(lambda: c.max_seq() >= mark + QUIET_STEPS, "steps with fresh answers")
    assert all(s.status == "fault" for s in c.states_between(mark + 1, mark + QUIET_STEPS))
    assert not _applied_any(c, mark + 1, mark + QUIET_STEPS, mark), "applied before re-enable"

    # fresh answers + re-enable: released, event, answers applied
    n_ev = c.n_events()
    ok = re_enable(c, c.max_seq())
    c.wait(lambda: any(e.kind == "re_enabled" for e in c.events_since(n_ev)),
           "SafetyEvent re_enabled")
    c.wait(lambda: c.max_seq() >= ok.seq + 20, "steps after the re-enable")
    c.stop_answering()
    assert len(_applied_any(c, ok.seq, ok.seq + 20, ok.seq - 50)) >= 15
