"""Controller node: the controller core on the bus, one step per joint state.

Inputs: ``state/joint`` + ``state/wrench`` (joined by state seq), ``reshaper/setpoint``,
``identifier/constraint``, ``controller/mode``. Outputs per state k: ``state/tcp`` (TcpState
answering k, published as soon as state k is in: it needs no setpoint), then
``cmd/torque`` (TorqueCommand answering k); ``operator/haptic`` + ``events/safety`` on a
haptic-warning rising edge. Safety events are kept in a bounded outbox and re-published,
same seq and stamp, when the router link comes back after an outage (the simulator's rule,
`screwrail.runtime.event_outbox`; receivers dedupe); ``router_reconnects`` and
``events_republished`` count it.

Freshness (the controller never acts on stale input):
- state: each state seq is answered once; an older seq is dropped (counted); a repeated seq
  (the simulator re-publishes while it waits) gets the cached answer, never a second step.
- the wrench must belong to the same state (``state_seq == k``); the state waits for it.
- setpoint, lock-step with ``--tick-every N`` (N = 20 in the full stack): state k with
  k % N == 0 is answered only once the setpoint for that tick has arrived (Setpoint.stamp ==
  k·dt: the chain bridge -> reshaper carries the simulator time of the tick), and it applies
  from step k on. With N = 0 (no operator chain) the controller holds the pose it was seeded
  at. Real time: a setpoint older than ``--setpoint-max-age`` (receiver clock) is stale: the
  controller latches the measured TCP pose and holds it (counted).

No jump on return (`services.controller.return_limit`): after any hold — the node's start or
a robot restart, a state that is not ``ok`` (watchdog trip, fault, protective stop: the core
is re-seeded on the measured state), the core in ``hold`` (requested, or after a core
error), a stale-setpoint latch — the setpoint the laws see starts at the measured TCP pose
the arm was held at and moves toward the requested setpoint at most 0.25 m/s and 0.5 rad/s
(in the setpoint's λ coordinates when it has them, so a setpoint on a constraint line is
approached along the line), until it has caught up (within one step's limit); from then on
setpoints pass unchanged. Counted: ``return_engagements``, ``return_limited_steps``.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from dataclasses import dataclass

import numpy as np

from robots import indy7
from schemas import (
    ConstraintEstimate,
    ControllerMode,
    HapticFeedback,
    JointState,
    OperatorCommand,
    SafetyEvent,
    Setpoint,
    TcpState,
    TorqueCommand,
    Wrench,
)
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, env, node_config
from screwrail.runtime.convert import constraint_line, floats, pose_matrix, pose_msg, vec
from screwrail.runtime.event_outbox import EventOutbox, OutboxSettings, watch_router_link
from screwrail.runtime.limits import (
    check_constraint,
    check_joint_state,
    check_setpoint,
    check_wrench,
)
from screwrail.runtime.node import Node, serve
from screwrail.runtime.scenarios import DEFAULT_SCENARIO, get_scenario
from se3 import ConstraintLine
from services.controller.configs import HOLD
from services.controller.controller import Controller, make_controller
from services.controller.records import ControllerError, ControlSetpoint, RobotSample
from services.controller.return_limit import ReturnLimiter

log = logging.getLogger(__name__)

SERVICE = "controller"
RE_ENABLE_ONLY = ("operator", "re_enable")
"""ControllerMode requesters whose enabled=true is a re-enable, not a mode change."""
DT = 1e-3
WRENCH_BUFFER = 64
ESTIMATE_WAIT_S = 10.0  # [s] lock-step: longest wait for an identification's estimate


@dataclass(frozen=True)
class ControllerNodeConfig:
    mode: str = "N1"
    tick_every: int = 0  # lock-step setpoint ticks (simulator steps); 0 = none
    setpoint_max_age_s: float = 0.2  # real time: older setpoints are stale
    haptic_strength: float = 0.8
    haptic_duration_s: float = 0.3
    outbox: OutboxSettings = OutboxSettings()  # safety events re-published after an outage
    # a whole-task scenario (Scenario.follow_up): the configuration switched to when the
    # identified constraint arrives; None = the configuration stays
    mode_after_estimate: str | None = None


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


class ControllerNode(Node):
    """Thin node around `services.controller.controller.Controller`."""

    def __init__(
        self,
        cfg: NodeConfig,
        bus: Bus,
        node_cfg: ControllerNodeConfig,
        controller: Controller | None = None,
        clock: object = time.monotonic,
    ) -> None:
        super().__init__(cfg, bus)
        self.node_cfg = node_cfg
        self.core = controller or make_controller(node_cfg.mode, indy7.pinocchio_model())
        self._clock = clock
        self._wrenches: dict[int, Wrench] = {}
        self._pending: JointState | None = None  # state waiting for its wrench / tick setpoint
        self._last_k = -1
        self._last_answer: TorqueCommand | None = None
        self._tcp_published = -1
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
        self._run_mode = self.core.mode if self.core.mode != "hold" else node_cfg.mode
        self._work = threading.Event()
        self._outbox = EventOutbox(node_cfg.outbox)
        self._event_lock = threading.Lock()  # publish + record of an event vs. its replay
        self._k_tcp = self.key(TcpState)
        self._k_tau = self.key(TorqueCommand)
        self.subscribe(Wrench, self._on_wrench, check_wrench)
        self.subscribe(JointState, self._on_state, check_joint_state)
        self.subscribe(Setpoint, self._on_setpoint, check_setpoint)
        self.subscribe(ConstraintEstimate, self._on_constraint, check_constraint)
        self.subscribe(ControllerMode, self._on_mode)
        if node_cfg.tick_every > 0 and cfg.clock == "lockstep":
            self.subscribe(OperatorCommand, self._on_operator)

    # ---- inputs ------------------------------------------------------------------
    def _on_wrench(self, msg: Wrench) -> None:
        with self._lock:
            self._wrenches[msg.state_seq] = msg
            if len(self._wrenches) > WRENCH_BUFFER:
                for s in sorted(self._wrenches)[: len(self._wrenches) - WRENCH_BUFFER]:
                    del self._wrenches[s]
            self._try_pending()

    def _on_state(self, msg: JointState) -> None:
        with self._lock:
            k = msg.seq
            if k == self._last_k and self._last_answer is not None:
                self.count("duplicate_states")
                self.bus.publish(self._k_tau, self._last_answer)
                return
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
            if k <= self._last_k:
                self.count("old_states")
                return
            if self._pending is not None and self._pending.seq == k:
                # re-published while we wait (e.g. for a tick's setpoint): say TcpState again,
                # a late-joining bridge needs it to start the tick's chain
                self.count("duplicate_pending_states")
                if self._tcp_published == k:
                    self._publish_tcp(self._pending)
                self._try_pending()
                return
            if self._pending is not None and self._pending.seq < k:
                self.count("states_superseded")  # never answered: a newer state is here
            self._pending = msg
            self._try_pending()

    def _on_setpoint(self, msg: Setpoint) -> None:
        with self._lock:
            self.count("setpoints")
            if self.node_cfg.tick_every > 0 and self.cfg.clock == "lockstep":
                self._setpoints[tick_of(msg.stamp)] = msg
                self._try_pending()
            else:
                self._setpoint = control_setpoint(msg, self._line)
                self._setpoint_rx = self._now()
                self._setpoint_stale = False

    def _on_constraint(self, msg: ConstraintEstimate) -> None:
        try:
            line = constraint_line(msg)
        except (ValueError, ControllerError) as exc:
            self.count("constraints_rejected")
            log.warning("constraint estimate seq %d rejected: %s", msg.seq, exc)
            return
        with self._lock:
            self._line = line
            self._estimates_seen.add(tick_of(msg.stamp))
            self.count("constraints")
            after = self.node_cfg.mode_after_estimate
            if after is not None and self._run_mode != after and self._mode != "hold":
                self._mode = self._run_mode = after
                self.count("mode_switches_on_estimate")
                log.info("constraint in force: switching to %s", after)
            log.info("constraint estimate seq %d (stamp %.3f) in force from the state after %d",
                     msg.seq, msg.stamp, self._last_k)
            self._try_pending()

    def _on_operator(self, msg: OperatorCommand) -> None:
        """Lock-step: a falling identify level at tick j means an estimate stamped t_j is
        coming; the next tick waits for it (as the reshaper does), so the line applies from
        tick j+1 in every run whatever order the router delivers the two in."""
        with self._lock:
            prev, self._identify_prev = self._identify_prev, msg.buttons.identify
            if prev and not msg.buttons.identify:
                self._awaited.add(tick_of(msg.stamp))

    def _on_mode(self, msg: ControllerMode) -> None:
        """enabled=false -> hold; enabled=true from a re-enable-only requester (the
        operator's enable press, `screwrail enable` without --mode) changes nothing here
        (the simulator re-enables); otherwise the named configuration is switched to."""
        with self._lock:
            self.count("mode_requests")
            if not msg.enabled:
                self._mode = "hold"
            elif msg.requested_by in RE_ENABLE_ONLY:
                if self.core.mode == "hold" or self._mode == "hold":
                    self._mode = self._run_mode  # leave a requested hold
            else:
                self._mode = self._run_mode = msg.mode

    def _now(self) -> float:
        return float(self._clock())  # type: ignore[operator]

    # ---- the step ----------------------------------------------------------------
    def _try_pending(self) -> None:
        """Lock-step: answer inline (deterministic). Real time: wake the worker, which takes
        the NEWEST state (a state superseded while the worker was busy is never answered)."""
        if self.cfg.clock == "realtime":
            self._work.set()
        else:
            self._process_pending()

    def _worker(self) -> None:
        while not self.stop_event.is_set():
            if not self._work.wait(0.1):
                continue
            self._work.clear()
            with self._lock:
                self._process_pending()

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

    def _process_pending(self) -> None:
        st = self._pending
        if st is None:
            return
        k = st.seq
        w = self._wrenches.get(k)
        if w is None:
            return  # its wrench is on the way (published just before it)
        if self._tcp_published < k:
            self._publish_tcp(st)
        tick = self.node_cfg.tick_every
        if tick > 0 and self.cfg.clock == "lockstep" and k % tick == 0:
            missing = [j for j in self._awaited if j < k and j not in self._estimates_seen]
            if missing and not self._estimate_wait_over(k):
                return  # an identification ended: its estimate applies from this tick on
            sp = self._setpoints.pop(k, None)
            if sp is None:
                return  # wait for this tick's setpoint (the chain is keyed to step k)
            for old in [t for t in self._setpoints if t < k]:
                del self._setpoints[old]
                self.count("setpoints_unused")
            self._setpoint = control_setpoint(sp, self._line)
        self._pending = None
        self._answer(st, w)

    def _estimate_wait_over(self, k: int) -> bool:
        """True (give up, counted) after ESTIMATE_WAIT_S of waiting at tick k."""
        now = time.monotonic()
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

    def _publish_tcp(self, st: JointState) -> None:
        T, V = self.core.evaluator.tcp_state(vec(st.q), vec(st.dq))
        self.bus.publish(
            self._k_tcp,
            TcpState(
                seq=self.next_seq(self._k_tcp),
                stamp=st.stamp,
                pose=pose_msg(T),
                twist=floats(V),
                answers_state_seq=st.seq,
            ),
        )
        self._tcp_published = st.seq
        self._T_tcp = T

    def _current_setpoint(self) -> ControlSetpoint | None:
        if (
            self.cfg.clock == "realtime"
            and self._setpoint is not None
            and not self._setpoint_stale
            and self._now() - self._setpoint_rx > self.node_cfg.setpoint_max_age_s
        ):
            self._setpoint_stale = True
            self.count("setpoint_stale")
            self._setpoint = ControlSetpoint(pose_des=self._T_tcp.copy())
        if self._setpoint is None:
            return None
        if self._setpoint_stale:
            self._return.engage(self._setpoint.pose_des)  # the latched hold
            return self._setpoint
        return self._return.apply(self._setpoint, DT)

    def _answer(self, st: JointState, w: Wrench) -> None:
        sample = RobotSample(
            q=vec(st.q), dq=vec(st.dq), wrench=np.concatenate([vec(w.force), vec(w.torque)])
        )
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
            out = self.core.step(sample, self._current_setpoint(), mode=mode, dt=DT)
        except ControllerError as exc:
            self.count("core_errors")
            log.error("controller core rejected state %d: %s; holding", st.seq, exc)
            self.core.set_mode("hold")
            out = self.core.step(sample, None, dt=DT)
        cmd = TorqueCommand(
            seq=self.next_seq(self._k_tau), stamp=st.stamp, tau=floats(out.tau),
            answers_state_seq=st.seq,
        )
        self.bus.publish(self._k_tau, cmd)
        self._last_k = st.seq
        self._last_answer = cmd
        self.count("commands")
        if out.haptic_warning and not self._haptic:
            self._warn(st, sample.wrench)
        self._haptic = out.haptic_warning

    def _warn(self, st: JointState, wrench: np.ndarray) -> None:
        fn, nn = float(np.linalg.norm(wrench[:3])), float(np.linalg.norm(wrench[3:]))
        self.count("haptic_warnings")
        kh, ke = self.key(HapticFeedback), self.key(SafetyEvent)
        self.bus.publish(kh, HapticFeedback(
            seq=self.next_seq(kh), stamp=st.stamp, strength=self.node_cfg.haptic_strength,
            duration_s=self.node_cfg.haptic_duration_s, reason="wrench_warning"))
        with self._event_lock:
            event = SafetyEvent(
                seq=self.next_seq(ke), stamp=st.stamp, kind="haptic_warning", source=SERVICE,
                detail=f"wrench |f| = {fn:.1f} N, |n| = {nn:.1f} Nm above the vibration "
                "threshold", values={"force_norm_N": fn, "moment_norm_Nm": nn})
            self.bus.publish(ke, event)
            self._outbox.record(event, time.monotonic())

    def counters(self) -> dict[str, int]:
        out = super().counters()
        out["last_answered_state"] = max(self._last_k, 0)
        out["return_engagements"] = self._return.engagements
        out["return_limited_steps"] = self._return.limited_steps
        out["router_reconnects"] = self._outbox.reconnects
        out.setdefault("events_republished", 0)
        return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--mode", default=env("SCREWRAIL_MODE", "") or None,
                        help="initial configuration N1..N4, C1..C4, IDENT, hold (env "
                        "SCREWRAIL_MODE; default: the scenario's)")
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO", DEFAULT_SCENARIO))
    parser.add_argument("--tick-every", type=int, default=int(env("SCREWRAIL_TICK_EVERY", "0")),
                        help="lock-step: wait at every Nth state for that tick's setpoint")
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
