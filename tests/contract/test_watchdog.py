"""Real-time clock: the watchdog counts the driver's own ticks since the last fresh command;
after N ticks without one -> safe hold + SafetyEvent(watchdog_trip); recovery only after fresh
commands again AND an explicit re-enable (ControllerMode enabled=true on controller/mode).
A stall of the driver process: on the wall-clock plant (a robot's rule) its periods pass
for the plant too, so a stall of more than N periods trips the watchdog and is counted in
``missed_cycles``; on the ticks plant clock (a simulator-only rule) it does not age commands.

Asserted on sequence numbers, statuses, applied torques and events only. Our own answering
client runs on a shared machine: a trip it causes while streaming is re-enabled, not hidden
(the measured window is checked to start from a command that was applied)."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from contract_harness import (
    REALTIME_STALL,
    REALTIME_WALL_STALL,
    REALTIME_WATCHDOG,
    Driver,
    DriverClient,
    DriverConfig,
    DriverFactory,
    ModelLaws,
    re_enable,
    same_torque,
    stop,
)

from schemas import JointState, SafetyEvent, TorqueCommand

STARTUP_STEPS = 100
STREAM_TRIES = 20
"""Re-enables after the suite's own trips before a run of OK_RUN ok states must be seen."""
TRIP_TRIES = 3
"""Attempts at the watchdog's trip before the last command must have been applied."""
OK_RUN = 50
"""Consecutive ok states before the commands stop."""
QUIET_STEPS = 100
"""Steps watched for a recovery that must not happen."""
STALL_WATCH_PERIODS = 1000
"""Periods after a stall within which its jump must show (past the states still in flight)."""
REALTIME_STARTUP = DriverConfig(clock="realtime", attached=False, tag="startup")
"""A driver of its own for the start-up test: no other test may have commanded it, whatever
the order the tests run in."""

pytestmark = pytest.mark.slow


def _ok_run(c: DriverClient, n: int, skips: bool) -> bool:
    """The newest n states are ok and consecutive; with `skips` (a wall-clock plant, whose
    loaded driver may skip periods, counting them as missed cycles) at most n periods may be
    missing among them."""
    hi = c.max_seq()
    run = c.states_between(hi - (2 * n if skips else n) + 1, hi)[-n:]
    return len(run) == n and all(s.status == "ok" for s in run)


def _stream_until_ok(c: DriverClient, laws: ModelLaws, skips: bool) -> None:
    """Stream commands until OK_RUN consecutive ok states (re-enabling after own trips: on a
    loaded machine this suite's own answers are sometimes later than N periods); `skips`: as
    `_ok_run`."""
    c.set_law(laws.stream)
    for _ in range(STREAM_TRIES):
        give_up = c.max_seq() + 10 * OK_RUN

        def done(give_up: int = give_up) -> bool:
            return _ok_run(c, OK_RUN, skips) or c.max_seq() > give_up

        c.wait(done, "a run of ok states while streaming")
        if _ok_run(c, OK_RUN, skips):
            return
        re_enable(c, c.max_seq())
    raise AssertionError(f"no run of {OK_RUN} ok states while streaming: {c.latest()}")


def _first(states: list[JointState], pred: Callable[[JointState], bool]) -> JointState | None:
    return next((s for s in states if pred(s)), None)


def _stop_and_trip(c: DriverClient, ticks_plant: bool
                   ) -> tuple[TorqueCommand, JointState, SafetyEvent, JointState | None]:
    """Stop answering; wait for the trip. (the last command, the first state not ok, the
    watchdog_trip event, the first state that applied the last command or None)."""
    n_ev = c.n_events()
    answered = c.stop_answering()
    last_cmd = c.sent[-1]
    assert last_cmd.answers_state_seq == answered
    trip = c.wait(lambda: _first(c.states_between(answered + 1, c.max_seq()),
                                 lambda s: s.status != "ok"), "safe hold after commands stop")
    ev = c.wait(lambda: next((e for e in c.events_since(n_ev) if e.kind == "watchdog_trip"),
                             None), "SafetyEvent watchdog_trip")
    window = c.states_between(answered + 1, trip.seq)
    if ticks_plant:  # the plant waits for the process: no period goes unserved
        assert [s.seq for s in window] == list(range(answered + 1, trip.seq + 1)), \
            "missing states"
    return last_cmd, trip, ev, _first(window, lambda s: same_torque(s.tau_measured,
                                                                   last_cmd.tau))


def test_startup_held_without_fault(drivers: DriverFactory, _driver_pool: Any) -> None:
    """Until the first command after start-up the robot is held, without a fault (a fresh
    driver, stopped again after the test: a spinning one would load the others)."""
    d = drivers(REALTIME_STARTUP)
    try:
        c = d.client
        assert not c.sent, "this driver instance must not have been commanded yet"
        c.wait(lambda: c.max_seq() >= STARTUP_STEPS, f"{STARTUP_STEPS} steps after start-up")
        states = c.states_between(0, STARTUP_STEPS)
        not_held = [(s.seq, s.status) for s in states if s.status != "safe_hold"]
        assert not not_held, f"before the first command, not safe_hold: {not_held}"
        assert not c.events, [(e.kind, e.detail) for e in c.events]
    finally:
        stop(_driver_pool.running.pop(REALTIME_STARTUP).proc)


def test_watchdog_trips_after_n_ticks_and_needs_commands_and_re_enable(
    drivers: DriverFactory,
) -> None:
    d: Driver = drivers(REALTIME_WATCHDOG)
    c, n = d.client, d.n
    laws = c.laws()
    ticks_plant = "ticks_plant" in d.settings.capabilities

    # 1. commands stop: the newest one is held for N ticks, then safe hold + watchdog_trip.
    # On a wall-clock plant a loaded driver may skip periods (no state; counted as missed
    # cycles, which the watchdog counts too), and this suite's own lag may trip it before
    # the last command is applied: such an attempt is re-enabled and repeated.
    for _attempt in range(TRIP_TRIES):
        _stream_until_ok(c, laws, skips=not ticks_plant)
        last_cmd, trip, ev, applied = _stop_and_trip(c, ticks_plant)
        if applied is not None:
            break
        print(f"the last command (answering {last_cmd.answers_state_seq}) was not applied "
              f"before the trip at {trip.seq}: the suite's own lag; again")
        c.set_law(laws.stream)
        re_enable(c, c.max_seq())
    else:
        raise AssertionError(f"in {TRIP_TRIES} attempts the last command was never applied "
                             "before the trip: this suite's own answers lag too much here")
    assert applied is not None
    held = c.states_between(applied.seq + 1, trip.seq - 1)
    for s in held:
        assert s.status == "ok" and same_torque(s.tau_measured, last_cmd.tau), (
            f"state {s.seq}: the newest command is not held (zero-order hold): {s}")
    # the trip falls in the periods after the last state that still followed the command
    last_ok = held[-1] if held else applied
    ticks = trip.seq - applied.seq - 1
    assert n - 1 <= ticks and last_ok.seq - applied.seq <= n + 1, (
        f"tripped after {ticks} ticks without a fresh command, the last followed state "
        f"{last_ok.seq - applied.seq} after the last command (configured N = {n})")
    assert trip.status in ("safe_hold", "fault"), trip.status
    c.wait(lambda: c.max_seq() >= trip.seq + QUIET_STEPS, "steps in safe hold")
    hold = c.states_between(trip.seq, trip.seq + QUIET_STEPS)
    for s in hold:
        assert s.status in ("safe_hold", "fault"), f"state {s.seq} left safe hold: {s.status}"
        g = laws.gravity(s.q)
        expect = g - laws.hold_damping * np.asarray(s.dq)
        assert np.linalg.norm(np.asarray(s.tau_measured) - expect) < \
            0.05 * np.linalg.norm(g) + 0.5, f"state {s.seq}: not g(q) - D dq: {s.tau_measured}"
    print(f"watchdog: tripped after {ticks} ticks; event {ev.values}")

    # 2. re-enable without fresh commands: refused
    n_ev = c.n_events()
    mark = c.max_seq()
    c.request_enable()
    c.wait(lambda: c.max_seq() >= mark + QUIET_STEPS, "steps after a premature re-enable")
    assert all(s.status != "ok" for s in c.states_between(mark, c.max_seq())), \
        "re-enabled without fresh commands"
    assert not any(e.kind == "re_enabled" for e in c.events_since(n_ev))

    # 3. fresh commands alone: still held
    mark = c.max_seq()
    c.set_law(laws.stream)
    c.wait(lambda: c.max_seq() >= mark + QUIET_STEPS, "steps with fresh commands")
    resumed = c.states_between(mark + 1, mark + QUIET_STEPS)
    sent_taus = [cmd.tau for cmd in c.sent if cmd.answers_state_seq >= mark]
    for s in resumed:
        assert s.status != "ok", f"state {s.seq}: recovered without a re-enable"
        assert not any(same_torque(s.tau_measured, t) for t in sent_taus[-200:]), \
            f"state {s.seq}: a command was applied before the re-enable"

    # 4. fresh commands + re-enable: released, re_enabled event, commands applied again
    n_ev = c.n_events()
    ok = re_enable(c, c.max_seq())
    c.wait(lambda: any(e.kind == "re_enabled" for e in c.events_since(n_ev)),
           "SafetyEvent re_enabled")
    c.wait(lambda: c.max_seq() >= ok.seq + 20, "steps after the re-enable")
    c.stop_answering()
    sent_taus = [cmd.tau for cmd in c.sent]
    window = c.states_between(ok.seq, ok.seq + 20)
    applied_after = [s for s in window
                     if any(same_torque(s.tau_measured, t) for t in sent_taus[-300:])]
    # Released states apply the commands. Under load this test's own Python client can fall
    # more than N ticks behind right after the release, and the watchdog then trips again:
    # that is the watchdog working (tested above), so count applied states among the
    # released ones, not a fixed number of the 20.
    released = [s for s in window if s.status == "ok"]
    statuses = [s.status for s in window]
    assert len(applied_after) >= min(10, len(released) - 1) and applied_after, (
        f"commands are not applied after the re-enable: {len(applied_after)} of "
        f"{len(released)} released states; statuses {statuses}"
    )


def test_driver_stall_does_not_age_commands(drivers: DriverFactory) -> None:
    """Simulator-only rule (ticks plant clock): pause the driver process (SIGSTOP) for many
    times N ms while commands stream: on resuming it must not trip at once (its watchdog
    counts ticks, not wall time) and it counts the overrun."""
    d: Driver = drivers(REALTIME_STALL)
    if not {"stall", "ticks_plant"} <= d.settings.capabilities:
        pytest.skip("a simulator-only rule: the driver under test declares no 'stall' and "
                    "'ticks_plant' capabilities (its plant runs on wall time)")
    c, n = d.client, d.n
    laws = c.laws()
    before = c.fresh_counters()
    for _attempt in range(3):
        _stream_until_ok(c, laws, skips=False)
        n_ev = c.n_events()
        os.killpg(d.proc.pid, signal.SIGSTOP)
        try:
            time.sleep(max(0.3, 15 * n * 1e-3))
            stalled_at = c.max_seq()
        finally:
            os.killpg(d.proc.pid, signal.SIGCONT)
        if c.by_seq[stalled_at].status == "ok":
            break
        # the suite's own lag tripped the watchdog just before the stall: try again
    else:
        raise AssertionError("could not stall the driver while it was following commands")
    c.wait(lambda: c.max_seq() >= stalled_at + 3 * n, "steps after the stall")
    after_stall = c.states_between(stalled_at, stalled_at + n - 1)
    c.stop_answering()
    counters = c.fresh_counters()
    early = [e.kind for e in c.events_since(n_ev)]
    assert all(s.status == "ok" for s in after_stall), (
        f"held right after its own stall (commands aged by wall time?): "
        f"{[(s.seq, s.status) for s in after_stall]}; events {early}")
    assert "overruns" in counters, f"no 'overruns' counter: {sorted(counters)}"
    assert counters["overruns"] > before.get("overruns", 0), "the stall was not counted"


def test_driver_stall_on_the_wall_clock_plant_trips_and_counts_missed_cycles(
    drivers: DriverFactory,
) -> None:
    """The robot's rule: pause the driver process for many times N periods while commands
    stream. The plant's time went on: every period of the stall is a missed cycle
    (``missed_cycles``), the first state after it is many periods on (the skipped periods
    were stepped), and when the arm was following commands just before, the watchdog trips
    (N missed in a row). Whether the arm was ok before the stall is up to this suite's own
    Python client on a loaded machine; the counting is not."""
    d: Driver = drivers(REALTIME_WALL_STALL)
    if "stall" not in d.settings.capabilities:
        pytest.skip("the driver under test declares no 'stall' capability (SIGSTOP/SIGCONT)")
    c, n = d.client, d.n
    c.set_law(c.laws().stream)
    start = c.max_seq()
    c.wait(lambda: c.max_seq() >= start + 200, "states while streaming")
    stall_s = max(0.3, 15 * n * 1e-3)
    before = c.fresh_counters()
    n_ev = c.n_events()
    os.killpg(d.proc.pid, signal.SIGSTOP)
    try:
        time.sleep(stall_s)
        stalled_at = c.max_seq()
    finally:
        os.killpg(d.proc.pid, signal.SIGCONT)
    was_ok = c.by_seq[stalled_at].status == "ok"
    # the skipped periods show as a jump of the state seq after the stall; states published
    # just before it may still have been on their way when `stalled_at` was read (a loaded
    # machine: many of them), so the jump is looked for until well past them
    watch = stalled_at + 3 * n + STALL_WATCH_PERIODS
    c.wait(lambda: c.max_seq() >= watch, "steps after the stall")
    seqs = [s.seq for s in c.states_between(stalled_at, watch)]
    jump = max(b - a for a, b in zip(seqs, seqs[1:], strict=False))
    assert jump > n, (
        f"no jump of more than {n} periods in the states after a {stall_s} s stall "
        f"({seqs[:40]}...): "
        "the plant paused with the process")
    if was_ok:
        c.wait(lambda: any(e.kind == "watchdog_trip" for e in c.events_since(n_ev)),
               "a watchdog trip after the stall")
    c.stop_answering()
    counters = c.fresh_counters()
    assert "missed_cycles" in counters, f"no 'missed_cycles' counter: {sorted(counters)}"
    missed = counters["missed_cycles"] - before.get("missed_cycles", 0)
    assert missed >= int(stall_s * 1000) - 5 * n, (
        f"{missed} missed cycles counted for a {stall_s} s stall")
