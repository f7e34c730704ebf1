"""Paced lock-step: the driver steps only on the torque command answering its last state
(matched by seq), applies exactly that command, and never applies a stale or unknown one."""

from __future__ import annotations

import time

from contract_harness import (
    LOCKSTEP_FREE,
    LOCKSTEP_UNKNOWN_SEQ,
    DriverClient,
    DriverFactory,
    same_torque,
)

QUIET_S = 0.5
"""How long the suite watches for a step that must not happen (no assertion on time: a
longer wait can only find more violations)."""


def _pending(c: DriverClient) -> int:
    """Stop answering and return the seq of the state now waiting for its answer."""
    answered = c.stop_answering()
    c.wait_seq(answered + 1)
    return answered + 1


def test_each_answer_is_applied_to_the_next_step(drivers: DriverFactory) -> None:
    """tau_measured of state k+1 is the command answering state k; no state skipped."""
    c = drivers(LOCKSTEP_FREE).client
    states = c.run_law(c.laws().hold, 50)
    sent = {cmd.answers_state_seq: cmd for cmd in c.sent}
    checked = 0
    for s in states[1:]:
        cmd = sent.get(s.seq - 1)
        assert cmd is not None, f"state {s.seq} exists but state {s.seq - 1} was never answered"
        assert same_torque(s.tau_measured, cmd.tau), (s.seq, s.tau_measured, cmd.tau)
        checked += 1
    assert checked == 50


def test_no_step_without_the_answering_command(drivers: DriverFactory) -> None:
    c = drivers(LOCKSTEP_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 5)
    p = _pending(c)
    time.sleep(QUIET_S)
    assert c.max_seq() == p, f"stepped to {c.max_seq()} with state {p} unanswered"
    cmd = c.send(laws.hold(c.by_seq[p]), p)
    nxt = c.wait_seq(p + 1)
    assert same_torque(nxt.tau_measured, cmd.tau)
    time.sleep(QUIET_S)
    assert c.max_seq() == p + 1, "one answer, more than one step"


def _not_applied_then_valid(c: DriverClient, answers_offset: int) -> None:
    """At the pending state p, a command answering p + answers_offset is not applied (no
    step); the valid answer to p that follows is applied."""
    laws = c.laws()
    c.run_law(laws.hold, 5)
    p = _pending(c)
    st = c.by_seq[p]
    bad = c.send(laws.hold(st) + laws.on_last_joints(5.0), p + answers_offset)
    time.sleep(QUIET_S)
    assert c.max_seq() == p, (
        f"a command answering {bad.answers_state_seq} made state {p} step")
    good = c.send(laws.hold(st), p)
    nxt = c.wait(lambda: c.by_seq.get(p + 1), (
        f"state {p + 1}: the valid answer to state {p}, sent after a command answering "
        f"{bad.answers_state_seq}, was not applied (driver wedged?)"), timeout=10.0)
    assert same_torque(nxt.tau_measured, good.tau), "applied torque is not the valid answer's"
    c.run_law(laws.hold, 3)  # leave it running normally


def test_late_answer_not_applied(drivers: DriverFactory) -> None:
    """A command answering an older state (late) is not applied; the valid one is."""
    _not_applied_then_valid(drivers(LOCKSTEP_FREE).client, -1)


def test_unknown_future_answer_not_applied(drivers: DriverFactory) -> None:
    """A command answering a state not published yet is not applied and does not block the
    valid answer (its own driver: a driver failing this may stay wedged)."""
    _not_applied_then_valid(drivers(LOCKSTEP_UNKNOWN_SEQ).client, +5)
