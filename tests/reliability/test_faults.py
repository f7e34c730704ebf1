"""Faults over real processes on loopback: a part dies, garbage arrives. Asserts on the
simulator's published states (status, sim_step), its safety events and NodeStats counters."""

from __future__ import annotations

import random
import time
from collections import Counter

import pytest
from reliability_harness import (
    GARBAGE_REASONS,
    PROTECTIVE_FORCE_N,
    PROTECTIVE_TORQUE_NM,
    ROBOT,
    WATCHDOG_STEPS,
    Enabler,
    Observer,
    Processes,
    Stack,
    StateRow,
    client_bus,
    every_key,
    garbage_payloads,
    max_abs,
    observe,
    valid_samples,
)

import schemas as s

DT = 1e-3
START_TIMEOUT = 150.0  # cold start of six Python processes on a loaded 2-core machine
ROUNDS = 3


def _peak_speed(rows: list[StateRow]) -> float:
    return max((max(abs(v) for v in row.dq) for row in rows), default=0.0)


def _counters(obs: Observer, service: str) -> dict[str, int]:
    with obs.cond:
        st = obs.stats.get(service)
        return {} if st is None else dict(st.counters)


JUMP_SPEED = 1.0
"""[rad/s] A joint faster than this after a return is a jump: the door task needs < 0.3."""


def test_controller_killed_mid_task_holds_within_watchdog_limit_and_recovers(
    procs: Processes, zport: int
) -> None:
    """Real-time clock, tool welded to the door handle, operator opening the door: SIGKILL the
    controller -> safe hold within the watchdog's step limit, wrench under the protective
    limit, a watchdog_trip event and counter; restart the controller -> a re-enable brings
    it back (the new controller seeds its nominal robot on the measured state) without a
    jump: peak joint speed <= JUMP_SPEED around the re-enable and no protective stop against
    the door (the controller's return limiter). The protective-limit assertion is strict
    throughout. XFAIL while the restarted controller is locked out (seq ordering)."""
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
        obs.wait_steps(1500, 60)  # a NodeStats period after the recovery
        locked_out = obs.counter("simulator", "commands_out_of_order") - ooo_before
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


def test_garbage_on_every_topic_is_rejected_counted_and_moves_nothing(
    procs: Processes, zport: int
) -> None:
    """Every key of the table (stats: one per service) gets random bytes, an unknown schema
    version, NaN, an overflowing number, an out-of-range seq, an oversized frame and a valid
    message of another type, while the stack holds the arm (lock-step, no operator). Every
    payload is rejected with its reason (counted by every receiving bus), no process dies, no
    callback raises, the arm does not move and no safety event is raised."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="lockstep", tick_every=0)
    services = ("simulator", "controller", "reshaper", "identifier", "operator_bridge")
    obs = Observer()
    stack.start(procs, services=())
    rng = random.Random(9)
    with client_bus(ep) as bus, client_bus(ep) as sink, client_bus(ep) as attacker:
        observe(bus, obs)
        sink.subscribe(f"screwrail/{ROBOT}/**", lambda k, m: None)  # counts every rejection
        stack.start(procs, services, router=False)
        obs.wait(lambda: obs.step() >= 300, START_TIMEOUT, "300 lock-step steps", procs.logs)
        obs.wait(lambda: all(svc in obs.stats for svc in services), 30, "NodeStats of all")
        q0 = obs.last.q if obs.last else ()
        step0 = obs.step()
        keys = every_key()
        for _ in range(ROUNDS):
            for key, cls in keys:
                for payload in garbage_payloads(cls, rng):
                    attacker.publish_raw(key, payload)
        obs.wait_steps(1500, 120, "steps after the garbage", procs.logs)
        time.sleep(1.5)  # one NodeStats period, so the counters include the garbage
        obs.wait_steps(100, 30)
        want = Counter(GARBAGE_REASONS)
        got = sink.stats.rejected()
        for reason, n in want.items():
            assert got.get(reason, 0) == n * len(keys) * ROUNDS, (reason, got)
        for svc in services:
            assert procs.alive(svc), f"{svc} died\n{procs.log(svc)}"
            counters = obs.stats[svc].counters
            rejected = sum(v for k, v in counters.items() if k.startswith("bus.rejected."))
            assert rejected >= len(GARBAGE_REASONS) * ROUNDS, (svc, counters)
            assert counters.get("bus.callback_errors", 0) == 0, (svc, counters)
        sim = obs.stats["simulator"].counters
        # the simulator subscribes at least to cmd/torque and controller/mode
        assert sum(v for k, v in sim.items() if k.startswith("bus.rejected.")) >= (
            len(GARBAGE_REASONS) * 2 * ROUNDS), sim
        after = obs.states_since(step0)
        assert all(row.status == "ok" for row in after), {row.status for row in after}
        drift = max(max_abs(row.q, q0) for row in after)
        assert drift < 1e-3, f"the arm moved {drift} rad"
        assert obs.events == [], obs.events
        assert obs.non_finite == 0


MISSING_DRIFT = 0.1
"""[rad] Bound on the settling motion while a chain service is missing (see the test); the
operator keeps moving meanwhile (the door's 60 degrees), which following would far exceed."""

HOLD_SIGN = {"reshaper": ("controller", "setpoint_stale"),
             "operator_bridge": ("reshaper", "stale_holds")}
"""Who notices the victim is missing, and the counter that says so."""


@pytest.mark.parametrize("victim", ["reshaper", "operator_bridge"])
def test_operator_chain_outage_holds_and_resumes(
    procs: Processes, zport: int, victim: str
) -> None:
    """Real time, free arm, a careful operator opening a door (8 s): SIGKILL the reshaper or
    the operator bridge mid-motion. While it is missing, the controller (stale setpoint) or
    the reshaper (stale operator stream) holds the measured pose: no motion. Restarted, the
    chain delivers setpoints again and the arm follows them.

    No jump on return: peak joint speed <= JUMP_SPEED after the return, although the operator's
    absolute pose moved on during the outage (the controller's return limiter). A bridge
    restart also needs the device to reconnect: the emulated operator's
    real-time client cannot (its core's clock restarts at 0 -> ValueError), so it is
    restarted with the bridge, as a real device would re-handshake."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="realtime", scenario="door_free")
    obs = Observer()
    stack.start(procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(procs, ("simulator", "controller", "reshaper", "operator_bridge"),
                    router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        procs.spawn("emulated_operator", stack.args("emulated_operator"))
        obs.wait(lambda: obs.operator_commands > 50, START_TIMEOUT, "operator streaming",
                 procs.logs)
        obs.wait_steps(500, 60, "teleoperated steps")
        en.until_ok(obs, 60, run=100)
        who, counter = HOLD_SIGN[victim]
        before = obs.counter(who, counter)
        procs.kill(victim)
        if victim == "operator_bridge":
            procs.kill("emulated_operator")
        obs.wait(lambda: obs.counter(who, counter) > before, 30, f"{who}'s {counter}",
                 procs.logs)
        hold_from = obs.step()
        obs.wait_steps(1500, 60, "steps without the " + victim)
        missing = obs.states_since(hold_from)
        drift = max(max_abs(row.q, missing[0].q) for row in missing)
        # the controller's stale rule latches the measured pose (no motion); the reshaper's
        # holds the last setpoint, so the arm settles onto it by its tracking lag (a few
        # 0.01 rad under this load): bounded, and at rest at the end
        assert drift < MISSING_DRIFT, f"moved {drift} rad while the {victim} was missing"
        late = missing[len(missing) // 2:]  # not following the operator: at rest by then
        late_drift = max(max_abs(row.q, late[0].q) for row in late)
        assert late_drift < 5e-3, f"still moving {late_drift} rad without the {victim}"
        assert max(abs(v) for v in missing[-1].dq) < 0.01, missing[-1]
        sp_before = obs.setpoints
        back_from = obs.step()
        procs.spawn(victim, stack.args(victim))
        if victim == "operator_bridge":
            procs.spawn("emulated_operator", stack.args("emulated_operator"))
        operator_restarts = 0
        try:
            obs.wait(lambda: obs.setpoints > sp_before + 50, 60,
                     f"setpoints after the {victim} returned")
        except AssertionError:
            # gap 4 (docs/performance.md): a real-time emulated operator that lost its bridge
            # connection (a stall here) cannot reconnect; restart it, as a device would
            procs.kill("emulated_operator")
            procs.spawn("emulated_operator", stack.args("emulated_operator"))
            operator_restarts += 1
            obs.wait(lambda: obs.setpoints > sp_before + 50, START_TIMEOUT,
                     f"setpoints after the {victim} returned",
                     lambda: f"{victim} counters {_counters(obs, victim)}\n{procs.logs()}")
        en.until_ok(obs, 60, run=100)
        obs.wait_steps(1000, 60, "steps after the return")
        back = obs.states_since(back_from)
        peak = _peak_speed(back)
        assert obs.non_finite == 0
        assert obs.n_events("protective_stop") == 0
        trips = obs.n_events("watchdog_trip")
        print(f"{victim}: drift while missing {drift:.5f} rad, peak joint speed after the "
              f"return {peak:.3f} rad/s, watchdog trips (stalls) {trips}, emulated operator "
              f"restarts {operator_restarts}")
        if peak > JUMP_SPEED:  # no jump on return (the controller's return limiter)
            at = max(back, key=lambda row: max(abs(v) for v in row.dq)).seq
            with obs.cond:
                enabled = [round(e.stamp / DT) for e in obs.events if e.kind == "re_enabled"]
            since = at - max([k for k in enabled if k <= at], default=back_from)
            pytest.fail(f"{peak:.2f} rad/s after the {victim} returned, {since} steps after "
                        "the last re-enable or the return")


def test_identifier_killed_only_freezes_the_estimate(procs: Processes, zport: int) -> None:
    """Real time, operator demonstrating (identify pressed): SIGKILL the identifier. The motion
    path does not notice (setpoints keep flowing, the arm runs ok, no new safety-event kinds;
    the controller's setpoint_stale counter is not asserted: a 0.2 s stall of this machine
    bumps it), and no constraint estimate is published afterwards."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="realtime", scenario="door_free")
    obs = Observer()
    stack.start(procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(procs, ("simulator", "controller", "reshaper", "identifier",
                            "operator_bridge"), router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        procs.spawn("emulated_operator", stack.args("emulated_operator"))
        obs.wait(lambda: obs.operator_commands > 50, START_TIMEOUT, "operator streaming",
                 procs.logs)
        obs.wait(lambda: "identifier" in obs.stats, 30, "identifier NodeStats")
        procs.kill("identifier")
        with obs.cond:
            constraints, setpoints = obs.constraints, obs.setpoints
        obs.wait(lambda: obs.setpoints > setpoints + 100, 60, "setpoints without identifier")
        en.until_ok(obs, 60, run=200)  # the motion path runs (stall trips re-enabled)
        assert obs.constraints == constraints
        assert {e.kind for e in obs.events} <= {"watchdog_trip", "re_enabled", "haptic_warning"}
        assert all(procs.alive(s) for s in ("simulator", "controller", "reshaper",
                                            "operator_bridge"))


def _huge(cls: type[s.Message], k: int) -> s.Message:
    """A schema-valid message of `cls` with absurd but finite values (1e30 m, N, Nm, rad)."""
    big = 1e30
    far = s.Pose(position=(big, big, big), quaternion_xyzw=(0.0, 0.0, 0.0, 1.0))
    msg = valid_samples()[cls]
    upd: dict[str, object] = {
        s.TorqueCommand: {"tau": (big,) * 6, "answers_state_seq": k, "seq": 2**62},
        s.Setpoint: {"pose_des": far, "t0": far, "lambda_des": (big,) * 6, "seq": 2**62},
        s.OperatorCommand: {"pose": far, "seq": 2**62, "stale": False,
                            "buttons": s.Buttons(enable=True, clutch=False, identify=False,
                                                 constrained=False)},
        s.ConstraintEstimate: {"t0": far, "lambda_bar": (big,) * 6, "seq": 2**62},
        s.Wrench: {"force": (big,) * 3, "torque": (big,) * 3, "state_seq": k + 2},
        s.JointState: {"q": (big,) * 6, "dq": (big,) * 6, "seq": k + 3, "sim_step": k + 3},
    }[cls]  # type: ignore[assignment]
    return msg.model_copy(update=upd)  # type: ignore[arg-type]


HUGE_KINDS = (s.ConstraintEstimate, s.Wrench, s.JointState, s.TorqueCommand, s.Setpoint,
              s.OperatorCommand)


def test_huge_finite_values_move_nothing(procs: Processes, zport: int) -> None:
    """Schema-valid messages with absurd finite values (1e30) on the motion path's keys, one
    kind at a time, while the stack holds the arm (lock-step; the controller applies every
    setpoint at once): nothing moves, no process dies, the loop keeps stepping.

    XFAIL while the edges accept them (the codec checks types, lengths, finiteness and unit
    quaternions, not magnitudes; see docs/performance.md "Gaps")."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="lockstep", tick_every=0)
    services = ("simulator", "controller", "reshaper", "identifier", "operator_bridge")
    obs = Observer()
    stack.start(procs, services=())
    findings: list[str] = []
    with client_bus(ep) as bus, client_bus(ep) as attacker:
        observe(bus, obs)
        stack.start(procs, services, router=False)
        obs.wait(lambda: obs.step() >= 300, START_TIMEOUT, "300 lock-step steps", procs.logs)
        for cls in HUGE_KINDS:
            try:  # judge each kind from rest (a previous kind may have moved the arm)
                obs.wait(lambda: len(obs.states) > 50 and all(
                    max(map(abs, r.dq)) < 1e-3 for r in obs.states[-50:]), 20, "rest")
            except AssertionError:
                findings.append(f"{cls.__name__}: not judged (the arm did not come to rest)")
                continue
            last = obs.last
            assert last is not None
            attacker.publish(s.key_for(cls, ROBOT), _huge(cls, last.seq))
            try:
                obs.wait_steps(300, 20, f"steps after a huge {cls.__name__}")
            except AssertionError:
                findings.append(f"{cls.__name__}: the loop stopped stepping")
                break
            # (the attacker's own JointState is on the observed key too: leave it out)
            rows = [r for r in obs.states_since(last.seq) if max(map(abs, r.q)) < 1e3]
            drift = max(max_abs(row.q, last.q) for row in rows)
            statuses = {row.status for row in rows}
            if drift > 1e-3 or statuses != {"ok"}:
                findings.append(f"{cls.__name__}: moved {drift:.3g} rad, statuses {statuses}")
        for svc in services:
            assert procs.alive(svc), f"{svc} died\n{procs.log(svc)}"
        assert obs.non_finite == 0
    print("huge values:", findings or "nothing moved")
    assert not findings, "magnitude checks at the edge failed: " + "; ".join(findings)


def test_one_command_answering_a_future_state_does_not_lock_out_the_controller(
    procs: Processes, zport: int
) -> None:
    """Real time, arm holding: one TorqueCommand (zero torque, seq 2^62) answering a state a
    million steps ahead. The simulator has not published that state, so it must not count as
    fresh, and the real controller's next answers must still be accepted: the arm keeps
    running ok, or at worst a re-enable brings it back.

    XFAIL while the simulator accepts answers to future states (docs/performance.md "Gaps"):
    then every honest command is 'out of order' (or stale) and no re-enable can recover."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="realtime", scenario="hold")
    obs = Observer()
    stack.start(procs, services=())
    with client_bus(ep) as bus, client_bus(ep) as attacker:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(procs, ("simulator", "controller"), router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        k = obs.step()
        attacker.publish(s.key_for(s.TorqueCommand, ROBOT), s.TorqueCommand(
            seq=2**62, stamp=0.0, tau=(0.0,) * 6, answers_state_seq=k + 10**6))
        obs.wait_steps(500, 60)
        try:
            en.until_ok(obs, 30)
        except AssertionError:
            obs.wait_steps(1500, 60)  # a NodeStats period
            sim = obs.stats["simulator"].counters
            pytest.fail(
                "one command answering state k + 1e6 locked the controller out "
                f"(commands_out_of_order {sim.get('commands_out_of_order', 0)}, "
                f"stale_commands {sim.get('stale_commands', 0)}, re_enable_refused "
                f"{sim.get('re_enable_refused', 0)}); status {obs.last}")
        assert procs.alive("simulator") and procs.alive("controller")
