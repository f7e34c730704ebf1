"""Reshaper node: operator command (+ constraint) -> setpoint, one per operator command.

Inputs ``operator/command``, ``identifier/constraint`` and ``state/tcp`` (the measured TCP
pose: a hold holds it, see below); output ``reshaper/setpoint``.
Time given to the core: lock-step, the command's stamp (the simulator time of its tick, so the
Setpoint's stamp tells the controller from which step it applies); real time, the receiver's
clock, plus a 50 Hz timer so a silent operator stream becomes a hold (the core's staleness
rule) even when no command arrives.

Hold rule (shared with the controller's stale-setpoint latch, docs/runtime.md): a hold
(operator stream stale or silent, enable released, the bridge's clutch dropped after a
trip) holds the robot's measured TCP pose at the moment it begins, so the arm stops where
it is and nothing moves when commands resume. Real time: the latest TcpState; lock-step:
the TcpState of the command's tick (the latest one if it has not arrived, counted
``measured_pose_unkeyed``). A restarted bridge (seq back) seeds the fresh core there too,
and so does a hold before the first setpoint (the reshaper started while the bridge
holds), so setpoints flow.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time

import numpy as np

from schemas import ConstraintEstimate, OperatorCommand, Setpoint, TcpState
from screwrail.bus import Bus
from screwrail.runtime import budgets
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.convert import constraint_line, floats, pose_matrix, pose_msg
from screwrail.runtime.limits import check_constraint, check_operator_command, check_tcp
from screwrail.runtime.node import Node, serve
from se3 import ConstraintLine
from services.reshaper import OperatorInput, ReshapedSetpoint, Reshaper, ReshaperError

log = logging.getLogger(__name__)

SERVICE = "reshaper"
TIMER_PERIOD_S = 0.02
IDENTIFY_WAIT_S = 10.0  # [s] lock-step: longest wait for the estimate of a demonstration
DT = budgets.PERIOD_S  # [s] lock-step stamps are k * DT
TCP_KEEP = 64  # lock-step: measured poses kept by state seq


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
        self._out: ReshapedSetpoint | None = None  # the core's last output (None: none yet)
        self._identify_prev = False
        self._awaiting: float | None = None  # lock-step: stamp of the awaited estimate
        self._awaiting_since = 0.0
        self._estimate_stamps: set[float] = set()  # stamps of the estimates received
        self._queue: list[OperatorCommand] = []
        self.identify_wait_s = IDENTIFY_WAIT_S
        self._tcp: dict[int, TcpState] = {}  # measured poses by state seq (lock-step)
        self._tcp_last: TcpState | None = None
        self._k = self.key(Setpoint)
        self.subscribe(OperatorCommand, self._on_command, check_operator_command)
        self.subscribe(ConstraintEstimate, self._on_constraint, check_constraint)
        self.subscribe(TcpState, self._on_tcp, check_tcp)

    def _on_tcp(self, msg: TcpState) -> None:
        with self._lock_core:
            self._tcp_last = msg  # the newest (a restarted robot's seq starts again at 0)
            if self.lockstep:
                self._tcp[msg.answers_state_seq] = msg
                if len(self._tcp) > TCP_KEEP:
                    for k in sorted(self._tcp)[: len(self._tcp) - TCP_KEEP]:
                        del self._tcp[k]

    def _measured(self, stamp: float) -> np.ndarray | None:
        """The measured TCP pose a hold starting now holds (module docstring); lock held."""
        msg = self._tcp_last
        if self.lockstep:
            keyed = self._tcp.get(int(round(stamp / DT)))
            if keyed is None and msg is not None:
                self.count("measured_pose_unkeyed")
            msg = keyed or msg
        return None if msg is None else pose_matrix(msg.pose)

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
        self._out = None
        t = msg.stamp if self.lockstep else time.monotonic()
        measured = self._measured(msg.stamp)
        if measured is not None:
            self.core.seed(measured, max(t, self._t_last))
        elif self._last_setpoint is not None:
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
            measured = self._measured(stamp)
            if (self._out is None and measured is not None
                    and (cmd is None or cmd.stale or not cmd.enable)):
                # a hold before any setpoint (e.g. started while the bridge's clutch is
                # dropped after a trip): hold the measured pose too, so setpoints flow
                self.core.seed(measured, t)
                self.count("seeded_at_measured_pose")
            try:
                out = self.core.update(t, cmd, self._line, measured)
            except ReshaperError as exc:
                self.count("core_rejected")
                log.warning("reshaper core rejected a command: %s", exc)
                return
            if out is None:
                self.count("no_setpoint_yet")
                return
            self._out = out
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
