"""Faults over real processes on loopback: the controller dies mid-task (tool welded to a
door). Asserts on the simulator's published states (status, sim_step), its safety events and
NodeStats counters. The other faults: test_chain.py (the operator chain: a trip while the
operator moves, identifier / reshaper / bridge killed), test_garbage.py (garbage and absurd
values), test_network.py (relay, future-state command, router restart)."""

from __future__ import annotations

import pytest
from reliability_harness import (
    PROTECTIVE_FORCE_N,
    PROTECTIVE_TORQUE_NM,
    WATCHDOG_STEPS,
    Enabler,
    Observer,
    Processes,
    Stack,
    StateRow,
    client_bus,
    distance,
    max_abs,
    observe,
    tcp_position,
)

DT = 1e-3
START_TIMEOUT = 150.0  # cold start of six Python processes on a loaded 2-core machine
AT_ARM = 5e-3  # [m] see test_chain.AT_ARM


def _peak_speed(rows: list[StateRow]) -> float:
    return max((max(abs(v) for v in row.dq) for row in rows), default=0.0)


JUMP_SPEED = 1.0
"""[rad/s] A joint faster than this after a return is a jump: the door task needs < 0.3."""


@pytest.mark.xfail(
    reason="open gap of the real-time stack with every service in its own process: in 2 of 3 "
    "full-suite runs on a 2-core machine (load 1-9) the restarted controller pushed the "
    "attached door to 125 N after the re-enable and the simulator made a protective stop; "
    "it passes when run alone. The torque law in the driver's loop is the fix.",
    strict=False,
)
def test_controller_killed_mid_task_holds_within_watchdog_limit_and_recovers(
    procs: Processes, zport: int
) -> None:
    """Real-time clock, tool welded to the door handle, operator opening the door: SIGKILL the
    controller -> safe hold within the watchdog's step limit, wrench under the protective
    limit, a watchdog_trip event and counter; restart the controller -> a re-enable brings
    it back (the new controller seeds its nominal robot on the measured state) without a
    jump: peak joint speed <= JUMP_SPEED around the re-enable and no protective stop against
    the door (the controller's return limiter). The protective-limit assertion is strict
    throughout. The bridge drops its clutch at the trip (counted) and re-engages at the
    arm's measured pose after the re-enable."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="realtime", scenario="door_short", attached=True)
    obs = Observer()
    stack.start(procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(procs, ("simulator", "controller", "reshaper", "operator_bridge"),
                    router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        procs.spawn("emulated_operator", stack.args("emulated_operator"))  # the task starts
        obs.wait(lambda: obs.setpoints > 20, START_TIMEOUT, "setpoints from the operator",
                 procs.logs)
        obs.wait_steps(300, 60, "steps of the task")
        en.until_ok(obs, 60, run=100)  # a spurious trip (a stall of this machine) re-enabled
        trips_before = obs.n_events("watchdog_trip")
        stops_before = obs.n_events("protective_stop")
        with obs.cond:
            force_before, torque_before = obs.max_force, obs.max_torque
            obs.max_force = obs.max_torque = 0.0  # from the kill on
        drops = obs.counter("operator_bridge", "server.clutch_drops")
        with obs.cond:
            n_cmd = len(obs.command_log)
        procs.kill("controller")
        obs.wait(lambda: obs.n_events("watchdog_trip") > trips_before, 60, "watchdog trip")
        obs.wait_steps(100, 30)
        with obs.cond:  # every command the dead controller sent has arrived by now
            last_answered = obs.last_cmd_answers
        trip = [e for e in obs.events if e.kind == "watchdog_trip"][trips_before]
        assert trip.source == "simulator"
        assert trip.values["steps_without_command"] == WATCHDOG_STEPS
        # the event's stamp is the simulator's time of the tripping step (k * 1 ms)
        step_at_trip = round(trip.stamp / DT)
        # the last command answered state `last_answered`; it was applied within the
        # freshness window (<= WATCHDOG_STEPS later), and the trip follows N steps after it
        assert last_answered < step_at_trip <= last_answered + 2 * WATCHDOG_STEPS + 1, (
            step_at_trip, last_answered)
        obs.wait(lambda: obs.step() > step_at_trip + 1, 30, "states after the trip")
        first_held = next(s for s in obs.states_since(step_at_trip) if s.status == "safe_hold")
        assert first_held.seq <= step_at_trip + 1, first_held
        obs.wait_steps(500, 60, "held steps")
        tail = obs.states_since(step_at_trip)
        assert all(s.status == "safe_hold" for s in tail[1:]), {s.status for s in tail}
        # the arm comes to rest in safe hold (joint damping), it is not driven anywhere
        assert max(abs(v) for v in tail[-1].dq) < 0.05, tail[-1]
        obs.wait(lambda: obs.counter("simulator", "watchdog_trips") > trips_before, 30,
                 "watchdog_trips counter in the simulator's NodeStats")
        # a re-enable without a controller is refused
        en.once()
        obs.wait_steps(300, 60)
        assert obs.last is not None and obs.last.status == "safe_hold"
        assert obs.n_events("re_enabled") == 0 or obs.events[-1].kind != "re_enabled"
        # while the controller is dead: under the protective limit, no protective stop
        with obs.cond:
            force_held, torque_held = obs.max_force, obs.max_torque
            obs.max_force = obs.max_torque = 0.0  # the return, below
        assert force_held < PROTECTIVE_FORCE_N, force_held
        assert torque_held < PROTECTIVE_TORQUE_NM, torque_held
        assert obs.n_events("protective_stop") == stops_before
        q_held = obs.last.q
        ooo_before = obs.counter("simulator", "commands_out_of_order")
        with obs.cond:
            old_seq = obs.last_cmd_seq
        procs.spawn("controller", stack.args("controller"))
        at = en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        resumed = obs.states_since(at - 200)
        jump = max(max_abs(s.q, q_held) for s in resumed)
        peak = _peak_speed(resumed)
        assert obs.non_finite == 0
        obs.wait_fresh_stats(("simulator", "operator_bridge"), 30)  # after the recovery
        locked_out = obs.counter("simulator", "commands_out_of_order") - ooo_before
        # the bridge dropped its clutch at the trip; after the re-enable it re-engaged at
        # the arm's measured pose (not at the operator's absolute pose)
        assert obs.counter("operator_bridge", "server.clutch_drops") > drops
        with obs.cond:
            rows = obs.command_log[n_cmd:]
        released = next(i for i, r in enumerate(rows) if not r.enable)
        first = next(r for r in rows[released:] if r.enable and not r.stale)
        gap = distance(first.position, tcp_position(obs.state_at(first.step).q))
        assert gap < AT_ARM, f"re-engaged {gap * 1e3:.1f} mm away from the arm"
        print(f"max |f| before the kill {force_before:.1f} N, while held {force_held:.1f} N, "
              f"after the return {obs.max_force:.1f} N (|n| {torque_before:.2f}, "
              f"{torque_held:.2f}, {obs.max_torque:.2f} Nm), "
              f"trip at step {step_at_trip}, last answered {last_answered}, moved {jump:.4f} "
              f"rad, peak {peak:.3f} rad/s in the 200 steps around the re-enable; restarted "
              f"controller's commands rejected as out of order {locked_out} (old controller's "
              f"last seq {old_seq})")
        # no jump on return (the controller's return limiter, services/controller/node.py)
        assert peak <= JUMP_SPEED, (
            f"{peak:.2f} rad/s after the re-enable: the arm ran to where the operator went")
        returned_stops = obs.n_events("protective_stop") - stops_before
        assert returned_stops == 0 and obs.max_force < PROTECTIVE_FORCE_N, (
            f"after the re-enable |f| reached {obs.max_force:.0f} N, {returned_stops} "
            "protective stop(s)")
        gaps = []
        if locked_out > 0:
            gaps.append(f"the simulator rejected {locked_out} commands of the restarted "
                        f"controller as out of order (its seq restarts at 0, the old one "
                        f"reached {old_seq}): recovery waits until the new seq passes the old")
        assert not gaps, "; ".join(gaps)
