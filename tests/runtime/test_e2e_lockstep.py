"""End to end over real Zenoh processes: router + simulator + controller on loopback.

Asserts on step counts, answers and events, never on wall-clock time.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from schemas import JointState, Message, SafetyEvent, TcpState, TorqueCommand
from screwrail.bus import ZenohBus

STEPS = 1500


class Recorder:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.states: list[JointState] = []
        self.commands: list[TorqueCommand] = []
        self.tcp: list[TcpState] = []
        self.events: list[SafetyEvent] = []

    def __call__(self, key: str, msg: Message) -> None:
        with self.lock:
            if isinstance(msg, JointState):
                self.states.append(msg)
            elif isinstance(msg, TorqueCommand):
                self.commands.append(msg)
            elif isinstance(msg, TcpState):
                self.tcp.append(msg)
            elif isinstance(msg, SafetyEvent):
                self.events.append(msg)


def test_lockstep_arm_holds_position_over_zenoh(router: str, procs: Any) -> None:
    rec = Recorder()
    with ZenohBus.connect(router) as bus:
        bus.subscribe("screwrail/indy7/**", rec)
        ctl = procs.spawn(["run", "controller", "--connect", router, "--tick-every", "0"],
                          "controller")  # no operator chain: no tick to wait for
        sim = procs.spawn(
            ["run", "simulator", "--connect", router, "--max-steps", str(STEPS)], "simulator"
        )
        rc = sim.wait(timeout=120)
        assert rc == 0, procs.log("simulator")
        # the simulator's end (its final stats) ends the controller too, cleanly
        # (screwrail.runtime.stack_end): it lingers a few seconds, then exits 0
        assert ctl.wait(timeout=60) == 0, procs.log("controller")
    with rec.lock:
        states = {s.seq: s for s in rec.states}
        answered = {c.answers_state_seq for c in rec.commands}
    # every step happened, in order, each answered by exactly the command naming it
    assert set(range(STEPS + 1)) <= set(states), "a state seq is missing"
    assert set(range(STEPS)) <= answered
    assert all(states[k].sim_step == k for k in range(STEPS + 1))
    q = np.array([states[k].q for k in range(STEPS + 1)])
    assert np.all(np.isfinite(q))
    assert all(math.isfinite(v) for c in rec.commands for v in c.tau)
    # the arm holds its start position under the constant (hold) setpoint
    drift = np.abs(q - q[0]).max()
    assert drift < 2e-3, f"joint drift {drift} rad"
    # held at start-up until the first command is applied (driver contract), then following
    assert states[0].status == "safe_hold", states[0]
    assert all(states[k].status == "ok" for k in range(1, STEPS + 1))
    assert rec.events == []
    assert {t.answers_state_seq for t in rec.tcp} >= set(range(STEPS))
