"""The reshaper's stage: every rule between its messages, pure, with time passed in.

Each input is handed in with the caller's clock ``now`` and returns the `Setpoint`s to
publish, in order; `step(now)` is the timer. No bus, no thread, no clock of its own. A node
subscribes and publishes around it (services/reshaper/node.py); the lock-step composition
(experiments/lockstep.py) calls `ReshaperStage.reshape` with the core's values directly.

Time given to the core: lock-step, the command's stamp (the simulator time of its tick, so
the Setpoint's stamp tells the controller from which step it applies); real time, ``now``,
and `step` turns a silent operator stream into a hold (the core's staleness rule) once no
update came for a timer period.

Acceptance of operator commands (by their seq): an older seq is a restarted bridge (a fresh
core, seeded where the robot is: ``source_restarts``); a repeated seq is a duplicate
(``commands_duplicate``), or, if the last setpoint answers it, a lock-step replay whose
setpoint is replayed, never re-computed (``setpoint_replayed``). A core time that goes back
is refused (``commands_out_of_order``), and so is what the core rejects (``core_rejected``).

Constraint estimates: an estimate that is not a valid line is refused
(``constraints_rejected``); the newest valid one is in force from the next command. Lock-step
handover: when the operator's identify level falls at the command stamped t_j, the commands
after it wait (queued, in order) for the estimate stamped t_j, so the new line applies from
the next tick in every run; after `ReshaperStageConfig.identify_wait_s` of waiting (caller's
clock) they go on without it (``identify_wait_timeouts``).

Hold rule (shared with the controller's stale-setpoint latch, docs/runtime.md): a hold
(operator stream stale or silent, enable released, the bridge's clutch dropped after a
trip) holds the robot's measured TCP pose at the moment it begins, so the arm stops where
it is and nothing moves when commands resume. Real time: the latest TcpState; lock-step:
the TcpState of the command's tick (the latest one if it has not arrived, counted
``measured_pose_unkeyed``). A restarted bridge seeds the fresh core there too, and so does a
hold before the first setpoint (the reshaper started while the bridge holds:
``seeded_at_measured_pose``), so setpoints flow.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from schemas import ConstraintEstimate, Message, OperatorCommand, Setpoint, TcpState, budgets
from schemas.convert import constraint_line, floats, pose_matrix, pose_msg
from se3 import ConstraintLine
from services.reshaper.config import ReshaperConfig
from services.reshaper.core import OperatorInput, ReshapedSetpoint, Reshaper, ReshaperError

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

SERVICE = "reshaper"
TIMER_PERIOD_S = 0.02  # [s] real time: an update at least this often (silence -> hold)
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


@dataclass(frozen=True)
class ReshaperStageConfig:
    core: ReshaperConfig = field(default_factory=ReshaperConfig)
    timer_period_s: float = TIMER_PERIOD_S  # real time: silence -> hold after this [s]
    identify_wait_s: float = IDENTIFY_WAIT_S  # lock-step: give up on an estimate after [s]
    dt: float = DT  # [s] the driver's period (lock-step stamps are k * dt)


class ReshaperStage:
    """The reshaper service's rules around `services.reshaper.core.Reshaper`.

    `lockstep`: the core's time is each command's stamp and measured poses are keyed by
    state; real time (`lockstep=False`): the core's time is ``now``.
    """

    service = SERVICE

    def __init__(self, cfg: ReshaperStageConfig | None = None, lockstep: bool = True,
                 core: Reshaper | None = None) -> None:
        self.cfg = cfg or ReshaperStageConfig()
        self.lockstep = lockstep
        self.core = core or Reshaper(self.cfg.core)
        self.counters: Counter[str] = Counter()
        self._sp_seq = 0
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
        self._tcp: dict[int, TcpState] = {}  # measured poses by state seq (lock-step)
        self._tcp_last: TcpState | None = None

    # ---- bookkeeping -------------------------------------------------------------------
    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    def all_counters(self) -> dict[str, int]:
        return dict(self.counters)

    @property
    def line(self) -> ConstraintLine | None:
        """The constraint in force (the newest valid estimate)."""
        return self._line

    @property
    def latest_tcp(self) -> TcpState | None:
        """The newest measured TCP pose received."""
        return self._tcp_last

    @property
    def awaiting(self) -> float | None:
        """Lock-step: the stamp of the estimate the queued commands wait for (None: none)."""
        return self._awaiting

    # ---- inputs ------------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> list[Message]:
        """Any input message -> what to publish."""
        if isinstance(msg, OperatorCommand):
            return list(self.on_command(msg, now))
        if isinstance(msg, ConstraintEstimate):
            return list(self.on_constraint(msg, now))
        if isinstance(msg, TcpState):
            self.on_tcp(msg, now)
            return []
        self.count("unexpected_inputs")
        return []

    def on_tcp(self, msg: TcpState, now: float) -> None:
        self._tcp_last = msg  # the newest (a restarted robot's seq starts again at 0)
        if self.lockstep:
            self._tcp[msg.answers_state_seq] = msg
            if len(self._tcp) > TCP_KEEP:
                for k in sorted(self._tcp)[: len(self._tcp) - TCP_KEEP]:
                    del self._tcp[k]

    def on_constraint(self, msg: ConstraintEstimate, now: float) -> list[Setpoint]:
        try:
            line = constraint_line(msg)
        except ValueError as exc:
            self.count("constraints_rejected")
            log.warning("constraint estimate seq %d rejected: %s", msg.seq, exc)
            return []
        awaited = self._awaiting is not None and msg.stamp == self._awaiting
        self._estimate_stamps.add(msg.stamp)
        self._line = line
        self.count("constraints")
        if not awaited:
            if self.lockstep:
                self.count("constraints_unkeyed")  # applies from the next command on
            return []
        self._awaiting = None
        return self._release(now)

    def on_command(self, msg: OperatorCommand, now: float) -> list[Setpoint]:
        if msg.seq < self._last_cmd_seq:
            self._restart_source(msg, now)
        last = self._last_setpoint
        if msg.seq == self._last_cmd_seq and last is not None and (
                last.answers_command_seq == msg.seq):
            # a replayed command (lock-step start-up): replay its setpoint, never re-run
            self.count("setpoint_replayed")
            return [last]
        if msg.seq <= self._last_cmd_seq:
            self.count("commands_duplicate")
            return []
        self._last_cmd_seq = msg.seq
        if self._awaiting is not None:
            self._queue.append(msg)  # lock-step: after an identification, in order
            self.count("commands_queued")
            return []
        return self._process(msg, now)

    def step(self, now: float) -> list[Setpoint]:
        """The timer. Real time: no update for a timer period -> an update without a command
        (a silent stream becomes a hold). Lock-step: stop waiting for an estimate after
        identify_wait_s (a failed fit) and go on with the queued commands."""
        if not self.lockstep:
            if now - self._t_last < self.cfg.timer_period_s:
                return []
            return self._publish(self.reshape(now, None, self._line, self._measured(now)), now)
        if self._awaiting is None or now - self._awaiting_since <= self.cfg.identify_wait_s:
            return []
        log.warning("no constraint estimate for the identification ending at t=%.3f s "
                    "within %.0f s: going on without", self._awaiting, self.cfg.identify_wait_s)
        self._awaiting = None
        self.count("identify_wait_timeouts")
        return self._release(now)

    # ---- the core ----------------------------------------------------------------------
    def seed(self, T_current: ArrayLike, t: float) -> ReshapedSetpoint:
        """Hold the robot's current TCP pose from time t on, so the next command blends in
        (the constraint is kept): the lock-step composition's start and re-enable."""
        self._out = self.core.seed(T_current, t)
        self._t_last = max(self._t_last, t)
        return self._out

    def reshape(self, t: float, cmd: OperatorInput | None, line: ConstraintLine | None,
                measured: Array | None) -> ReshapedSetpoint | None:
        """One update of the core at time t with the command (None: none new), the
        constraint in force and the measured TCP pose -> the setpoint (None: none; counted)."""
        if t < self._t_last:
            self.count("commands_out_of_order")
            return None
        self._t_last = t
        if (self._out is None and measured is not None
                and (cmd is None or cmd.stale or not cmd.enable)):
            # a hold before any setpoint (e.g. started while the bridge's clutch is
            # dropped after a trip): hold the measured pose too, so setpoints flow
            self.core.seed(measured, t)
            self.count("seeded_at_measured_pose")
        try:
            out = self.core.update(t, cmd, line, measured)
        except ReshaperError as exc:
            self.count("core_rejected")
            log.warning("reshaper core rejected a command: %s", exc)
            return None
        if out is None:
            self.count("no_setpoint_yet")
            return None
        self._out = out
        self.count("holding" if out.holding else "setpoints")
        if out.stale:
            self.count("stale_holds")
        return out

    # ---- internals ---------------------------------------------------------------------
    def _measured(self, stamp: float) -> Array | None:
        """The measured TCP pose a hold starting now holds (module docstring)."""
        msg = self._tcp_last
        if self.lockstep:
            keyed = self._tcp.get(int(round(stamp / self.cfg.dt)))
            if keyed is None and msg is not None:
                self.count("measured_pose_unkeyed")
            msg = keyed or msg
        return None if msg is None else pose_matrix(msg.pose)

    def _restart_source(self, msg: OperatorCommand, now: float) -> None:
        """The bridge restarted (its seq went back): a fresh core that holds the measured
        pose (else the last setpoint), so the new stream blends in from there (the core
        accepts increasing seq only)."""
        log.warning("operator command seq %d after %d: the bridge restarted", msg.seq,
                    self._last_cmd_seq)
        self.count("source_restarts")
        self.core = Reshaper(self.core.config)
        self._out = None
        t = max(msg.stamp if self.lockstep else now, self._t_last)
        measured = self._measured(msg.stamp)
        if measured is not None:
            self.core.seed(measured, t)
        elif self._last_setpoint is not None:
            self.core.seed(pose_matrix(self._last_setpoint.pose_des), t)
        self._last_cmd_seq = -1
        self._queue = []

    def _process(self, msg: OperatorCommand, now: float) -> list[Setpoint]:
        t = msg.stamp if self.lockstep else now
        out = self._publish(
            self.reshape(t, operator_input(msg), self._line, self._measured(msg.stamp)),
            msg.stamp)
        ended = self._identify_prev and not msg.buttons.identify
        self._identify_prev = msg.buttons.identify
        if ended and self.lockstep and msg.stamp not in self._estimate_stamps:
            # the identifier answers this command's stamp; later commands wait for it, so
            # the new constraint applies from the next tick in every run (an estimate that
            # came first is in force already)
            self._awaiting = msg.stamp
            self._awaiting_since = now
            self.count("identifications_awaited")
        return out

    def _release(self, now: float) -> list[Setpoint]:
        queued, self._queue = self._queue, []
        out: list[Setpoint] = []
        for cmd in queued:
            if self._awaiting is not None:  # a queued command ended an identification too
                self._queue.append(cmd)
                continue
            out += self._process(cmd, now)
        return out

    def _publish(self, out: ReshapedSetpoint | None, stamp: float) -> list[Setpoint]:
        if out is None:
            return []
        sp = setpoint_msg(out, self._sp_seq, stamp)
        self._sp_seq += 1
        self._last_setpoint = sp
        return [sp]
