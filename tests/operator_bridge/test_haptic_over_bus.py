"""The haptic path over the bus: controller -> ``operator/haptic`` -> operator bridge -> the
device's TCP connection.

Real parts throughout: an in-process Zenoh router on loopback, the controller node and the
bridge node each on its own ZenohBus session (their threads, this process), a real TCP
device client (services.operator_bridge.client) reading the bridge's lines. The test plays
the simulator: it publishes joint states with their wrenches and waits for each answer. A
wrench above the controller's warning threshold (30 N) is a rising edge: one HapticFeedback,
forwarded to the device as one haptic line with the controller's strength, duration and
reason. Waits are bounded conditions, never sleeps.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pytest

from schemas import JointState, Message, SafetyEvent, TorqueCommand, Wrench, key_for
from screwrail.bus import ZenohBus
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.scenarios import get_scenario
from services.controller.node import ControllerNode, ControllerNodeConfig
from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.node import BridgeNode, BridgeNodeConfig
from services.operator_bridge.protocol import HapticFrame, Hello

if TYPE_CHECKING:
    from conftest import ZenohRig

pytestmark = pytest.mark.slow

R = "haptic"
TIMEOUT = 90.0
"""Bound of every wait on a loaded machine (a bound, never a timing assertion)."""
ABOVE_N = 50.0  # [N] above the 30 N warning threshold
BELOW_N = 20.0  # [N] below it


class Device:
    """A device on the bridge's TCP port: reads every line the bridge sends."""

    def __init__(self, port: int) -> None:
        self.client = ProtocolClient(("127.0.0.1", port))
        self.hello = self.client.handshake()
        self.lock = threading.Lock()
        self.haptics: list[HapticFrame] = []
        self.thread = threading.Thread(target=self._read, name="device", daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while True:
            try:
                msg = self.client.recv_message()
            except (ConnectionError, OSError):
                return
            if isinstance(msg, HapticFrame):
                with self.lock:
                    self.haptics.append(msg)

    def got(self) -> list[HapticFrame]:
        with self.lock:
            return list(self.haptics)

    def close(self) -> None:
        self.client.close()
        self.thread.join(10)


@dataclass
class Stack:
    rig: ZenohRig
    controller: ControllerNode
    bridge: BridgeNode
    bridge_port: int
    bus: ZenohBus
    answered: list[int]
    events: list[SafetyEvent]
    lock: threading.Lock
    next_k: int = 0

    def wait(self, pred: Callable[[], bool], what: str) -> None:
        self.rig.wait(pred, what, TIMEOUT)

    def step(self, force_n: float) -> int:
        """State k with a wrench of force_n along x, published until the controller answers
        it (the first ones may precede the subscriptions' arrival); returns k."""
        k = self.next_k
        self.next_k += 1
        q = tuple(float(v) for v in get_scenario("hold").get_scene().start_q)
        w = Wrench(seq=k, stamp=k * 1e-3, force=(force_n, 0.0, 0.0), torque=(0.0,) * 3,
                   state_seq=k)
        js = JointState(seq=k, stamp=k * 1e-3, q=q, dq=(0.0,) * 6, tau_measured=(0.0,) * 6,
                        status="ok", sim_step=k)
        deadline = time.monotonic() + TIMEOUT
        while True:
            self.bus.publish(key_for(Wrench, R), w)
            self.bus.publish(key_for(JointState, R), js)
            t_pub = time.monotonic()
            while time.monotonic() - t_pub < 0.5:
                with self.lock:
                    if k in self.answered:
                        return k
                time.sleep(0.002)
            assert time.monotonic() < deadline, f"state {k} never answered"


@pytest.fixture
def stack(zenoh_rig: ZenohRig) -> Stack:
    rig = zenoh_rig
    controller = rig.start(lambda cbus: ControllerNode(
        NodeConfig("controller", robot=R, connect=rig.connect, clock="lockstep",
                   stats_period_s=0.5), cbus, ControllerNodeConfig(mode="N1", tick_every=0)))
    port = rig.free_port()
    bridge = rig.start(lambda bbus: BridgeNode(
        NodeConfig("operator_bridge", robot=R, connect=rig.connect, clock="realtime",
                   stats_period_s=0.5), bbus, BridgeNodeConfig(port=port, tick_every=0)))
    bus = rig.session()
    lock = threading.Lock()
    answered: list[int] = []
    events: list[SafetyEvent] = []

    def on_msg(key: str, msg: Message) -> None:
        with lock:
            if isinstance(msg, TorqueCommand):
                answered.append(msg.answers_state_seq)
            elif isinstance(msg, SafetyEvent):
                events.append(msg)

    # events first: an answered state then proves both subscriptions are in place
    bus.subscribe(key_for(SafetyEvent, R), on_msg)
    bus.subscribe(key_for(TorqueCommand, R), on_msg)
    return Stack(rig, controller, bridge, port, bus, answered, events, lock)


def _server_counter(stack: Stack, name: str) -> int:
    return stack.bridge.counters()[f"server.{name}"]


def test_a_wrench_warning_reaches_the_device_as_a_haptic_line(stack: Stack) -> None:
    ctl, bridge = stack.controller, stack.bridge
    # 1. No device yet: rising edges until the bridge has one (dropped: nobody to send to).
    #    This also proves the controller -> bridge subscription is in place.
    deadline = time.monotonic() + TIMEOUT
    while bridge.counter("haptics_dropped") < 1:
        assert time.monotonic() < deadline, "no HapticFeedback reached the bridge"
        stack.step(0.0)
        stack.step(ABOVE_N)
    # every warning of the loop above reaches the bridge (dropped) before a device connects:
    # one still in flight would be forwarded to it
    warned_before = ctl.counter("haptic_warnings")
    stack.wait(lambda: bridge.counter("haptics_dropped") >= warned_before,
               "every warning so far dropped by the bridge")
    assert bridge.counter("haptics_forwarded") == 0
    assert warned_before >= 1

    # 2. A device connects (TCP, handshake); three rising edges -> three haptic lines.
    device = Device(stack.bridge_port)
    try:
        assert isinstance(device.hello, Hello)
        stack.wait(lambda: _server_counter(stack, "connections") >= 1, "the device's connection")
        for _ in range(3):
            stack.step(0.0)
            stack.step(ABOVE_N)
            stack.step(ABOVE_N)  # still above: no new edge, no new haptic
        stack.wait(lambda: len(device.got()) >= 3, "three haptic lines on the device")
        # 3. Below the threshold: no haptic. Then one more edge as the positive control:
        #    when its line has arrived, anything the sub-threshold states caused would have.
        for _ in range(5):
            stack.step(BELOW_N)
        stack.step(ABOVE_N)
        stack.wait(lambda: len(device.got()) >= 4, "the fourth haptic line")
        stack.wait(lambda: bridge.counter("haptics_forwarded") >= 4, "the bridge's count")
        frames = device.got()
    finally:
        device.close()

    assert len(frames) == 4, frames
    node_cfg = ctl.node_cfg
    for f in frames:
        assert f.strength == pytest.approx(node_cfg.haptic_strength)
        assert f.duration == pytest.approx(node_cfg.haptic_duration_s)
        assert f.reason == "wrench_warning"
    seqs = [f.seq for f in frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == 4
    assert ctl.counter("haptic_warnings") == warned_before + 4
    assert bridge.counter("haptics_forwarded") == 4
    assert _server_counter(stack, "haptics_sent") == 4
    assert bridge.counter("haptics_dropped") == warned_before
    # every warning is also a safety event (same count as the controller's warnings)
    stack.wait(lambda: len(stack.events) >= warned_before + 4, "the haptic_warning events")
    with stack.lock:
        kinds = {e.kind for e in stack.events}
        n_events = len(stack.events)
    assert kinds == {"haptic_warning"} and n_events == warned_before + 4
