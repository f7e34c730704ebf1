"""Garbage and absurd values on the bus, while one lock-step stack (router, simulator,
controller, reshaper, identifier, operator bridge; no operator) holds the arm: rejected and
counted, nothing crashes, nothing moves. One stack for the module."""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from pydantic import BaseModel
from reliability_harness import (
    GARBAGE_REASONS,
    ROBOT,
    Observer,
    Processes,
    Stack,
    client_bus,
    every_key,
    free_port,
    garbage_payloads,
    max_abs,
    observe,
    valid_samples,
)

import schemas as s

START_TIMEOUT = 150.0
ROUNDS = 3
SERVICES = ("simulator", "controller", "reshaper", "identifier", "operator_bridge")


@dataclass
class Held:
    procs: Processes
    endpoint: str
    obs: Observer


@pytest.fixture(scope="module")
def held(module_procs: Processes) -> Iterator[Held]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    stack = Stack(ep, clock="lockstep", tick_every=0)
    obs = Observer()
    stack.start(module_procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        stack.start(module_procs, SERVICES, router=False)
        obs.wait(lambda: obs.step() >= 300, START_TIMEOUT, "300 lock-step steps",
                 module_procs.logs)
        obs.wait(lambda: all(svc in obs.stats for svc in SERVICES), 30, "NodeStats of all")
        yield Held(module_procs, ep, obs)


def test_garbage_on_every_topic_is_rejected_counted_and_moves_nothing(held: Held) -> None:
    """Every key of the table (stats: one per service) gets random bytes, an unknown schema
    version, NaN, an overflowing number, an out-of-range seq, an oversized frame and a valid
    message of another type, while the stack holds the arm (lock-step, no operator). Every
    payload is rejected with its reason (counted by every receiving bus), no process dies, no
    callback raises, the arm does not move and no safety event is raised."""
    obs, procs = held.obs, held.procs
    rng = random.Random(9)
    with client_bus(held.endpoint) as sink, client_bus(held.endpoint) as attacker:
        sink.subscribe(f"screwrail/{ROBOT}/**", lambda k, m: None)  # counts every rejection
        obs.wait_steps(20, 30, "steps with the sink subscribed")
        q0 = obs.last.q if obs.last else ()
        step0 = obs.step()
        with obs.cond:
            n_events = len(obs.events)
        keys = every_key()
        for _ in range(ROUNDS):
            for key, cls in keys:
                for payload in garbage_payloads(cls, rng):
                    attacker.publish_raw(key, payload)
        obs.wait_steps(1500, 120, "steps after the garbage", procs.logs)
        obs.wait_fresh_stats(SERVICES, 30)  # the counters include the garbage
        want = Counter(GARBAGE_REASONS)
        got = sink.stats.rejected()
        for reason, n in want.items():
            assert got.get(reason, 0) == n * len(keys) * ROUNDS, (reason, got)
    for svc in SERVICES:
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
    assert obs.events[n_events:] == [], obs.events[n_events:]
    assert obs.non_finite == 0


def _huge(cls: type[s.Message], k: int) -> s.Message:
    """A schema-valid message of `cls` with absurd values at the ends of the wire's physical
    ranges (schemas/limits.py: 100 m, 1e5 N, 1e4 N m, 1e6 N m, 1e3 rad): the codec lets them
    in, so only the nodes' robot envelopes stand between them and the arm."""
    from schemas import limits as lim

    far = s.Pose(position=(lim.POSITION.high,) * 3, quaternion_xyzw=(0.0, 0.0, 0.0, 1.0))
    exp = (lim.EXP_COORDINATE.high,) * 6
    msg = valid_samples()[cls]
    upd: dict[str, object] = {
        s.TorqueCommand: {"tau": (lim.JOINT_TORQUE.high,) * 6, "answers_state_seq": k,
                          "seq": 2**62},
        s.Setpoint: {"pose_des": far, "t0": far, "lambda_des": exp, "seq": 2**62},
        s.OperatorCommand: {"pose": far, "seq": 2**62, "stale": False,
                            "buttons": s.Buttons(enable=True, clutch=False, identify=False,
                                                 constrained=False)},
        s.ConstraintEstimate: {"t0": far, "lambda_bar": exp, "seq": 2**62},
        s.Wrench: {"force": (lim.FORCE.high,) * 3, "torque": (lim.MOMENT.high,) * 3,
                   "state_seq": k + 2},
        s.JointState: {"q": (lim.JOINT_POSITION.high,) * 6,
                       "dq": (lim.JOINT_VELOCITY.high,) * 6, "seq": k + 3, "sim_step": k + 3},
    }[cls]  # type: ignore[assignment]
    return cls.model_validate({**msg.model_dump(), **{  # validated: schema-valid for real
        f: (v.model_dump() if isinstance(v, BaseModel) else v) for f, v in upd.items()}})


HUGE_KINDS = (s.ConstraintEstimate, s.Wrench, s.JointState, s.TorqueCommand, s.Setpoint,
              s.OperatorCommand)


def test_huge_finite_values_move_nothing(held: Held) -> None:
    """Schema-valid messages with absurd values (the wire's range ends) on the motion path's
    keys, one
    kind at a time, while the stack holds the arm (lock-step; the controller applies every
    setpoint at once): nothing moves, no process dies, the loop keeps stepping (the edges'
    magnitude checks, schemas/robot_limits.py)."""
    obs, procs = held.obs, held.procs
    findings: list[str] = []
    with client_bus(held.endpoint) as attacker:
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
    for svc in SERVICES:
        assert procs.alive(svc), f"{svc} died\n{procs.log(svc)}"
    assert obs.non_finite == 0
    print("huge values:", findings or "nothing moved")
    assert not findings, "magnitude checks at the edge failed: " + "; ".join(findings)
