"""The controller's stage: every rule between its messages, pure, with time passed in.

In the manner of ros2_control's ``update(time, period)``: each input is handed in with the
caller's clock ``now`` and returns the messages to publish, in order. No bus, no thread, no
clock of its own. A node subscribes and publishes around it (services/controller/node.py); a
driver's loop may host it and call `ControllerStage.control` once per period with the state it
just measured (the co-located real-time grouping, docs/runtime.md).

Outputs per state k: `TcpState` answering k (as soon as state k and its wrench are in: it
needs no setpoint), then `TorqueCommand` answering k; `HapticFeedback` + a ``haptic_warning``
`SafetyEvent` on a rising edge of the core's haptic warning.

Freshness (the controller never acts on stale input):
- state: each state seq is answered once; an older seq is dropped (counted); a repeated seq
  (the simulator re-publishes while it waits) gets the cached answer, never a second step.
  State 0 after a later one is a robot restart: the stage starts over.
- the wrench must belong to the same state (``state_seq == k``); the state waits for it.
- setpoint, lock-step with ``tick_every = N`` (N = 20 in the full stack): state k with
  k % N == 0 is answered only once the setpoint for that tick has arrived (Setpoint.stamp ==
  k·dt: the chain bridge -> reshaper carries the simulator time of the tick), and it applies
  from step k on; after an identification ended (the operator's identify level fell at tick
  j) the next tick also waits for the estimate stamped t_j, at most `ESTIMATE_WAIT_S`. With
  N = 0 (no operator chain) the controller holds the pose it was seeded at. Real time: a
  setpoint older than ``setpoint_max_age_s`` (the caller's clock) is stale: the stage latches
  the measured TCP pose and holds it (counted as ``setpoint_stale_holds``).

No jump on return (`services.controller.return_limit`): after any hold — the start or a
robot restart, a state that is not ``ok`` (the core is re-seeded on the measured state), the
core in ``hold`` (requested, or after a core error), a stale-setpoint latch — the setpoint the
laws see starts at the measured TCP pose and moves toward the requested one at most 0.25 m/s
and 0.5 rad/s until it has caught up. Counted: ``return_engagements``,
``return_limited_steps``.

``lie_error_clipped_steps`` counts the steps in which the Lie law clipped its error (eq. 21;
the core flags each in ``ControllerStatus.lie_error_clipped``): not in the paper, so never
silent.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from schemas import (
    ConstraintEstimate,
    ControllerMode,
    HapticFeedback,
    JointState,
    Message,
    OperatorCommand,
    SafetyEvent,
    Setpoint,
    TcpState,
    TorqueCommand,
    Wrench,
    budgets,
)
from schemas.convert import constraint_line, floats, pose_matrix, pose_msg, vec
from schemas.robot_limits import check_constraint, check_setpoint
from se3 import ConstraintLine
from services.controller.configs import HOLD
from services.controller.controller import Controller, make_controller
from services.controller.records import ControllerError, ControlSetpoint, RobotSample
from services.controller.return_limit import ReturnLimiter

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

SERVICE = "controller"
RE_ENABLE_ONLY = ("operator", "re_enable")
"""ControllerMode requesters whose enabled=true is a re-enable, not a mode change."""
DT = budgets.PERIOD_S
"""[s] the period of the reference driver (the simulator's 1 kHz); a hosting driver passes
its own (`ControllerStageConfig.dt`)."""
WRENCH_BUFFER = 64
AGE_WINDOW = 5000  # real time: setpoint ages kept for the p50/p99 (5 s at 1 kHz)
ESTIMATE_WAIT_S = budgets.ESTIMATE_WAIT_S


@dataclass(frozen=True)
class ControllerStageConfig:
    mode: str = "N1"
    tick_every: int = 0  # lock-step setpoint ticks (driver steps); 0 = none
    setpoint_max_age_s: float = budgets.SETPOINT_MAX_AGE_S  # real time: older ones are stale
    haptic_strength: float = 0.8
    haptic_duration_s: float = 0.3
    # a whole-task scenario (Scenario.follow_up): the configuration switched to when the
    # identified constraint arrives; None = the configuration stays
    mode_after_estimate: str | None = None
    dt: float = DT  # [s] the driver's period
    tcp_every: int = 1  # TcpState for states with seq % tcp_every == 0 (a hosting driver: 10,
    #   the identifier's sampling; the bridge takes the newest)


def tick_of(stamp: float, dt: float = DT) -> int:
    """The simulator step a lock-step stamp (k·dt) names."""
    return int(round(stamp / dt))


def control_setpoint(sp: Setpoint, line: ConstraintLine | None) -> ControlSetpoint:
    """Wire Setpoint (+ the constraint in force) -> the core's ControlSetpoint."""
    return ControlSetpoint(
        pose_des=pose_matrix(sp.pose_des),
        t0=pose_matrix(sp.t0),
        lambda_des=vec(sp.lambda_des),
        constraint=line,
        constrained=sp.constrained,
    )


@dataclass
class _State:
    """A measured state waiting for its wrench (or, lock-step, its tick's setpoint)."""

    seq: int
    stamp: float
    q: Array
    dq: Array
    status: str


class ControllerStage:
    """The controller service's rules around `services.controller.controller.Controller`.

    `lockstep`: answer a state as soon as it can be answered (inline, deterministic). Real
    time (`lockstep=False`): inputs only record; `step` answers the newest state, so a state
    superseded while the caller was busy is never answered.
    """

    service = SERVICE
    remote_inputs: dict[type[Message], Callable[[Any], str | None] | None] = {
        Setpoint: check_setpoint, ConstraintEstimate: check_constraint, ControllerMode: None}
    """What a hosting driver drains from the bus each period, with the edge checks."""

    def __init__(self, cfg: ControllerStageConfig, lockstep: bool = True,
                 controller: Controller | None = None) -> None:
        self.cfg = cfg
        self.lockstep = lockstep
        if controller is None:
            from robots import indy7

            controller = make_controller(cfg.mode, indy7.pinocchio_model())
        self.core = controller
        self.counters: Counter[str] = Counter()
        self._seq: Counter[str] = Counter()
        self._wrenches: dict[int, Array] = {}
        self._pending: _State | None = None
        self._last_k = -1
        self._last_answer: TorqueCommand | None = None
        self._tcp_published = -1
        self._T_tcp: Array = np.eye(4)
        self._setpoints: dict[int, Setpoint] = {}  # lock-step: tick -> setpoint
        self._setpoint: ControlSetpoint | None = None
        self._setpoint_rx = 0.0
        self._setpoint_stale = False
        self._line: ConstraintLine | None = None
        self._mode: str | None = None
        self._haptic = False
        self._identify_prev = False
        self._awaited: set[int] = set()  # lock-step: ticks whose identification ended
        self._estimates_seen: set[int] = set()  # ticks (stamps) of the estimates received
        self._estimate_wait_since: tuple[int, float] | None = None
        self._return = ReturnLimiter()
        self._started = False  # False until the first state is answered (or after a restart)
        self._run_mode = self.core.mode if self.core.mode != "hold" else cfg.mode
        self.setpoint_ages: deque[float] = deque(maxlen=AGE_WINDOW)  # [s] real time, per step

    # ---- bookkeeping -------------------------------------------------------------------
    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    def _next_seq(self, kind: str) -> int:
        n = self._seq[kind]
        self._seq[kind] = n + 1
        return n

    @property
    def last_answered_state(self) -> int:
        return self._last_k

    @property
    def return_limiter(self) -> ReturnLimiter:
        return self._return

    def all_counters(self) -> dict[str, int]:
        """The stage's counters, with those of the return limiter."""
        out = dict(self.counters)
        out["last_answered_state"] = max(self._last_k, 0)
        out["return_engagements"] = self._return.engagements
        out["return_limited_steps"] = self._return.limited_steps
        out.setdefault("setpoint_stale_holds", 0)
        out.setdefault("lie_error_clipped_steps", 0)
        return out

    # ---- inputs ------------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> list[Message]:
        """Any input message -> what to publish."""
        if isinstance(msg, JointState):
            return self.on_state(msg, now)
        if isinstance(msg, Wrench):
            return self.on_wrench(msg, now)
        if isinstance(msg, Setpoint):
            return self.on_setpoint(msg, now)
        if isinstance(msg, ConstraintEstimate):
            return self.on_constraint(msg, now)
        if isinstance(msg, ControllerMode):
            return self.on_mode(msg, now)
        if isinstance(msg, OperatorCommand):
            return self.on_operator(msg, now)
        self.count("unexpected_inputs")
        return []

    def on_wrench(self, msg: Wrench, now: float) -> list[Message]:
        self._store_wrench(msg.state_seq, np.concatenate([vec(msg.force), vec(msg.torque)]))
        return self._try_pending(now)

    def _store_wrench(self, state_seq: int, wrench: Array) -> None:
        self._wrenches[state_seq] = wrench
        if len(self._wrenches) > WRENCH_BUFFER:
            for s in sorted(self._wrenches)[: len(self._wrenches) - WRENCH_BUFFER]:
                del self._wrenches[s]

    def on_state(self, msg: JointState, now: float) -> list[Message]:
        k = msg.seq
        if k == self._last_k and self._last_answer is not None:
            self.count("duplicate_states")
            return [self._last_answer]
        self._restart_on_seq_zero(k)
        if k <= self._last_k:
            self.count("old_states")
            return []
        out: list[Message] = []
        if self._pending is not None and self._pending.seq == k:
            # re-published while we wait (e.g. for a tick's setpoint): say TcpState again,
            # a late-joining bridge needs it to start the tick's chain
            self.count("duplicate_pending_states")
            if self._tcp_published == k:
                out.append(self._tcp_msg(self._pending))
            return out + self._try_pending(now)
        if self._pending is not None and self._pending.seq < k:
            self.count("states_superseded")  # never answered: a newer state is here
        self._pending = _State(k, msg.stamp, vec(msg.q), vec(msg.dq), msg.status)
        return self._try_pending(now)

    def _restart_on_seq_zero(self, k: int) -> None:
        if k == 0 and self._last_k > 0:
            log.warning("state seq 0 after %d: the robot restarted; controller restarts",
                        self._last_k)
            self.count("robot_restarts")
            self.core.reset()
            self._started = False
            self._last_k, self._last_answer, self._tcp_published = -1, None, -1
            self._pending, self._setpoints = None, {}
            self._awaited, self._estimates_seen = set(), set()
            self._wrenches = {s: w for s, w in self._wrenches.items() if s == 0}

    def on_setpoint(self, msg: Setpoint, now: float) -> list[Message]:
        self.count("setpoints")
        if self.cfg.tick_every > 0 and self.lockstep:
            self._setpoints[tick_of(msg.stamp, self.cfg.dt)] = msg
            return self._try_pending(now)
        self._setpoint = control_setpoint(msg, self._line)
        self._setpoint_rx = now
        self._setpoint_stale = False
        return []

    def on_constraint(self, msg: ConstraintEstimate, now: float) -> list[Message]:
        try:
            line = constraint_line(msg)
        except (ValueError, ControllerError) as exc:
            self.count("constraints_rejected")
            log.warning("constraint estimate seq %d rejected: %s", msg.seq, exc)
            return []
        self._line = line
        self._estimates_seen.add(tick_of(msg.stamp, self.cfg.dt))
        self.count("constraints")
        after = self.cfg.mode_after_estimate
        if after is not None and self._run_mode != after and self._mode != "hold":
            self._mode = self._run_mode = after
            self.count("mode_switches_on_estimate")
            log.info("constraint in force: switching to %s", after)
        log.info("constraint estimate seq %d (stamp %.3f) in force from the state after %d",
                 msg.seq, msg.stamp, self._last_k)
        return self._try_pending(now)

    def on_operator(self, msg: OperatorCommand, now: float) -> list[Message]:
        """Lock-step: a falling identify level at tick j means an estimate stamped t_j is
        coming; the next tick waits for it (as the reshaper does), so the line applies from
        tick j+1 in every run whatever order the router delivers the two in."""
        if not (self.cfg.tick_every > 0 and self.lockstep):
            return []
        prev, self._identify_prev = self._identify_prev, msg.buttons.identify
        if prev and not msg.buttons.identify:
            self._awaited.add(tick_of(msg.stamp, self.cfg.dt))
        return []

    def on_mode(self, msg: ControllerMode, now: float) -> list[Message]:
        """enabled=false -> hold; enabled=true from a re-enable-only requester (the
        operator's enable press, `screwrail enable` without --mode) changes nothing here
        (the driver re-enables); otherwise the named configuration is switched to."""
        self.count("mode_requests")
        if not msg.enabled:
            self._mode = "hold"
        elif msg.requested_by in RE_ENABLE_ONLY:
            if self.core.mode == "hold" or self._mode == "hold":
                self._mode = self._run_mode  # leave a requested hold
        else:
            self._mode = self._run_mode = msg.mode
        return []

    # ---- the step ----------------------------------------------------------------------
    def _try_pending(self, now: float) -> list[Message]:
        """Lock-step: answer inline (deterministic). Real time: `step` answers."""
        return self._process_pending(now) if self.lockstep else []

    def step(self, now: float) -> list[Message]:
        """Real time: answer the newest pending state if its wrench is in."""
        return self._process_pending(now)

    def control(self, seq: int, stamp: float, q: Array, dq: Array, wrench: Array,
                status: str, now: float) -> tuple[Array | None, list[Message]]:
        """A hosting driver's call, once per period: the state it just measured (joint
        values, the wrench of the same instant, the status word of `JointState`) -> the
        torque to apply now (None: the state was not answered, hold) and the messages to
        publish (`TcpState`, `TorqueCommand`, haptic)."""
        self._restart_on_seq_zero(seq)
        if seq <= self._last_k:
            self.count("old_states")
            return None, []
        self._pending = _State(seq, stamp, q, dq, status)
        out = self._process_pending(now, wrench)  # the wrench of this instant, not buffered
        if self._last_k != seq or self._last_answer is None:
            return None, out
        return self._last_tau, out

    def _process_pending(self, now: float, wrench: Array | None = None) -> list[Message]:
        st = self._pending
        if st is None:
            return []
        k = st.seq
        w = wrench if wrench is not None else self._wrenches.get(k)
        if w is None:
            return []  # its wrench is on the way (published just before it)
        out: list[Message] = []
        if self._tcp_published < k:
            self._update_tcp(st)
            if k % self.cfg.tcp_every == 0:
                out.append(self._tcp_msg(st))
        tick = self.cfg.tick_every
        if tick > 0 and self.lockstep and k % tick == 0:
            missing = [j for j in self._awaited if j < k and j not in self._estimates_seen]
            if missing and not self._estimate_wait_over(k, now):
                return out  # an identification ended: its estimate applies from this tick on
            sp = self._setpoints.pop(k, None)
            if sp is None:
                return out  # wait for this tick's setpoint (the chain is keyed to step k)
            for old in [t for t in self._setpoints if t < k]:
                del self._setpoints[old]
                self.count("setpoints_unused")
            self._setpoint = control_setpoint(sp, self._line)
        self._pending = None
        return out + self._answer(st, w, now)

    def _estimate_wait_over(self, k: int, now: float) -> bool:
        """True (give up, counted) after ESTIMATE_WAIT_S of waiting at tick k."""
        if self._estimate_wait_since is None or self._estimate_wait_since[0] != k:
            self._estimate_wait_since = (k, now)
            self.count("estimates_awaited")
            return False
        if now - self._estimate_wait_since[1] > ESTIMATE_WAIT_S:
            self.count("estimate_wait_timeouts")
            log.warning("no constraint estimate for the identification that ended before "
                        "step %d: going on without", k)
            self._awaited.clear()
            return True
        return False

    def _update_tcp(self, st: _State) -> None:
        self._T_tcp, self._V_tcp = self.core.evaluator.tcp_state(st.q, st.dq)
        self._tcp_published = st.seq

    def _tcp_msg(self, st: _State) -> TcpState:
        if self._tcp_published != st.seq:
            self._update_tcp(st)
        return TcpState(seq=self._next_seq("tcp"), stamp=st.stamp, pose=pose_msg(self._T_tcp),
                        twist=floats(self._V_tcp), answers_state_seq=st.seq)

    def _current_setpoint(self, now: float) -> ControlSetpoint | None:
        if not self.lockstep and self._setpoint is not None:
            age = now - self._setpoint_rx
            if not self._setpoint_stale and age > self.cfg.setpoint_max_age_s:
                self._setpoint_stale = True
                self.count("setpoint_stale")
                self.count("setpoint_stale_holds")
                self._setpoint = ControlSetpoint(pose_des=self._T_tcp.copy())
            if not self._setpoint_stale:
                self.setpoint_ages.append(age)
        if self._setpoint is None:
            return None
        if self._setpoint_stale:
            self._return.engage(self._setpoint.pose_des)  # the latched hold
            return self._setpoint
        return self._return.apply(self._setpoint, self.cfg.dt)

    def _answer(self, st: _State, wrench: Array, now: float) -> list[Message]:
        sample = RobotSample(q=st.q, dq=st.dq, wrench=wrench)
        if st.status != "ok" and self._mode != "hold":
            # the robot is held by its own safety: keep the nominal robot on the real one,
            # so leaving the hold never jumps (re-seed on the next ok state)
            self.core.reset()
            self.count("states_not_ok")
        if not self._started or st.status != "ok" or self.core.mode == HOLD:
            self._return.engage(self._T_tcp)  # held here: the next setpoints start from it
            self._started = True
        mode, self._mode = self._mode, None
        try:
            res = self.core.step(sample, self._current_setpoint(now), mode=mode, dt=self.cfg.dt)
        except ControllerError as exc:
            self.count("core_errors")
            log.error("controller core rejected state %d: %s; holding", st.seq, exc)
            self.core.set_mode("hold")
            res = self.core.step(sample, None, dt=self.cfg.dt)
        cmd = TorqueCommand(seq=self._next_seq("tau"), stamp=st.stamp, tau=floats(res.tau),
                            answers_state_seq=st.seq)
        self._last_k = st.seq
        self._last_answer = cmd
        self._last_tau = res.tau
        self.count("commands")
        if res.status.lie_error_clipped:  # a deviation from the paper: counted when it acts
            self.count("lie_error_clipped_steps")
        out: list[Message] = [cmd]
        if res.haptic_warning and not self._haptic:
            out += self._warn(st, wrench)
        self._haptic = res.haptic_warning
        return out

    def _warn(self, st: _State, wrench: Array) -> Sequence[Message]:
        fn, nn = float(np.linalg.norm(wrench[:3])), float(np.linalg.norm(wrench[3:]))
        self.count("haptic_warnings")
        return (
            HapticFeedback(seq=self._next_seq("haptic"), stamp=st.stamp,
                           strength=self.cfg.haptic_strength,
                           duration_s=self.cfg.haptic_duration_s, reason="wrench_warning"),
            SafetyEvent(seq=self._next_seq("event"), stamp=st.stamp, kind="haptic_warning",
                        source=SERVICE,
                        detail=f"wrench |f| = {fn:.1f} N, |n| = {nn:.1f} Nm above the "
                        "vibration threshold",
                        values={"force_norm_N": fn, "moment_norm_Nm": nn}),
        )


def age_counters(ages: Sequence[float]) -> dict[str, int]:
    """``setpoint_age_p50_us`` / ``_p99_us`` of setpoint ages [s] (none without ages)."""
    if not ages:
        return {}
    p50, p99 = np.percentile(np.asarray(ages, dtype=float), [50, 99])
    return {"setpoint_age_p50_us": round(p50 * 1e6), "setpoint_age_p99_us": round(p99 * 1e6)}
