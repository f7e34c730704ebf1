"""Mode switching through ``controller/mode`` over the bus.

Real parts: an in-process Zenoh router on loopback, the controller node on its own ZenohBus
session (its thread, lock-step: each state is answered as it arrives), the real MuJoCo
simulator core (services.simulator) stepped by this test with the torque the controller
published for that state. ControllerMode messages from a test session switch the
configuration (N1 -> N3 -> C1), hold (enabled=false), and an operator's re-enable returns to
the configuration that ran before the hold, whatever mode it names. Each switch is
rate-limited (services.controller.safety.MODE_SWITCH_RATE of the torque limits per step), as
the torques on the bus show. Waits are bounded conditions, never sleeps.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pytest

from robots import indy7
from schemas import (
    ControllerMode,
    JointState,
    Message,
    Setpoint,
    TorqueCommand,
    Wrench,
    key_for,
)
from schemas.convert import pose_msg
from screwrail.bus import ZenohBus, ZenohSettings, open_router
from screwrail.runtime.config import NodeConfig
from services.controller.node import ControllerNode, ControllerNodeConfig
from services.controller.safety import MODE_SWITCH_RATE
from services.simulator.core import SimConfig, Simulator
from services.simulator.mismatch import DEFAULT

pytestmark = pytest.mark.slow

R = "modebus"
TIMEOUT = 90.0
"""Bound of every wait on a loaded machine (a bound, never a timing assertion)."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Loop:
    """The test as the simulator: MuJoCo stepped with the controller's answer per state."""

    node: ControllerNode
    bus: ZenohBus
    sim: Simulator
    answers: dict[int, TorqueCommand] = field(default_factory=dict)
    cond: threading.Condition = field(default_factory=threading.Condition)
    taus: list[np.ndarray] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    mode_seq: int = 0

    def on_msg(self, key: str, msg: Message) -> None:
        if isinstance(msg, TorqueCommand):
            with self.cond:
                self.answers[msg.answers_state_seq] = msg
                self.cond.notify_all()

    def steps(self, n: int) -> None:
        js, ws = self.sim.joint_state(), self.sim.last_wrench()
        for _ in range(n):
            state = JointState(seq=js.seq, stamp=js.t, q=tuple(map(float, js.q)),
                               dq=tuple(map(float, js.dq)),
                               tau_measured=tuple(map(float, js.tau_measured)),
                               status=js.status.value,  # type: ignore[arg-type]
                               sim_step=js.seq)
            wrench = Wrench(seq=js.seq, stamp=ws.t, force=tuple(map(float, ws.wrench[:3])),
                            torque=tuple(map(float, ws.wrench[3:])), state_seq=js.seq)
            deadline = time.monotonic() + TIMEOUT
            with self.cond:
                while js.seq not in self.answers:
                    assert time.monotonic() < deadline, f"state {js.seq} never answered"
                    self.cond.release()
                    try:
                        self.bus.publish(key_for(Wrench, R), wrench)
                        self.bus.publish(key_for(JointState, R), state)
                    finally:
                        self.cond.acquire()
                    self.cond.wait(0.5)
                cmd = self.answers.pop(js.seq)
            tau = np.asarray(cmd.tau, dtype=float)
            self.taus.append(tau)
            self.modes.append(self.node.core.mode)
            js, ws = self.sim.step(tau)

    def setpoint(self, offset: tuple[float, float, float]) -> None:
        """An unconstrained setpoint `offset` [m] from the TCP's pose now, published until the
        node has counted it."""
        js = self.sim.joint_state()
        T, _ = self.node.core.evaluator.tcp_state(js.q, js.dq)
        T = T.copy()
        T[:3, 3] += offset
        p = pose_msg(T)
        sp = Setpoint(seq=1, stamp=0.0, t0=p, lambda_des=(0.0,) * 6, pose_des=p,
                      constrained=False, alpha=0.0, answers_command_seq=1)
        deadline = time.monotonic() + TIMEOUT
        while self.node.counter("setpoints") < 1:
            assert time.monotonic() < deadline, "the setpoint never arrived"
            self.bus.publish(key_for(Setpoint, R), sp)
            time.sleep(0.02)

    def request(self, mode: str, enabled: bool = True, by: str = "test") -> None:
        """Publish a ControllerMode until the node has counted it."""
        before = self.node.counter("mode_requests")
        self.mode_seq += 1
        msg = ControllerMode(seq=self.mode_seq, stamp=0.0, mode=mode,  # type: ignore[arg-type]
                             enabled=enabled, requested_by=by)
        deadline = time.monotonic() + TIMEOUT
        while self.node.counter("mode_requests") <= before:
            assert time.monotonic() < deadline, f"ControllerMode {mode} never arrived"
            self.bus.publish(key_for(ControllerMode, R), msg)
            time.sleep(0.02)
        assert self.node.counter("mode_requests") == before + 1


@pytest.fixture
def loop() -> Iterator[Loop]:
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = open_router([endpoint])
    nbus = ZenohBus(ZenohSettings(connect=(endpoint,)))
    node = ControllerNode(NodeConfig("controller", robot=R, connect=(endpoint,),
                                     clock="lockstep", stats_period_s=0.5), nbus,
                          ControllerNodeConfig(mode="N1", tick_every=0))
    th = threading.Thread(target=node.run, name="controller-under-test", daemon=True)
    th.start()
    bus = ZenohBus(ZenohSettings(connect=(endpoint,)))
    lp = Loop(node, bus, Simulator("door_free", DEFAULT, SimConfig(attached=False)))
    bus.subscribe(key_for(TorqueCommand, R), lp.on_msg)
    try:
        yield lp
    finally:
        bus.close()
        node.stop()
        th.join(30)
        nbus.close()
        router.close()
    assert not th.is_alive()


def _switch_steps(lp: Loop, start: int) -> list[float]:
    """max |delta tau| / limit of every step from `start` on (the steps after a switch)."""
    taus = np.array(lp.taus[start - 1:])
    return list(np.max(np.abs(np.diff(taus, axis=0)) / indy7.TORQUE_LIMITS, axis=1))


def test_controller_mode_over_the_bus_switches_holds_and_re_enables(loop: Loop) -> None:
    lp = loop
    lp.steps(50)
    lp.setpoint((0.0, 0.08, -0.05))  # the arm moves toward it: the laws' torques differ
    lp.steps(150)
    assert set(lp.modes) == {"N1"}
    rate = MODE_SWITCH_RATE * (1 + 1e-9)

    starts = []
    for mode, enabled, by, expect in (
        ("N3", True, "test", "N3"),  # a named configuration
        ("N3", False, "test", "hold"),  # enabled=false: hold
        ("C4", True, "operator", "N3"),  # an operator's re-enable: back to what ran
        ("C1", True, "test", "C1"),
    ):
        lp.request(mode, enabled, by)
        start = len(lp.taus)
        starts.append(start)
        lp.steps(150)
        assert lp.modes[start:] == [expect] * 150, (mode, enabled, by, set(lp.modes[start:]))
        steps = _switch_steps(lp, start)
        assert max(steps) <= rate, (mode, max(steps))
    # the switches did change the torque (the limit acted on some step): the test can fail
    engaged = [max(_switch_steps(lp, s)[:20]) > 0.5 * MODE_SWITCH_RATE for s in starts]
    assert sum(engaged) >= 2, engaged
    assert lp.node.counter("mode_requests") == 4
    assert lp.node.counter("core_errors") == 0
    assert lp.sim.counters.protective_stops == 0
    assert np.all(np.abs(np.array(lp.taus)) <= indy7.TORQUE_LIMITS + 1e-9)
