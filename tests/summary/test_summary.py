"""The whole-task scenario's operator, the stack's end signal, and the summary's verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas import NodeStats
from screwrail.bus import InMemoryBus
from screwrail.runtime.scenarios import DEFAULT_SCENARIO, TaskSequence, get_scenario
from screwrail.runtime.stack_end import END_COUNTER, end_key, is_end, watch_end
from services.summary.core import Constrained, deviation, realtime_loop, verdict

TICK_S = 0.02  # the operator's lock-step tick (SCREWRAIL_TICK_EVERY = 20 steps)


def run_operator(seed: int = 0) -> tuple[TaskSequence, list]:
    sc = get_scenario(DEFAULT_SCENARIO)
    op = sc.make_operator(seed)
    assert isinstance(op, TaskSequence)
    samples = [op.step(k * TICK_S) for k in range(int(sc.end_s / TICK_S) + 1)]
    return op, samples


def rising(levels: list[bool]) -> int:
    return sum(1 for a, b in zip(levels, levels[1:], strict=False) if b and not a)


def test_the_default_scenario_is_the_whole_door_task() -> None:
    sc = get_scenario(DEFAULT_SCENARIO)
    assert sc.scene == "revolute_r30" and sc.mode == "IDENT"
    assert sc.follow_up is not None and sc.follow_up.mode == "C4"
    assert sc.end_steps() == round(sc.end_s * 1e3) > 0
    op, samples = run_operator()
    # demonstrate with identify (pressed at start and end), then constrain pressed once
    assert rising([s.buttons.identify for s in samples]) == 2
    assert rising([s.buttons.constrain for s in samples]) == 1
    first_constrain = next(i for i, s in enumerate(samples) if s.buttons.constrain)
    last_identify = max(i for i, s in enumerate(samples) if s.buttons.identify)
    assert first_constrain > last_identify
    assert all(s.buttons.enable for s in samples)
    # without haptic pauses the task ends with margin before the scenario's end
    assert op.finished
    # the second part starts where the first ended (no jump beyond the operator's noise)
    assert op.second is not None
    k = next(i for i, s in enumerate(samples) if i * TICK_S >= op._switch_at)  # noqa: SLF001
    jump = np.linalg.norm(samples[k].T_base_tcp[:3, 3] - samples[k - 1].T_base_tcp[:3, 3])
    assert jump < 0.01
    # and closes the door back along the same hinge
    assert np.allclose(op.second.task.axis, -op.first.task.axis)
    assert np.allclose(op.second.task.point, op.first.task.point)


def test_the_operator_is_deterministic_per_seed() -> None:
    a = [s.T_base_tcp for s in run_operator(3)[1]]
    b = [s.T_base_tcp for s in run_operator(3)[1]]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_the_simulators_final_stats_end_the_stack() -> None:
    bus = InMemoryBus()
    ended: list[bool] = []
    watch_end(bus, "indy7", lambda: ended.append(True))
    running = NodeStats(seq=0, stamp=0.0, service="simulator", counters={"steps": 5})
    final = NodeStats(seq=1, stamp=1.0, service="simulator", counters={END_COUNTER: 1})
    assert not is_end(running) and is_end(final)
    bus.publish(end_key("indy7"), running)
    assert ended == []
    bus.publish(end_key("indy7"), final)
    bus.publish(end_key("indy7"), final)
    assert ended == [True]  # once


def _screw(kind: str = "revolute", axis: float = 0.2, point: float | None = 1.0) -> dict:
    return {"kind": kind, "axis_error_deg": axis, "axis_location_error_mm": point}


@pytest.mark.parametrize(
    ("screw", "stops", "why"),
    [
        (_screw(), 0, None),
        (None, 0, "no constraint"),
        (_screw(kind="prismatic"), 0, "not revolute"),
        (_screw(axis=1.5), 0, "axis error"),
        (_screw(point=7.0), 0, "axis point error"),
        (_screw(point=None), 0, "axis point error"),
        (_screw(axis=math.nan), 0, "axis error"),
        (_screw(), 1, "protective stop"),
    ],
)
def test_verdict(screw: dict | None, stops: int, why: str | None) -> None:
    v = verdict(screw, stops)
    assert v["passed"] is (why is None)
    if why is not None:
        assert any(why in r for r in v["reasons"]), v["reasons"]


def test_no_estimate_no_deviation() -> None:
    d = deviation(None, Constrained(positions=[[0.0, 0.0, 0.0]]))
    assert d["n"] == 0 and d["max_mm"] is None


def test_realtime_loop_figures_from_the_simulators_counters() -> None:
    """Whole run (no first stats) and a window between two NodeStats: fractions of the
    window's periods, the whole run's longest stall unless the caller gives one."""
    first = {"rt.periods": 1000, "rt.on_time": 900, "missed_cycles": 10, "watchdog_trips": 0,
             "resyncs": 1, "catch_up_steps": 5, "rt.longest_stall_us": 3000}
    last = {"rt.periods": 3000, "rt.on_time": 2500, "missed_cycles": 110, "watchdog_trips": 2,
            "resyncs": 4, "catch_up_steps": 45, "rt.longest_stall_us": 41000, "rt.fifo": 1}
    whole = realtime_loop(last)
    assert whole["periods"] == 3000 and whole["on_time_fraction"] == 2500 / 3000
    assert whole["missed_fraction"] == 110 / 3000 and whole["longest_stall_ms"] == 41.0
    assert whole["scheduling"] == "SCHED_FIFO" and whole["watchdog_trips"] == 2
    window = realtime_loop(last, first, longest_stall_ms=7.5, scheduling="normal")
    assert window == {"periods": 2000, "on_time_fraction": 0.8, "missed_cycles": 100,
                      "missed_fraction": 0.05, "longest_stall_ms": 7.5, "watchdog_trips": 2,
                      "resyncs": 3, "catch_up_steps": 40, "scheduling": "normal"}
    assert math.isnan(realtime_loop({})["on_time_fraction"])
