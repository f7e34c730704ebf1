"""Reshaper node: the reshaper's stage (services/reshaper/stage.py) on the bus.

Inputs ``operator/command``, ``identifier/constraint`` and ``state/tcp`` (the measured TCP
pose a hold holds); output ``reshaper/setpoint``, one per operator command. Every rule
between them is the stage's; this node subscribes, hands each message to the stage with its
clock, and publishes what the stage returns. Its timer calls the stage's `step`: every
20 ms in real time (a silent operator stream becomes a hold), every 0.1 s in lock-step (the
longest wait for an identification's estimate).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence

from schemas import ConstraintEstimate, Message, OperatorCommand, TcpState
from schemas.robot_limits import check_constraint, check_operator_command, check_tcp
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.node import Node, serve
from services.reshaper import Reshaper
from services.reshaper.stage import (
    SERVICE,
    ReshaperStage,
    ReshaperStageConfig,
    operator_input,
    setpoint_msg,
)

__all__ = ["SERVICE", "ReshaperNode", "operator_input", "setpoint_msg"]

LOCKSTEP_TIMER_S = 0.1  # [s] lock-step: how often the estimate wait is checked


class ReshaperNode(Node):
    """Thin node around `services.reshaper.stage.ReshaperStage`."""

    def __init__(self, cfg: NodeConfig, bus: Bus, core: Reshaper | None = None,
                 stage_cfg: ReshaperStageConfig | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(cfg, bus)
        self.stage = ReshaperStage(stage_cfg, lockstep=cfg.clock == "lockstep", core=core)
        self._clock = clock
        self.subscribe(OperatorCommand, self._on_input, check_operator_command)
        self.subscribe(ConstraintEstimate, self._on_input, check_constraint)
        self.subscribe(TcpState, self._on_input, check_tcp)

    @property
    def core(self) -> Reshaper:
        return self.stage.core

    def _on_input(self, msg: Message) -> None:
        with self._lock:
            self._publish(self.stage.handle(msg, self._clock()))

    def _publish(self, out: Sequence[Message]) -> None:
        for m in out:
            self.publish(m)

    def run(self) -> None:
        self.start_stats()
        period = LOCKSTEP_TIMER_S if self.stage.lockstep else self.stage.cfg.timer_period_s
        while not self.stop_event.wait(period):
            with self._lock:
                self._publish(self.stage.step(self._clock()))

    def counter(self, name: str) -> int:
        with self._lock:
            return self.stage.counters[name] + super().counter(name)

    def counters(self) -> dict[str, int]:
        with self._lock:
            stage = self.stage.all_counters()
        return self.counters_with(stage)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return serve(node_config(SERVICE, args), lambda c, b: ReshaperNode(c, b))
