"""Reshaper node: operator command (+ constraint) -> setpoint, one per operator command.

Inputs ``operator/command`` and ``identifier/constraint``; output ``reshaper/setpoint``.
Time given to the core: lock-step, the command's stamp (the simulator time of its tick, so the
Setpoint's stamp tells the controller from which step it applies); real time, the receiver's
clock, plus a 50 Hz timer so a silent operator stream becomes a hold (the core's staleness
rule) even when no command arrives.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time

from schemas import ConstraintEstimate, OperatorCommand, Setpoint
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.convert import constraint_line, floats, pose_matrix, pose_msg
from screwrail.runtime.limits import check_constraint, check_operator_command
from screwrail.runtime.node import Node, serve
from se3 import ConstraintLine
from services.reshaper import OperatorInput, ReshapedSetpoint, Reshaper, ReshaperError

log = logging.getLogger(__name__)

SERVICE = "reshaper"
TIMER_PERIOD_S = 0.02
IDENTIFY_WAIT_S = 10.0  # [s] lock-step: longest wait for the estimate of a demonstration


def operator_input(msg: OperatorCommand) -> OperatorInput:
    """Wire OperatorCommand -> the core's OperatorInput."""
    return OperatorInput(
        T_cmd=pose_matrix(msg.pose),
        constrained=msg.buttons.constrained,
        enable=msg.buttons.enable and not msg.buttons.clutch,
        seq=msg.seq,
        stale=msg.stale,
    )


def setpoint_msg(out: ReshapedSetpoint, seq: int, stamp: float) -> Setpoint:
    """The core's ReshapedSetpoint -> wire Setpoint."""
    return Setpoint(
        seq=seq,
        stamp=stamp,
        t0=pose_msg(out.T0),
        lambda_des=floats(out.lambda_des),
        pose_des=pose_msg(out.T_des),
        constrained=out.constrained,
        alpha=float(out.alpha) if out.constrained else 0.0,
        answers_command_seq=max(out.answers_seq, 0),
    )


class ReshaperNode(Node):
    """Thin node around `services.reshaper.Reshaper`."""

    def __init__(self, cfg: NodeConfig, bus: Bus, core: Reshaper | None = None) -> None:
        super().__init__(cfg, bus)
        self.core = core or Reshaper()
        self.lockstep = cfg.clock == "lockstep"
        self._lock_core = threading.Lock()
        self._line: ConstraintLine | None = None
        self._t_last = -float("inf")
        self._last_cmd_seq = -1
        self._last_setpoint: Setpoint | None = None
        self._identify_prev = False
        self._awaiting: float | None = None  # lock-step: stamp of the awaited estimate
        self._awaiting_since = 0.0
        self._estimate_stamps: set[float] = set()  # stamps of the estimates received
        self._queue: list[OperatorCommand] = []
        self.identify_wait_s = IDENTIFY_WAIT_S
        self._k = self.key(Setpoint)
        self.subscribe(OperatorCommand, self._on_command, check_operator_command)
        self.subscribe(ConstraintEstimate, self._on_constraint, check_constraint)

    def _on_constraint(self, msg: ConstraintEstimate) -> None:
        try:
            line = constraint_line(msg)
        except ValueError as exc:
            self.count("constraints_rejected")
            log.warning("constraint estimate seq %d rejected: %s", msg.seq, exc)
            return
        with self._lock_core:
            awaited = self._awaiting is not None and msg.stamp == self._awaiting
            self._estimate_stamps.add(msg.stamp)
            self._line = line
            if awaited:
                self._awaiting = None
                queued, self._queue = self._queue, []
            elif self.lockstep:
                self.count("constraints_unkeyed")  # applies from the next command on
        self.count("constraints")
        if awaited:
            for cmd in queued:
                self._process(cmd)

    def _on_command(self, msg: OperatorCommand) -> None:
        with self._lock_core:
            if msg.seq < self._last_cmd_seq:
                self._restart_source(msg)
            last = self._last_setpoint
            replay = msg.seq == self._last_cmd_seq and (
                last is not None and last.answers_command_seq == msg.seq
            )
            if replay:
                # a replayed command (lock-step start-up): replay its setpoint, never re-run
                self.bus.publish(self._k, last)  # type: ignore[arg-type]
            duplicate = msg.seq <= self._last_cmd_seq
            self._last_cmd_seq = max(self._last_cmd_seq, msg.seq)
            if not duplicate and self._awaiting is not None:
                self._queue.append(msg)  # lock-step: after an identification, in order
                self.count("commands_queued")
                return
        if replay:
            self.count("setpoint_replayed")
            return
        if duplicate:
            self.count("commands_duplicate")
            return
        self._process(msg)

    def _restart_source(self, msg: OperatorCommand) -> None:
        """The bridge restarted (its seq went back): a fresh core that holds the last setpoint
        pose, so the new stream blends in from there (the core accepts increasing seq only)."""
        log.warning("operator command seq %d after %d: the bridge restarted", msg.seq,
                    self._last_cmd_seq)
        self.count("source_restarts")
        old = self.core
        self.core = Reshaper(old.config)
        if self._last_setpoint is not None:
            t = msg.stamp if self.lockstep else time.monotonic()
            self.core.seed(pose_matrix(self._last_setpoint.pose_des), max(t, self._t_last))
        self._last_cmd_seq = -1
        self._queue = []

    def _process(self, msg: OperatorCommand) -> None:
        t = msg.stamp if self.lockstep else time.monotonic()
        self._update(t, operator_input(msg), msg.stamp)
        ended = self._identify_prev and not msg.buttons.identify
        self._identify_prev = msg.buttons.identify
        if ended and self.lockstep:
            # the identifier answers this command's stamp; later commands wait for it, so the
            # new constraint applies from the next tick in every run
            with self._lock_core:
                if msg.stamp in self._estimate_stamps:
                    return  # it came before we could wait for it: in force already
                self._awaiting = msg.stamp
                self._awaiting_since = time.monotonic()
            self.count("identifications_awaited")

    def _update(self, t: float, cmd: OperatorInput | None, stamp: float) -> None:
        with self._lock_core:
            if t < self._t_last:
                self.count("commands_out_of_order")
                return
            self._t_last = t
            try:
                out = self.core.update(t, cmd, self._line)
            except ReshaperError as exc:
                self.count("core_rejected")
                log.warning("reshaper core rejected a command: %s", exc)
                return
            if out is None:
                self.count("no_setpoint_yet")
                return
            sp = setpoint_msg(out, self.next_seq(self._k), stamp)
            self._last_setpoint = sp
            self.bus.publish(self._k, sp)
        self.count("holding" if out.holding else "setpoints")
        if out.stale:
            self.count("stale_holds")

    def run(self) -> None:
        self.start_stats()
        if self.lockstep:
            while not self.stop_event.wait(0.1):
                self._check_identify_wait()
            return
        while not self.stop_event.wait(TIMER_PERIOD_S):  # silence -> hold (real time)
            now = time.monotonic()
            with self._lock_core:
                idle = now - self._t_last >= TIMER_PERIOD_S
            if idle:
                self._update(now, None, now)


    def _check_identify_wait(self) -> None:
        """Lock-step: stop waiting for an estimate after identify_wait_s (a failed fit)."""
        with self._lock_core:
            late = (self._awaiting is not None
                    and time.monotonic() - self._awaiting_since > self.identify_wait_s)
            if not late:
                return
            log.warning("no constraint estimate for the identification ending at t=%.3f s "
                        "within %.0f s: going on without", self._awaiting, self.identify_wait_s)
            self._awaiting = None
            queued, self._queue = self._queue, []
        self.count("identify_wait_timeouts")
        for cmd in queued:
            self._process(cmd)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return serve(node_config(SERVICE, args), lambda c, b: ReshaperNode(c, b))
