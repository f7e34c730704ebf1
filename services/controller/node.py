"""Controller node: the controller's stage (services/controller/stage.py) on the bus.

Inputs: ``state/joint`` + ``state/wrench`` (joined by state seq), ``reshaper/setpoint``,
``identifier/constraint``, ``controller/mode`` (+ ``operator/command`` in lock-step with
setpoint ticks). Every rule between them is the stage's; this node subscribes, hands each
message to the stage with its clock, and publishes what the stage returns. Lock-step: the
stage answers inline, in the Zenoh callback (deterministic). Real time: a worker thread
answers the newest state (a state superseded while it was busy is never answered).

Safety events are kept in a bounded outbox and re-published, same seq and stamp, when the
router link comes back after an outage (the simulator's rule,
`screwrail.runtime.event_outbox`; receivers dedupe); ``router_reconnects`` and
``events_republished`` count it.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from schemas import (
    ConstraintEstimate,
    ControllerMode,
    JointState,
    Message,
    OperatorCommand,
    SafetyEvent,
    Setpoint,
    Wrench,
)
from schemas.robot_limits import (
    check_constraint,
    check_joint_state,
    check_setpoint,
    check_wrench,
)
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env, env_int
from screwrail.runtime.event_outbox import EventOutbox, OutboxSettings, watch_router_link
from screwrail.runtime.node import Node, serve
from screwrail.runtime.scenarios import get_scenario
from services.controller.controller import Controller
from services.controller.stage import (
    DT,
    SERVICE,
    ControllerStage,
    ControllerStageConfig,
    age_counters,
    control_setpoint,
    tick_of,
)

__all__ = ["DT", "SERVICE", "ControllerNode", "ControllerNodeConfig", "control_setpoint",
           "tick_of"]


@dataclass(frozen=True)
class ControllerNodeConfig(ControllerStageConfig):
    """The stage's settings, plus what only the node has."""

    outbox: OutboxSettings = OutboxSettings()  # safety events re-published after an outage


class ControllerNode(Node):
    """Thin node around `services.controller.stage.ControllerStage`."""

    def __init__(
        self,
        cfg: NodeConfig,
        bus: Bus,
        node_cfg: ControllerNodeConfig,
        controller: Controller | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(cfg, bus)
        self.node_cfg = node_cfg
        self.stage = ControllerStage(node_cfg, lockstep=cfg.clock != "realtime",
                                     controller=controller)
        self._clock = clock
        self._work = threading.Event()
        self._outbox = EventOutbox(node_cfg.outbox)
        self._event_lock = threading.Lock()  # publish + record of an event vs. its replay
        self.subscribe(Wrench, self._on_wrench, check_wrench)
        self.subscribe(JointState, self._on_state, check_joint_state)
        self.subscribe(Setpoint, self._on_input, check_setpoint)
        self.subscribe(ConstraintEstimate, self._on_input, check_constraint)
        self.subscribe(ControllerMode, self._on_input)
        if node_cfg.tick_every > 0 and cfg.clock == "lockstep":
            self.subscribe(OperatorCommand, self._on_input)

    @property
    def core(self) -> Controller:
        return self.stage.core

    # ---- inputs (Zenoh threads) --------------------------------------------------------
    def _on_input(self, msg: Message) -> None:
        with self._lock:
            self._publish(self.stage.handle(msg, self._clock()))

    def _on_wrench(self, msg: Wrench) -> None:
        self._on_input(msg)
        self._work.set()

    def _on_state(self, msg: JointState) -> None:
        self._on_input(msg)
        self._work.set()

    def _publish(self, out: Sequence[Message]) -> None:
        for m in out:
            if isinstance(m, SafetyEvent):
                with self._event_lock:
                    self.publish(m)
                    self._outbox.record(m, time.monotonic())
            else:
                self.publish(m)

    # ---- real time -----------------------------------------------------------------------
    def _worker(self) -> None:
        while not self.stop_event.is_set():
            if not self._work.wait(0.1):
                continue
            self._work.clear()
            with self._lock:
                self._publish(self.stage.step(self._clock()))

    def watch_router_link(self) -> None:
        """Re-publish the outbox's events when the router link comes back (until stopped);
        no-op on a bus without a Zenoh session (InMemoryBus: no router to lose)."""
        session = getattr(self.bus, "session", None)
        if session is None:
            return
        ke = self.key(SafetyEvent)
        watch_router_link(session, self._outbox, lambda m: self.bus.publish(ke, m),
                          self.stop_event, self._event_lock, time.monotonic,
                          lambda n: self.count("events_republished", n))

    def run(self) -> None:
        if self.cfg.clock == "realtime":
            threading.Thread(target=self._worker, name="controller-step", daemon=True).start()
        threading.Thread(target=self.watch_router_link, name="router-link",
                         daemon=True).start()
        super().run()

    # ---- counters ------------------------------------------------------------------------
    def counter(self, name: str) -> int:
        with self._lock:
            return self.stage.counters[name] + super().counter(name)

    def counters(self) -> dict[str, int]:
        with self._lock:
            stage = self.stage.all_counters()
            ages = list(self.stage.setpoint_ages)
        stage.update(age_counters(ages))
        out = self.counters_with(stage)
        out["router_reconnects"] = self._outbox.reconnects
        out.setdefault("events_republished", 0)
        return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--mode", default=env("SCREWRAIL_MODE") or None,
                        help="initial configuration N1..N4, C1..C4, IDENT, hold (env "
                        "SCREWRAIL_MODE; default: the scenario's)")
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO"))
    parser.add_argument("--tick-every", type=int, default=env_int("SCREWRAIL_TICK_EVERY"),
                        help="lock-step: wait at every Nth state for that tick's setpoint (env "
                        "SCREWRAIL_TICK_EVERY, default 20, the operator chain's tick; 0: no "
                        "operator chain)")
    parser.add_argument("--setpoint-max-age", type=float, default=0.2,
                        help="realtime: a setpoint older than this [s] is stale")


def run(args: argparse.Namespace) -> int:
    scenario = get_scenario(args.scenario)
    follow_up = scenario.follow_up
    ncfg = ControllerNodeConfig(
        mode=args.mode or scenario.mode,
        mode_after_estimate=follow_up.mode if follow_up is not None and not args.mode else None,
        tick_every=args.tick_every,
        setpoint_max_age_s=args.setpoint_max_age,
    )
    return serve(node_config(SERVICE, args), lambda c, b: ControllerNode(c, b, ncfg))
