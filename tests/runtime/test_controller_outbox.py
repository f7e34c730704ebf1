"""The controller's safety events survive a router restart (the shared outbox,
screwrail.runtime.event_outbox), over a real Zenoh router on loopback.

The controller node runs in this process (its thread) on a real ZenohBus; the router is an
in-process Zenoh router session, closed and re-opened on the same port. While it is down the
controller is fed a state with a large wrench directly (the bus callbacks' methods: nothing
reaches it over a bus without a router): its haptic warning is published into the void,
then re-published with the same seq and stamp after the router is back. No wall-clock
assertion: waits are bounded by timeouts only.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from schemas import JointState, Message, SafetyEvent, TorqueCommand, Wrench, key_for
from schemas.dedupe import EventDedupe
from screwrail.bus import ZenohBus, ZenohSettings, open_router
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.event_outbox import OutboxSettings
from screwrail.runtime.scenarios import get_scenario
from services.controller.node import ControllerNode, ControllerNodeConfig

R = "ctlbox"
TIMEOUT = 60.0  # bound of every wait on this loaded machine (never a timing assertion)
DT = 1e-3


def state(seq: int, force_n: float) -> tuple[Wrench, JointState]:
    q = tuple(float(v) for v in get_scenario("hold").get_scene().start_q)
    w = Wrench(seq=seq, stamp=seq * DT, force=(force_n, 0.0, 0.0), torque=(0.0,) * 3,
               state_seq=seq)
    js = JointState(seq=seq, stamp=seq * DT, q=q, dq=(0.0,) * 6, tau_measured=(0.0,) * 6,
                    status="ok", sim_step=seq)
    return w, js


class Receiver:
    """Records safety events and the newest answered state."""

    def __init__(self, bus: ZenohBus) -> None:
        self.lock = threading.Lock()
        self.events: list[SafetyEvent] = []
        self.answered = -1
        bus.subscribe(key_for(SafetyEvent, R), self._on)
        bus.subscribe(key_for(TorqueCommand, R), self._on)

    def _on(self, key: str, msg: Message) -> None:
        with self.lock:
            if isinstance(msg, SafetyEvent):
                self.events.append(msg)
            elif isinstance(msg, TorqueCommand):
                self.answered = max(self.answered, msg.answers_state_seq)

    def got(self) -> list[SafetyEvent]:
        with self.lock:
            return list(self.events)


def test_haptic_warning_raised_while_the_router_is_down_arrives_after_its_restart(
    port: int, wait: Callable[[Callable[[], bool], str], None]
) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    router = open_router([endpoint])
    nbus = ZenohBus(ZenohSettings(connect=(endpoint,)))
    node = ControllerNode(
        NodeConfig("controller", robot=R, connect=(endpoint,), stats_period_s=0.5), nbus,
        ControllerNodeConfig(tick_every=0,
                             outbox=OutboxSettings(poll_s=0.1, replay_after_s=(0.0, 1.0, 2.0,
                                                                                4.0))))
    th = threading.Thread(target=node.run, name="controller-under-test", daemon=True)
    th.start()
    try:
        with ZenohBus(ZenohSettings(connect=(endpoint,))) as bus:
            rx = Receiver(bus)
            # state 0, large wrench, over the bus until answered: the first haptic warning
            w0, js0 = state(0, 50.0)
            deadline = time.monotonic() + TIMEOUT
            while rx.answered < 0 and time.monotonic() < deadline:
                bus.publish(key_for(Wrench, R), w0)
                bus.publish(key_for(JointState, R), js0)
                time.sleep(0.1)
            wait(lambda: len(rx.got()) >= 1, "the first haptic warning")
            first = rx.got()[0]
            assert first.kind == "haptic_warning" and first.source == "controller"

            router.close()  # the outage
            wait(lambda: not list(nbus.session.info.routers_zid()),
                     "the controller's session losing the router")
            for k, f in ((1, 0.0), (2, 50.0)):  # the warning's falling, then rising edge
                w, js = state(k, f)
                node._on_wrench(w)
                node._on_state(js)
            raised = [m for m in node._outbox.kept if m.seq > first.seq]
            assert len(raised) == 1 and raised[0].kind == "haptic_warning", node._outbox.kept
            trip = raised[0]
            assert trip.seq not in {e.seq for e in rx.got()}  # lost: no router

            router = open_router([endpoint])
            wait(lambda: trip.seq in {e.seq for e in rx.got()},
                     "the warning through the new router")
            got = [e for e in rx.got() if e.seq == trip.seq]
            assert all(e == trip for e in got), (got, trip)  # the same message, re-published
            assert node._outbox.reconnects >= 1
            assert node.counter("events_republished") >= 1
            counters = node.counters()
            assert counters["router_reconnects"] >= 1
            dedupe = EventDedupe()  # a receiver's view: each event once
            distinct = [e for e in rx.got() if dedupe.first(key_for(SafetyEvent, R), e)]
            assert [(e.seq, e.stamp) for e in distinct] == [(first.seq, first.stamp),
                                                            (trip.seq, trip.stamp)]
    finally:
        node.stop()
        th.join(30)
        nbus.close()
        router.close()
    assert not th.is_alive()
