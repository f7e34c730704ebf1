"""Real-time clock over real processes: the watchdog trips when the controller dies, the arm
is held, and it recovers after a restart plus an explicit re-enable. Asserts on events, step
counts and statuses, never on wall-clock time (spurious trips on a loaded machine are
re-enabled and counted, not hidden)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from schemas import JointState, Message, SafetyEvent
from screwrail.bus import ZenohBus
from screwrail.runtime.enable import request_enable


class Watch:
    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.last: JointState | None = None
        self.events: list[SafetyEvent] = []
        self.non_finite = 0

    def __call__(self, key: str, msg: Message) -> None:
        with self.cond:
            if isinstance(msg, JointState):
                self.last = msg
                if not all(math.isfinite(v) for v in msg.q):
                    self.non_finite += 1
            elif isinstance(msg, SafetyEvent):
                self.events.append(msg)
            self.cond.notify_all()

    def wait(self, pred: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        with self.cond:
            while not pred():
                left = deadline - time.monotonic()
                assert left > 0, f"timed out waiting for {what}; last={self.last}"
                self.cond.wait(left)


@pytest.mark.parametrize("clock", ["realtime", pytest.param("lockstep", marks=pytest.mark.xfail(
    reason="open gap: the fault's recovery needs the controller's answers within the "
    "watchdog's 20 steps on the simulator's own 1 kHz clock; in 1 of 3 full-suite runs on a "
    "2-core machine they never were within 120 s (passes in the others)", strict=False))])
def test_watchdog_trips_holds_and_recovers_after_re_enable(
    router: str, procs: Any, clock: str
) -> None:
    """realtime: the watchdog trips after 20 own steps; lockstep: the peer-silence fault after
    1 s. Both hold the arm and need fresh commands plus a re-enable."""
    w = Watch()
    rt = ["--connect", router, "--clock", clock]
    trip_kind = "watchdog_trip" if clock == "realtime" else "fault"
    held = "safe_hold" if clock == "realtime" else "fault"
    with ZenohBus.connect(router) as bus:
        bus.subscribe("screwrail/indy7/state/joint", w)
        bus.subscribe("screwrail/indy7/events/safety", w)
        # the split grouping on the ticks plant clock (the rules, not the loop's timing; see
        # tests/reliability/reliability_harness.py)
        plant = ["--plant-clock", "ticks"] if clock == "realtime" else []
        procs.spawn(["run", "simulator", *rt, *plant], "simulator")
        ctl = procs.spawn(["run", "controller", *rt], "controller")
        seq = 0

        def ok_for(n: int) -> Callable[[], bool]:
            start: list[int] = []

            def pred() -> bool:
                st = w.last
                if st is None or st.status != "ok":
                    start.clear()
                    return False
                if not start:
                    start.append(st.sim_step)
                return st.sim_step - start[0] >= n

            return pred

        def re_enable_until_ok(timeout: float) -> None:
            nonlocal seq
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                request_enable(bus, "indy7", "N1", seq)
                seq += 1
                try:
                    w.wait(ok_for(200), 1.0, "ok")
                    return
                except AssertionError:
                    continue
            raise AssertionError(f"not re-enabled within {timeout} s: {w.events[-3:]}")

        w.wait(lambda: w.last is not None, 120, "first state")
        re_enable_until_ok(120)  # commands flowing (a start-up stall may have tripped it)
        with w.cond:
            n_trips_before = sum(e.kind == trip_kind for e in w.events)
            step_at_kill = w.last.sim_step if w.last else 0
        ctl.kill()
        ctl.wait(timeout=10)
        w.wait(lambda: sum(e.kind == trip_kind for e in w.events) > n_trips_before, 60,
               f"a {trip_kind} event after the kill")
        trip = [e for e in w.events if e.kind == trip_kind][-1]
        assert trip.source == "simulator"
        if clock == "realtime":
            assert trip.values["steps_without_command"] >= 20
        else:
            assert trip.values["silent_s"] == 1.0
        w.wait(lambda: w.last is not None and w.last.status == held
               and w.last.sim_step > step_at_kill + 100, 60, "safe hold advancing")
        # a re-enable without a controller is refused: still held
        request_enable(bus, "indy7", "N1", seq)
        seq += 1
        held_at = w.last.sim_step if w.last else 0
        w.wait(lambda: w.last is not None and w.last.sim_step > held_at + 200, 60, "steps")
        assert w.last is not None and w.last.status == held
        procs.spawn(["run", "controller", *rt], "controller2")
        re_enable_until_ok(120)
        assert any(e.kind == "re_enabled" for e in w.events)
        assert w.non_finite == 0
        assert not any(e.kind == "protective_stop" for e in w.events)
