"""Simulator node: the MuJoCo simulator core on the bus, in paced lock-step or real time.

Publishes, per step k: ``state/wrench`` (Wrench, state_seq k), then ``state/joint``
(JointState seq = sim_step = k), and every ``truth_every`` steps ``sim/ground_truth``.
Subscribes to ``cmd/torque`` and ``controller/mode`` (``enabled=true`` = re-enable request).

Clocks (docs/runtime.md):
- lockstep (default): the simulator is the clock master. After publishing state k it waits
  for the TorqueCommand with ``answers_state_seq == k``, applies it, steps, never faster than
  1 kHz of wall time (``--no-pace``: as fast as the loop goes). While waiting it re-publishes
  state k every 100 ms (a late-joining or restarted controller picks it up; the controller
  answers a state once). Before the first command arrives nothing is a fault (start-up). A
  peer silent for ``--fault-after`` (1 s) is a fault: ``fault`` SafetyEvent, the robot steps in
  safe hold at 1 kHz and status "fault"; recovery needs fresh answers again (the watchdog
  core's rule) AND a re-enable (ControllerMode enabled=true, from the operator bridge on an
  enable press or from the supervisor).
- realtime: own 1 kHz clock, the newest command applied (zero-order hold). The watchdog core
  counts the simulator's own steps since the last fresh command (fresh = a command not seen
  before that answers one of the last ``--watchdog-steps`` states); N = 20 -> safe hold +
  ``watchdog_trip`` event; recovery after fresh commands and a re-enable. After a stall of
  the loop itself (> ``RESYNC_AFTER`` behind) the schedule is re-based on now (counted as a
  resync), so it does not race to catch up; every late step is counted as an overrun.
  The clock is `services.simulator.rtclock.DeadlineClock` (the definition of a deadline miss
  is there and in docs/performance.md; its wake-late / work histograms are in NodeStats as
  ``rt.*``). Torque commands are polled from a Zenoh ring channel on the loop thread
  (`services.simulator.inbox`; ``--rt-commands callback`` restores the Zenoh-thread
  callback). Options: ``--rt-priority N`` puts every thread of the process at SCHED_FIFO N
  (normal scheduling when not permitted), ``--rt-nice N`` (without it) sets their nice value,
  ``--rt-spin-us`` busy-waits the last part of each period.

Safety events (either clock) are kept in a bounded outbox and re-published, same seq, when the
router link comes back after an outage (`screwrail.runtime.event_outbox`; receivers dedupe by
(source, seq)); ``router_reconnects`` and ``events_republished`` count it.

Driver contract (docs/driver-contract.md):
- Start-up: until the first command is applied the robot is held; its joint states report
  ``safe_hold`` (``ok`` means following commands), with no fault and no event.
- Torques: the edge (`schemas.robot_limits.check_torque`) rejects only non-finite values
  and magnitudes beyond ``TORQUE_REJECT_FACTOR`` x the limit; the core clips the rest to the
  joint limits and counts ``torque_clipped_steps``.
- Protective stop: latched in the core; a re-enable request releases it when the measured
  wrench is back under its limits and commands flow (lock-step: the answer to the current
  state is in; real time: the watchdog is running), in either clock.
- NodeStats carries the contract counters from the first publication (`CONTRACT_COUNTERS`),
  next to the older detailed ones (``commands_duplicate``, ``sim.*``, ...).
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from schemas import (
    ControllerMode,
    JointState,
    Message,
    NodeStats,
    SafetyEvent,
    SimGroundTruth,
    TorqueCommand,
    Wrench,
    budgets,
)
from schemas.convert import floats, pose_msg, vec
from schemas.robot_limits import check_torque
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env, env_float, env_int
from screwrail.runtime.event_outbox import EventOutbox, OutboxSettings, watch_router_link
from screwrail.runtime.node import Node, serve
from screwrail.runtime.publisher import QueuedPublisher
from screwrail.runtime.scenarios import DEFAULT_SCENARIO, get_scenario
from screwrail.runtime.stack_end import END_COUNTER, END_LINGER_S
from services.simulator.core import JointStateSample, SimConfig, Simulator, WrenchSample
from services.simulator.inbox import PolledInbox
from services.simulator.rtclock import ClockSettings, DeadlineClock, apply_scheduling
from services.simulator.safety import EventKind, SafetyEventRecord
from services.simulator.watchdog import Watchdog, WatchdogState

log = logging.getLogger(__name__)

SERVICE = "simulator"
CONTRACT_COUNTERS = (
    "steps",
    "torque_clipped_steps",
    "safe_hold_steps",
    "protective_stops",
    "rejected_commands",
    "late_commands",
    "missing_commands",
    "watchdog_trips",
    "overruns",
)
"""NodeStats counters the driver contract names (docs/driver-contract.md, safety item 5):
- rejected_commands: torque payloads refused: by the bus's decoder (every
  ``bus.rejected.<reason>`` of this node's bus, see `SimulatorNode.counters`), by the edge
  magnitude check (``rejected.out_of_range``), answering a state never published
  (``commands_future``), or by the core (wrong shape / non-finite, ``sim.rejected_commands``);
- late_commands: commands answering an older state (``commands_duplicate``,
  ``commands_out_of_order``, ``stale_commands``), never applied in lock-step;
- missing_commands: own ticks after the first command without a fresh command (real time:
  a step with no new fresh command; lock-step: a safe-hold step of the peer-silence fault);
- overruns: own 1 kHz clock ticks that started late (real time; lock-step: the fault's
  safe-hold clock; paced lock-step steps wait for the peer by design and are not counted).
"""
REPUBLISH_EVERY_S = 0.1
RESYNC_AFTER_S = budgets.RESYNC_AFTER_S
ON_TIME_S = budgets.ON_TIME_S
MAX_CATCH_UP = budgets.MAX_CATCH_UP
"""Stepping every period of a long stall would cost more CPU than the periods last on a
loaded machine (a spiral); the rest are missed cycles too, counted in ``catch_up_dropped``."""
SWITCH_INTERVAL_S = 2e-4
"""[s] real time: the interpreter's thread switch interval, so the loop thread waits at most
this long for the GIL held by the publisher or a Zenoh callback (the default is 5 ms)."""


@dataclass(frozen=True)
class SimNodeConfig:
    """Simulator-node settings (flags / environment)."""

    scenario: str = DEFAULT_SCENARIO
    seed: int = 0
    fault_after_s: float = budgets.PEER_SILENT_S
    watchdog_steps: int = budgets.WATCHDOG_PERIODS
    truth_every: int = 10
    max_steps: int = 0  # 0 = run until stopped
    pace: bool = True
    attached: bool | None = None
    wait_for: tuple[str, ...] = ()  # services whose NodeStats must be seen before stepping
    rt_clock: ClockSettings = ClockSettings()  # real time: period, spin, SCHED_FIFO priority
    poll_commands: bool = True  # real time: poll torque commands in the loop (no callback)
    outbox: OutboxSettings = OutboxSettings()  # safety events re-published after an outage
    plant_clock: str = "wall"  # real time: "wall" (as a robot: periods a stall skipped are
    #   stepped with the held torque) or "ticks" (the simulator only: physics pauses in a stall)
    host: tuple[str, ...] = ()  # real time: stages run in this loop (services.stages.HOSTABLE)
    hosted_mode: str | None = None  # the hosted controller's configuration (None: scenario's)
    setpoint_max_age_s: float = budgets.SETPOINT_MAX_AGE_S  # the hosted controller's
    observe_every: int = budgets.IDENTIFIER_SAMPLE_EVERY  # hosting: joint state + wrench
    #   are published for every Nth state only (observers; the torque edge is in-process)


class SimulatorNode(Node):
    """Thin node around `services.simulator.core.Simulator`."""

    def __init__(self, cfg: NodeConfig, bus: Bus, sim_cfg: SimNodeConfig) -> None:
        super().__init__(cfg, bus)
        self.sim_cfg = sim_cfg
        self.sim = Simulator(
            get_scenario(sim_cfg.scenario).get_scene(),
            config=SimConfig(seed=sim_cfg.seed, attached=sim_cfg.attached),
        )
        self.dt = self.sim.dt
        self._cond = threading.Condition()
        self._cmd: TorqueCommand | None = None  # newest command received
        self._cmd_new = False  # newest not applied yet
        self._last_answer = -1  # newest answers_state_seq received
        self._published_k = -1  # newest state seq published
        self._re_enable = False
        self._commanded = False  # a command was applied since start-up (else: held)
        self._k_state_seq = self.key(JointState)
        self._k_wrench = self.key(Wrench)
        self._k_truth = self.key(SimGroundTruth)
        self._k_event = self.key(SafetyEvent)
        self._k_cmd = self.key(TorqueCommand)
        self._inbox: PolledInbox | None = None
        self._hosted = self._make_hosted(cfg, sim_cfg)
        self._hosted_lock = threading.Lock()  # the hosted stage vs. the stats thread
        self._pub: QueuedPublisher | None = None  # real time: the publisher thread
        if self._hosted is not None:
            pass  # the torque comes from the hosted stage: cmd/torque is not an input
        elif cfg.clock == "realtime" and sim_cfg.poll_commands:
            self._inbox = PolledInbox(bus, self._k_cmd)
        else:
            self.subscribe(TorqueCommand, self._on_command, check_torque)
        self._held_tau: np.ndarray | None = None  # real time: the torque applied last
        self._on_time = 0
        self._periods = 0
        self._recent_stall_us = 0  # the longest lateness between two NodeStats
        self._rt_clock = DeadlineClock(sim_cfg.rt_clock)
        self._outbox = EventOutbox(sim_cfg.outbox)
        self._event_lock = threading.Lock()  # events go out in seq order, replays included
        self.rt_scheduling = "normal"
        self.subscribe(ControllerMode, self._on_mode)
        self._present: set[str] = set()
        self.bus.subscribe(f"screwrail/{cfg.robot}/stats/*", self._on_stats)
        self.fault = False
        self._fault_watchdog = Watchdog(limit_steps=sim_cfg.watchdog_steps)
        self._rt_watchdog = Watchdog(limit_steps=sim_cfg.watchdog_steps)
        self._state = self.sim.joint_state()
        self._wrench = self.sim.last_wrench()

    @staticmethod
    def _make_hosted(cfg: NodeConfig, sim_cfg: SimNodeConfig) -> object | None:
        if not sim_cfg.host:
            return None
        if cfg.clock != "realtime":
            raise ValueError("hosting stages is the real-time grouping (--clock realtime)")
        from services.stages import HOSTABLE

        unknown = set(sim_cfg.host) - set(HOSTABLE)
        if unknown or sim_cfg.host != ("controller",):
            raise ValueError(f"cannot host {sorted(sim_cfg.host)}: this driver hosts "
                             f"['controller'] (known stages: {sorted(HOSTABLE)})")
        return HOSTABLE["controller"](sim_cfg.scenario, mode=sim_cfg.hosted_mode,
                                      setpoint_max_age_s=sim_cfg.setpoint_max_age_s)

    # ---- inputs (Zenoh threads) ----------------------------------------------------
    def _on_command(self, msg: TorqueCommand) -> None:
        with self._cond:
            # ordered by the state they answer (our own counter), never by the sender's seq:
            # a restarted controller's seq starts again at 0
            if msg.answers_state_seq > self._published_k:
                # answers a state we never published: not a real answer (would otherwise
                # lock every honest command out as "older")
                self.count("commands_future")
                return
            if msg.answers_state_seq < self._last_answer:
                self.count("commands_out_of_order")
                return
            if msg.answers_state_seq == self._last_answer:
                self.count("commands_duplicate")  # a replayed answer: already have it
                return
            self._last_answer = msg.answers_state_seq
            self._cmd = msg
            self._cmd_new = True
            self._cond.notify_all()
        self.count("commands_received")

    def _poll_commands(self) -> None:
        """Real time, polled: the commands queued since the last tick, through the same edge
        check and ordering as the callback path."""
        assert self._inbox is not None
        for msg in self._inbox.drain():
            if not isinstance(msg, TorqueCommand):  # the key decides the type; never happens
                continue
            why = check_torque(msg)
            if why is not None:
                self.reject(self._k_cmd, msg, why)
            else:
                self._on_command(msg)

    def _on_stats(self, key: str, msg: Message) -> None:
        if isinstance(msg, NodeStats):
            with self._cond:
                self._present.add(msg.service)
                self._cond.notify_all()

    def wait_for_services(self) -> bool:
        """Block until every service of `wait_for` has published NodeStats (it is up and
        subscribed), so a late starter misses no step. False when stopped first."""
        want = set(self.sim_cfg.wait_for)
        last_log = time.monotonic()
        with self._cond:
            while not want <= self._present:
                if self.stop_event.is_set():
                    return False
                if time.monotonic() - last_log > 5.0:
                    last_log = time.monotonic()
                    log.info("waiting for %s before the first step",
                             ", ".join(sorted(want - self._present)))
                self._cond.wait(0.1)
        if want:
            log.info("%s up: starting", ", ".join(sorted(want)))
        return True

    def _on_mode(self, msg: ControllerMode) -> None:
        if msg.enabled:
            with self._cond:
                self._re_enable = True
                self._cond.notify_all()
            self.count("re_enable_requests")

    # ---- outputs -------------------------------------------------------------------
    def _send(self, key: str, msg: Message) -> None:
        """Publish now (lock-step), or through the publisher thread (real time)."""
        if self._pub is not None:
            self._pub.put(key, msg, flush=False)  # the loop flushes once per period
        else:
            self.bus.publish(key, msg)

    def _publish_state(self, state: JointStateSample, wrench: WrenchSample, status: str) -> None:
        with self._cond:
            self._published_k = max(self._published_k, state.seq)
        self._send(
            self._k_wrench,
            Wrench(
                seq=self.next_seq(self._k_wrench),
                stamp=wrench.t,
                force=floats(wrench.wrench[:3]),
                torque=floats(wrench.wrench[3:]),
                state_seq=wrench.state_seq,
            ),
        )
        self._send(
            self._k_state_seq,
            JointState(
                seq=state.seq,
                stamp=state.t,
                q=floats(state.q),
                dq=floats(state.dq),
                tau_measured=floats(state.tau_measured),
                status=status,  # type: ignore[arg-type]
                sim_step=state.seq,
            ),
        )

    def _publish_truth(self) -> None:
        gt = self.sim.ground_truth()
        self._send(
            self._k_truth,
            SimGroundTruth(
                seq=self.next_seq(self._k_truth),
                stamp=gt.t,
                tcp_pose=pose_msg(gt.T_base_tcp),
                fixture_q={k: float(v) for k, v in gt.fixture_q.items()},
                realised_pitch=gt.pitch_realised,
                state_seq=gt.state_seq,
            ),
        )

    def publish_event(self, rec: SafetyEventRecord) -> None:
        """A core safety event -> SafetyEvent on events/safety, kept in the outbox (it is
        re-published if the router link was down, screwrail/runtime/event_outbox.py)."""
        self.count(f"events.{rec.kind.value}")
        log.warning("safety event at step %d: %s: %s", rec.sim_step, rec.kind.value, rec.detail)
        with self._event_lock:
            msg = SafetyEvent(
                seq=self.next_seq(self._k_event),
                stamp=rec.t,
                kind=rec.kind.value,  # type: ignore[arg-type]
                source=SERVICE,
                detail=rec.detail[:1024],
                values={k: float(v) for k, v in rec.values.items()},
            )
            self.bus.publish(self._k_event, msg)
            self._outbox.record(msg, time.monotonic())

    def watch_router_link(self) -> None:
        """Poll the router link (Zenoh session info) every ``outbox.poll_s`` until stopped;
        re-publish the outbox's events when it comes back. No-op on a bus without a Zenoh
        session (InMemoryBus: no router to lose)."""
        session = getattr(self.bus, "session", None)
        if session is None:
            return
        watch_router_link(session, self._outbox, lambda m: self.bus.publish(self._k_event, m),
                          self.stop_event, self._event_lock, time.monotonic,
                          lambda n: self.count("events_republished", n))

    def start_link_watch(self) -> None:
        threading.Thread(target=self.watch_router_link, name="router-link",
                         daemon=True).start()

    def _drain_core_events(self) -> None:
        for rec in self.sim.drain_events():
            self.publish_event(rec)

    def _status(self, core_status: str) -> str:
        """The status word of a published state: ``fault`` while faulted; before the first
        applied command the robot is held at start-up (``safe_hold``, not ``ok``)."""
        if self.fault:
            return "fault"
        if not self._commanded and core_status == "ok":
            return "safe_hold"
        return core_status

    def _step(self, tau: object, hold: bool) -> None:
        self._state, self._wrench = self.sim.step(None if hold else vec(tau), hold=hold)  # type: ignore[arg-type]
        if not hold:
            self._commanded = True
        self._drain_core_events()
        if self.sim_cfg.truth_every and self._state.seq % self.sim_cfg.truth_every == 0:
            self._publish_truth()
        self.count("steps")

    def _take_re_enable(self) -> bool:
        with self._cond:
            r, self._re_enable = self._re_enable, False
        return r

    def _handle_re_enable(self, wd: Watchdog) -> None:
        if not self._take_re_enable():
            return
        if self.sim.protective_stop_latched:
            if not self.sim.re_enable():
                self.count("re_enable_refused")
                log.warning("re-enable refused: the wrench is still above the protective "
                            "limits")
            self._drain_core_events()
        if wd.state is WatchdogState.TRIPPED:
            rec = wd.re_enable(self.sim.sim_step, self.sim.t)
            if rec is None:
                self.count("re_enable_refused")
                log.warning("re-enable refused: fresh commands are not flowing yet")
            else:
                self.fault = False
                self.publish_event(rec)

    def _done(self) -> bool:
        m = self.sim_cfg.max_steps
        return self.stop_event.is_set() or (m > 0 and self.sim.sim_step >= m)

    # ---- lock-step -----------------------------------------------------------------
    def run_lockstep(self) -> None:
        """Paced lock-step loop (see module docstring)."""
        started = False
        next_deadline = time.perf_counter()
        while not self._done():
            k = self._state.seq
            self._publish_state(self._state, self._wrench, self._status(self._state.status.value))
            if self.fault:
                next_deadline = self._fault_step(next_deadline)
                continue
            cmd = self._wait_answer(k, started)
            if cmd is None:
                if self.stop_event.is_set():
                    break
                self._enter_fault(k)
                next_deadline = time.perf_counter()  # the fault's own clock starts now
                continue
            started = True
            # the answer to the current state is in (commands flow): a re-enable request
            # may release a latched protective stop before this step applies the command
            self._handle_re_enable(self._fault_watchdog)
            if self.sim_cfg.pace:
                next_deadline = _sleep_until(next_deadline + self.dt)
            self._step(cmd.tau, hold=False)
        self._publish_final()

    def _wait_answer(self, k: int, started: bool) -> TorqueCommand | None:
        """The command answering state k; None after the fault limit (or when stopping)."""
        t_start = time.monotonic()
        last_pub = t_start
        with self._cond:
            while True:
                cmd = self._cmd
                if cmd is not None and self._cmd_new and cmd.answers_state_seq == k:
                    self._cmd_new = False
                    return cmd
                if cmd is not None and self._cmd_new and cmd.answers_state_seq != k:
                    self._cmd_new = False
                    self.count("stale_commands")  # answers an older state: never applied
                now = time.monotonic()
                if self.stop_event.is_set():
                    return None
                if started and now - t_start > self.sim_cfg.fault_after_s:
                    return None
                if now - last_pub >= REPUBLISH_EVERY_S:
                    last_pub = now
                    self.count("state_republished")
                    self._cond.release()
                    try:
                        self._publish_state(self._state, self._wrench,
                                            self._status(self._state.status.value))
                    finally:
                        self._cond.acquire()
                self._cond.wait(timeout=0.02)

    def _enter_fault(self, k: int) -> None:
        self.fault = True
        wd = self._fault_watchdog
        wd.state = WatchdogState.TRIPPED
        wd.trips += 1
        wd.commands_since_trip = 0
        wd.steps_since_command = wd.limit_steps
        self.publish_event(
            SafetyEventRecord(
                self.sim.t,
                k,
                EventKind.FAULT,
                f"no torque command answering state {k} for {self.sim_cfg.fault_after_s} s: "
                "peer silent, safe hold until fresh commands and a re-enable",
                {"silent_s": self.sim_cfg.fault_after_s},
            )
        )

    def _fault_step(self, next_deadline: float) -> float:
        """One safe-hold step of a faulted lock-step run, on the simulator's own 1 kHz clock."""
        wd = self._fault_watchdog
        next_deadline = self._own_clock(next_deadline + self.dt)
        with self._cond:
            cmd, new = self._cmd, self._cmd_new
            self._cmd_new = False
        fresh = False
        if cmd is not None and new:
            fresh = cmd.answers_state_seq >= self._state.seq - wd.limit_steps
            if fresh:
                wd.fresh_command()
            else:
                self.count("stale_commands")
        self._handle_re_enable(wd)
        if not self.fault:
            return next_deadline
        if not fresh:
            self.count("missing_commands")
        self._step(None, hold=True)
        wd.tick(self._state.seq, self._state.t)
        return next_deadline

    def _own_clock(self, deadline: float) -> float:
        """Sleep until `deadline` (perf_counter) of the own 1 kHz clock; a late tick counts
        as an overrun, one more than RESYNC_AFTER_S late re-bases the schedule (resync)."""
        now = time.perf_counter()
        if deadline > now:
            time.sleep(deadline - now)
            return deadline
        self.count("overruns")
        if now - deadline > RESYNC_AFTER_S:
            self.count("resyncs")
            return now
        return deadline

    # ---- real time -----------------------------------------------------------------
    def _start_realtime(self) -> None:
        gc.collect()
        gc.freeze()  # start-up's objects (MuJoCo, pydantic, numpy) leave the collector's scans
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        if hasattr(self.bus, "drop_when_congested"):
            self.bus.drop_when_congested = True  # the loop's streams: newest wins, never block
        self._pub = QueuedPublisher(self.bus, name="rt-publisher")
        self.rt_scheduling = apply_scheduling(self.sim_cfg.rt_clock)
        if os.sched_getscheduler(0) == os.SCHED_FIFO and "FIFO" not in self.rt_scheduling:
            # the process was started at SCHED_FIFO (SCREWRAIL_RT_PRIORITY, the motion path)
            self.rt_scheduling = f"SCHED_FIFO {os.sched_getparam(0).sched_priority} (process)"
        log.info("real-time loop: %s, spin %.0f us, plant clock %s, %s", self.rt_scheduling,
                 self.sim_cfg.rt_clock.spin_s * 1e6, self.sim_cfg.plant_clock,
                 "hosting " + ",".join(self.sim_cfg.host) if self._hosted is not None
                 else "commands " + ("polled" if self._inbox is not None else "by callback"))

    def _catch_up(self, wd: Watchdog) -> None:
        """Wall-clock plant: the periods a stall skipped are stepped with the held torque
        (a robot moves on while its controller is late), each a missed cycle."""
        if self.sim_cfg.plant_clock != "wall":
            return
        n = self._rt_clock.skipped_periods
        if n > MAX_CATCH_UP:
            self.count("catch_up_dropped", n - MAX_CATCH_UP)
            self.count("missed_cycles", n - MAX_CATCH_UP)
            self._periods += n - MAX_CATCH_UP
            n = MAX_CATCH_UP
        for _ in range(n):
            self._periods += 1
            self.count("missed_cycles")
            self.count("catch_up_steps")
            hold = wd.hold or self._held_tau is None
            self._step(None if hold else self._held_tau, hold=hold)
            rec = wd.tick(self._state.seq, self._state.t)
            if rec is not None:
                self.publish_event(rec)
        if n:
            # stepping the stall's periods took time too: the plant lets that slip (counted)
            # rather than count it as the next stall, which would feed the next catch-up
            self.count("catch_up_slip_us", self._rt_clock.rebase() // 1000)

    def _apply_period(self, wd: Watchdog, tau: np.ndarray | None, fresh: bool) -> None:
        """One period's step: the fresh torque, else the held one (zero-order hold), else
        safe hold; counts missed cycles and on-time torques, ticks the watchdog."""
        self._periods += 1
        if fresh:
            wd.fresh_command()
        elif wd.state is not WatchdogState.WAITING:
            self.count("missing_commands")  # a tick without a fresh command
            self.count("missed_cycles")
        self._handle_re_enable(wd)
        if tau is not None:
            self._held_tau = tau
        hold = wd.hold or self._held_tau is None
        if fresh and not hold:
            late_ns = self._rt_clock.now_ns() - self._rt_clock.deadline_ns
            self._on_time += late_ns <= ON_TIME_S * 1e9
        self._step(None if hold else self._held_tau, hold=hold)
        rec = wd.tick(self._state.seq, self._state.t)
        if rec is not None:
            self.publish_event(rec)

    def run_realtime(self) -> None:
        """Own 1 kHz clock, zero-order hold, watchdog on own steps (module docstring)."""
        wd = self._rt_watchdog
        clock = self._rt_clock
        self._start_realtime()
        clock.start()
        while not self._done():
            self._publish_state(self._state, self._wrench, self._status(self._state.status.value))
            self._pub.flush()  # type: ignore[union-attr]
            clock.wait()  # counts overruns (missed deadlines) and resyncs
            self._catch_up(wd)
            if self._inbox is not None:
                self._poll_commands()
            with self._cond:
                cmd, new = self._cmd, self._cmd_new
                self._cmd_new = False
            k = self._state.seq
            fresh = False
            if cmd is not None and new:
                fresh = cmd.answers_state_seq >= k - wd.limit_steps
                if not fresh:
                    self.count("stale_commands")
            self._apply_period(wd, None if cmd is None else vec(cmd.tau), fresh)
        self._publish_final()

    def run_hosted(self) -> None:
        """Real time with the controller's stage in this loop: each period measures the
        state, drains the stage's remote inputs, calls the stage and applies its torque in
        the same period (no process boundary); outputs go to the publisher thread."""
        wd = self._rt_watchdog
        clock = self._rt_clock
        stage = self._hosted
        assert stage is not None
        inboxes = [(PolledInbox(self.bus, self.key(cls)), check)
                   for cls, check in stage.remote_inputs.items()]  # type: ignore[attr-defined]
        self._start_realtime()
        clock.start()
        while not self._done():
            clock.wait()
            self._catch_up(wd)
            now = time.monotonic()
            st, w = self._state, self._wrench
            status = self._status(st.status.value)
            with self._hosted_lock:
                tau, out = stage.control(  # type: ignore[attr-defined]
                    st.seq, st.t, st.q, st.dq, w.wrench, status, now)
            self._apply_period(wd, tau, tau is not None)  # the torque first, then the rest
            observed = st.seq % self.sim_cfg.observe_every == 0
            if observed:
                self._publish_state(st, w, status)
            # the torque is applied here; observers get it with the observed states
            self._send_all([m for m in out if observed or not isinstance(m, TorqueCommand)])
            with self._hosted_lock:  # inputs for the next period (setpoints come at 50 Hz)
                for inbox, check in inboxes:
                    for msg in inbox.drain():
                        why = check(msg) if check is not None else None
                        if why is not None:
                            self.reject(inbox.key, msg, why)
                            continue
                        self._send_all(stage.handle(msg, now))  # type: ignore[attr-defined]
            self._pub.flush()  # type: ignore[union-attr]
        self._publish_final()

    def _send_all(self, out: list[Message]) -> None:
        for m in out:
            self._send(self.key(type(m)), m)

    def run(self) -> None:
        self.start_stats()
        self.start_link_watch()
        if not self.wait_for_services():
            return
        if self._hosted is not None:
            self.run_hosted()
        elif self.cfg.clock == "realtime":
            self.run_realtime()
        else:
            self.run_lockstep()
        m = self.sim_cfg.max_steps
        if m > 0 and self.sim.sim_step >= m:
            self.count(END_COUNTER)  # these NodeStats end the stack (stack_end)
            self.publish_stats()
            self.stop_event.wait(END_LINGER_S)  # up, not stepping, until the summary is out

    def counters(self) -> dict[str, int]:
        """Node, bus and core counters, with the contract's names (`CONTRACT_COUNTERS`)
        present from the first NodeStats on."""
        out = super().counters()
        c = self.sim.counters
        n = self.counter
        # the bus counts rejections per reason, not per key: this bus also decodes
        # controller/mode and stats/*, whose (rare, hostile) rejections are included
        bus_rejected = sum(self.bus.stats.rejected().values())
        out.update(
            {
                "steps": c.steps,
                "torque_clipped_steps": c.torque_clipped_steps,
                "safe_hold_steps": c.safe_hold_steps,
                "protective_stops": c.protective_stops,
                "rejected_commands": bus_rejected + n("rejected.out_of_range")
                + n("commands_future") + c.rejected_commands,
                "late_commands": n("commands_duplicate") + n("commands_out_of_order")
                + n("stale_commands"),
                "missing_commands": n("missing_commands"),
                "overruns": n("overruns") + self._rt_clock.misses,
                "resyncs": n("resyncs") + self._rt_clock.resyncs,
                "sim.steps": c.steps,
                "sim.torque_clipped_steps": c.torque_clipped_steps,
                "sim.safe_hold_steps": c.safe_hold_steps,
                "sim.protective_stops": c.protective_stops,
                "sim.rejected_commands": c.rejected_commands,
                "sim_step": self.sim.sim_step,
                "watchdog_trips": self._rt_watchdog.trips,
                "lockstep_faults": self._fault_watchdog.trips,
                "router_reconnects": self._outbox.reconnects,
            }
        )
        if self.cfg.clock == "realtime":
            out["missed_cycles"] = n("missed_cycles")
            out["rt.periods"] = self._periods
            out["rt.on_time"] = self._on_time
            out["rt.longest_stall_us"] = self._rt_clock.longest_stall_ns // 1000
            out["rt.recent_longest_stall_us"] = self._recent_stall_us
            if self._pub is not None:
                out.update(self._pub.counters("rt.publisher"))
            out["rt.ticks"] = self._rt_clock.ticks
            out["rt.fifo"] = int(self.rt_scheduling.startswith("SCHED_FIFO"))
            out.update(self._rt_clock.counters())
        return out

    def publish_stats(self) -> None:
        """This node's NodeStats, and those of the stage it hosts under that stage's service
        name (observers and the stack's end rule see the same services in every grouping)."""
        self._recent_stall_us = self._rt_clock.take_recent_stall_ns() // 1000
        super().publish_stats()
        stage = self._hosted
        if stage is None:
            return
        from services.controller.stage import age_counters

        with self._hosted_lock:
            counters = stage.all_counters()  # type: ignore[attr-defined]
            ages = list(stage.setpoint_ages)  # type: ignore[attr-defined]
        counters.update(age_counters(ages))
        counters["hosted_by_simulator"] = 1
        service = stage.service  # type: ignore[attr-defined]
        key = self.key(NodeStats, service)
        self.bus.publish(key, NodeStats(seq=self.next_seq(key), stamp=time.monotonic(),
                                        service=service, counters=counters))

    def _publish_final(self) -> None:
        """The state after the last step (observers see where the run ended)."""
        if self._pub is not None:
            self._pub.close()  # what the loop queued goes out first
            self._pub = None
        self._publish_state(self._state, self._wrench, self._status(self._state.status.value))
        self.log_summary()

    def log_summary(self) -> None:
        log.info("simulator stopped at step %d: %s", self.sim.sim_step, self.counters())


def _sleep_until(deadline: float) -> float:
    """Sleep until `deadline` (perf_counter); if already late by > RESYNC_AFTER_S, re-base."""
    now = time.perf_counter()
    if deadline > now:
        time.sleep(deadline - now)
        return deadline
    return now if now - deadline > RESYNC_AFTER_S else deadline


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO"))
    parser.add_argument("--seed", type=int, default=env_int("SCREWRAIL_SEED"))
    parser.add_argument(
        "--fault-after",
        type=float,
        default=1.0,
        help="lock-step: a peer silent this long [s] is a fault",
    )
    parser.add_argument(
        "--watchdog-steps",
        type=int,
        default=20,
        help="realtime: own steps without a fresh command before safe hold",
    )
    parser.add_argument(
        "--truth-every",
        type=int,
        default=10,
        help="publish sim/ground_truth every N steps (0 = never)",
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=env_int("SIM_MAX_STEPS"),
        help="stop (exit 0) after this many steps; 0 = run until stopped; -1 (default) = "
        "at the scenario's end (its end_s; none: run until stopped)",
    )
    parser.add_argument(
        "--no-pace",
        dest="pace",
        action="store_false",
        help="lock-step as fast as possible (no 1 kHz wall-clock pacing)",
    )
    parser.add_argument("--attached", choices=("scene", "yes", "no"), default="scene")
    parser.add_argument("--rt-priority", type=int, default=env_int("SIM_RT_PRIORITY"),
                        help="realtime: SCHED_FIFO priority 1..99 of every thread; 0 = normal "
                        "scheduling; falls back to normal when not permitted (env "
                        "SIM_RT_PRIORITY)")
    parser.add_argument("--rt-nice", type=int, default=env_int("SIM_RT_NICE"),
                        help="realtime, without --rt-priority: nice value of every thread "
                        "(e.g. -10; unchanged when not permitted) (env SIM_RT_NICE)")
    parser.add_argument("--rt-spin-us", type=float, default=env_float("SIM_RT_SPIN_US"),
                        help="realtime: sleep to the deadline minus this [us], then busy-wait "
                        "(env SIM_RT_SPIN_US)")
    parser.add_argument("--rt-commands", choices=("poll", "callback"),
                        default=env("SIM_RT_COMMANDS"),
                        help="realtime: read torque commands by polling in the loop thread "
                        "(default) or in a Zenoh callback (env SIM_RT_COMMANDS)")
    parser.add_argument("--plant-clock", choices=("wall", "ticks"),
                        default=env("SIM_PLANT_CLOCK"),
                        help="realtime: 'wall' steps the periods a stall skipped with the held "
                        "torque, as a robot moves on (default); 'ticks' pauses the physics "
                        "during a stall (a simulator-only rule) (env SIM_PLANT_CLOCK)")
    parser.add_argument("--host", default=env("SIM_HOST"),
                        help="realtime: comma-separated stages run inside this loop, e.g. "
                        "'controller' (the co-located grouping); empty: torque commands come "
                        "over the bus (env SIM_HOST)")
    parser.add_argument("--mode", default=env("SCREWRAIL_MODE") or None,
                        help="with --host controller: its configuration (default: the "
                        "scenario's) (env SCREWRAIL_MODE)")
    parser.add_argument("--setpoint-max-age", type=float, default=0.2,
                        help="with --host controller: a setpoint older than this [s] is stale")
    parser.add_argument("--observe-every", type=int, default=budgets.IDENTIFIER_SAMPLE_EVERY,
                        help="with --host controller: publish the joint state and wrench of "
                        "every Nth state (default 10: 100 Hz; the identifier samples these)")
    parser.add_argument("--wait-for", default=env("SIM_WAIT_FOR"),
                        help="comma-separated services that must be up (NodeStats seen) before "
                        "the first step (env SIM_WAIT_FOR)")


def sim_node_config(args: argparse.Namespace) -> SimNodeConfig:
    return SimNodeConfig(
        scenario=args.scenario,
        seed=args.seed,
        fault_after_s=args.fault_after,
        watchdog_steps=args.watchdog_steps,
        truth_every=args.truth_every,
        max_steps=(args.max_steps if args.max_steps >= 0
                   else get_scenario(args.scenario).end_steps()),
        pace=args.pace,
        attached=None if args.attached == "scene" else args.attached == "yes",
        wait_for=tuple(s.strip() for s in args.wait_for.split(",") if s.strip()),
        rt_clock=ClockSettings(spin_s=args.rt_spin_us * 1e-6, resync_after_s=RESYNC_AFTER_S,
                               rt_priority=args.rt_priority, nice=args.rt_nice),
        poll_commands=args.rt_commands == "poll",
        plant_clock=args.plant_clock,
        host=tuple(x.strip() for x in args.host.split(",") if x.strip()),
        hosted_mode=args.mode,
        setpoint_max_age_s=args.setpoint_max_age,
        observe_every=max(1, args.observe_every),
    )


def run(args: argparse.Namespace) -> int:
    sim_cfg = sim_node_config(args)
    return serve(node_config(SERVICE, args), lambda c, b: SimulatorNode(c, b, sim_cfg))
