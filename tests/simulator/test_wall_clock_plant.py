"""The wall-clock plant and the hosted controller, on a scripted clock (no wall time).

The simulator node runs its real-time loop in this thread on an `InMemoryBus`, with its
deadline clock driven by a fake `perf_counter` that advances one period per tick and jumps
once (a stall of the process). Real MuJoCo, the real controller stage, the real watchdog."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest

from schemas import NodeStats, SafetyEvent
from screwrail.bus import InMemoryBus
from screwrail.runtime.config import NodeConfig
from services.simulator.node import MAX_CATCH_UP, SimNodeConfig, SimulatorNode
from services.simulator.rtclock import ClockSettings, DeadlineClock

PERIOD_NS = 1_000_000


class ScriptedClock:
    """`perf_counter_ns` that moves 0.2 periods per reading, plus `stalls` {tick: ns} once."""

    def __init__(self, stalls: dict[int, int]) -> None:
        self.now = 0
        self.stalls = dict(stalls)
        self.ticks = 0

    def now_ns(self) -> int:
        self.now += PERIOD_NS // 5
        return self.now

    def sleep(self, s: float) -> None:
        self.ticks += 1
        self.now += int(s * 1e9)
        self.now += self.stalls.pop(self.ticks, 0)


@pytest.fixture(autouse=True)
def _restore_switch_interval() -> Iterator[None]:
    old = sys.getswitchinterval()
    yield
    sys.setswitchinterval(old)


def run_node(steps: int, stalls: dict[int, int], host: tuple[str, ...] = ("controller",),
             plant_clock: str = "wall") -> tuple[SimulatorNode, list[SafetyEvent],
                                                 dict[str, NodeStats]]:
    bus = InMemoryBus()
    events: list[SafetyEvent] = []
    stats: dict[str, NodeStats] = {}
    bus.subscribe("screwrail/wall/events/safety",
                  lambda k, m: events.append(m))  # type: ignore[arg-type]
    bus.subscribe("screwrail/wall/stats/*",
                  lambda k, m: stats.__setitem__(m.service, m))  # type: ignore[attr-defined]
    cfg = NodeConfig(service="simulator", robot="wall", clock="realtime", stats_period_s=60.0)
    node = SimulatorNode(cfg, bus, SimNodeConfig(scenario="hold", max_steps=steps, host=host,
                                                 plant_clock=plant_clock))
    clock = ScriptedClock(stalls)
    node._rt_clock = DeadlineClock(ClockSettings(), now_ns=clock.now_ns, sleep=clock.sleep)
    node.run_hosted() if host else node.run_realtime()
    node.publish_stats()
    return node, events, stats


def test_a_stall_is_stepped_on_the_wall_clock_and_trips_the_watchdog() -> None:
    """A 30-period stall of the loop: the 30 periods are stepped with the held torque
    (missed cycles), the watchdog (N = 20) trips once, and the step count keeps wall time."""
    node, events, stats = run_node(400, {200: 30 * PERIOD_NS})
    c = node.counters()
    assert c["catch_up_steps"] == 29, c  # the stall's period itself is the late tick
    assert c["missed_cycles"] == 29, c
    assert c["watchdog_trips"] == 1 and [e.kind for e in events] == ["watchdog_trip"]
    assert c["rt.periods"] == c["steps"] == 400
    assert c["rt.on_time"] >= 150, c  # before the stall every torque was on time
    hosted = stats["controller"].counters
    assert hosted["hosted_by_simulator"] == 1 and hosted["commands"] > 150, hosted


def test_a_long_stall_steps_at_most_the_catch_up_bound_and_counts_the_rest() -> None:
    node, _, _ = run_node(400, {100: 500 * PERIOD_NS})
    c = node.counters()
    assert c["catch_up_steps"] == MAX_CATCH_UP
    assert c["catch_up_dropped"] == 499 - MAX_CATCH_UP
    assert c["missed_cycles"] == 499
    assert c["rt.periods"] == c["steps"] + c["catch_up_dropped"]


def test_a_short_lateness_is_caught_up_by_the_following_ticks_not_skipped() -> None:
    """5 periods late (under the 20 ms resync): nothing skipped, the next ticks run without
    sleeping, each with the hosted controller's torque; no trip."""
    node, events, _ = run_node(300, {100: 5 * PERIOD_NS})
    c = node.counters()
    assert c.get("catch_up_steps", 0) == 0 and c["watchdog_trips"] == 0 and not events
    assert c["missed_cycles"] == 0, c


def test_the_ticks_plant_clock_pauses_the_physics_in_a_stall() -> None:
    """The simulator-only rule: the stall's periods are not stepped, nothing trips."""
    node, events, _ = run_node(400, {200: 30 * PERIOD_NS}, plant_clock="ticks")
    c = node.counters()
    assert c.get("catch_up_steps", 0) == 0 and c["watchdog_trips"] == 0 and not events
