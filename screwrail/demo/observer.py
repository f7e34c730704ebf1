"""What the demo's orchestrator sees of one stack run: a Zenoh client on every key.

Collects the estimate, the contact wrench (peaks), safety events, NodeStats (last counters
per service), the door angle (sim ground truth) and two latencies measured at this observer
(its own monotonic clock): state -> torque command (JointState k received -> TorqueCommand
answering k received) and the period between new states. Everything it receives also goes
to the telemetry core (services/telemetry) on one Rerun stream, with the extra timeline
``demo_time`` = phase offset + simulated time, so the phases follow each other.

It is also the supervisor of the run: after a protective stop, fault or watchdog trip it
requests a re-enable (`screwrail.runtime.enable.request_enable`, requested_by=supervisor)
`re_enable_after` s of simulated time later, and again every 0.5 s until re-enabled
(`maybe_re_enable`, polled by the orchestrator).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from schemas import (
    ConstraintEstimate,
    JointState,
    Message,
    NodeStats,
    SafetyEvent,
    SimGroundTruth,
    TcpState,
    TorqueCommand,
    Wrench,
    all_keys_for,
)
from screwrail.bus import Bus
from screwrail.runtime.enable import request_enable
from services.telemetry.core import Telemetry

log = logging.getLogger(__name__)

NEEDS_RE_ENABLE = ("protective_stop", "fault", "watchdog_trip")
RE_ENABLE_RETRY_S = 0.5
TICK_EVERY = 20  # lock-step operator tick [steps] (compose SCREWRAIL_TICK_EVERY)
TELEMETRY_EVERY = 10  # 1 kHz streams -> 100 Hz into the recording


@dataclass(frozen=True)
class EventRecord:
    kind: str
    source: str
    stamp: float
    detail: str


@dataclass
class PhaseData:
    """Everything collected during one phase (filled from Zenoh callback threads)."""

    name: str
    force_peak: float = 0.0
    moment_peak: float = 0.0
    wrench_samples: int = 0
    force_sq_sum: float = 0.0
    events: list[EventRecord] = field(default_factory=list)
    estimates: list[ConstraintEstimate] = field(default_factory=list)
    stats: dict[str, dict[str, int]] = field(default_factory=dict)
    state_to_torque_ms: list[float] = field(default_factory=list)  # controller only
    tick_state_to_torque_ms: list[float] = field(default_factory=list)  # + the 50 Hz chain
    state_period_ms: list[float] = field(default_factory=list)
    last_state_seq: int = -1
    last_stamp: float = 0.0
    first_state_wall: float | None = None
    last_state_wall: float | None = None
    door_angle: float | None = None
    statuses: dict[str, int] = field(default_factory=dict)
    re_enable_requests: int = 0

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)


class Observer:
    """Bus subscriber for one phase; see the module docstring."""

    def __init__(self, bus: Bus, robot: str, phase: PhaseData, telemetry: Telemetry | None,
                 tel_lock: threading.Lock, time_offset: float, mode: str,
                 re_enable_after: float = 2.0) -> None:
        self.bus = bus
        self.robot = robot
        self.phase = phase
        self.telemetry = telemetry
        self.tel_lock = tel_lock
        self.time_offset = time_offset
        self.mode = mode
        self.re_enable_after = re_enable_after
        self._lock = threading.Lock()
        self._state_rx: dict[int, float] = {}
        self._enable_at: float | None = None
        self._enable_seq = 0
        self.stats_seen = threading.Condition(self._lock)
        bus.subscribe(all_keys_for(robot), self.on_message)

    # ---- the callback --------------------------------------------------------------
    def on_message(self, key: str, msg: Message) -> None:
        now = time.monotonic()
        with self._lock:
            self._collect(msg, now)
        if self.telemetry is not None and _keep_for_telemetry(msg):
            stamp = self.phase.last_stamp if isinstance(msg, NodeStats) else msg.stamp
            with self.tel_lock:
                self.telemetry.stream.set_time("demo_time", duration=self.time_offset + stamp)
                self.telemetry.handle(key, msg, now)

    def _collect(self, msg: Message, now: float) -> None:
        ph = self.phase
        if isinstance(msg, JointState):
            if msg.seq > ph.last_state_seq:
                if ph.last_state_wall is not None and msg.seq == ph.last_state_seq + 1:
                    ph.state_period_ms.append((now - ph.last_state_wall) * 1e3)
                if ph.first_state_wall is None:
                    ph.first_state_wall = now
                ph.last_state_wall = now
                ph.last_state_seq, ph.last_stamp = msg.seq, msg.stamp
                self._state_rx[msg.seq] = now
                if len(self._state_rx) > 256:
                    for k in sorted(self._state_rx)[:128]:
                        del self._state_rx[k]
                ph.statuses[msg.status] = ph.statuses.get(msg.status, 0) + 1
        elif isinstance(msg, TorqueCommand):
            t0 = self._state_rx.pop(msg.answers_state_seq, None)
            k = msg.answers_state_seq
            if t0 is not None and k > 0:  # state 0 waits for the operator to connect
                ms = (now - t0) * 1e3
                (ph.tick_state_to_torque_ms if k % TICK_EVERY == 0
                 else ph.state_to_torque_ms).append(ms)
        elif isinstance(msg, Wrench):
            f = float(np.linalg.norm(msg.force))
            n = float(np.linalg.norm(msg.torque))
            ph.force_peak, ph.moment_peak = max(ph.force_peak, f), max(ph.moment_peak, n)
            ph.wrench_samples += 1
            ph.force_sq_sum += f * f
        elif isinstance(msg, SafetyEvent):
            ph.events.append(EventRecord(msg.kind, msg.source, msg.stamp, msg.detail))
            log.info("[%s] t = %.3f s: %s from %s: %s", ph.name, msg.stamp, msg.kind,
                     msg.source, msg.detail)
            if msg.kind in NEEDS_RE_ENABLE:
                self._enable_at = msg.stamp + self.re_enable_after
            elif msg.kind == "re_enabled":
                self._enable_at = None
        elif isinstance(msg, ConstraintEstimate):
            ph.estimates.append(msg)
        elif isinstance(msg, NodeStats):
            ph.stats[msg.service] = dict(msg.counters)
            self.stats_seen.notify_all()
        elif isinstance(msg, SimGroundTruth):
            ph.door_angle = msg.fixture_q.get("fx_hinge", ph.door_angle)

    def maybe_re_enable(self) -> None:
        """Publish a due re-enable request. Called from the orchestrator's thread, never from
        a Zenoh callback (publishing from one can block the session's delivery)."""
        with self._lock:
            t = self.phase.last_stamp
            due = self._enable_at is not None and t >= self._enable_at
            if due:
                self._enable_at = t + RE_ENABLE_RETRY_S
                seq = self._enable_seq
                self._enable_seq += 1
                self.phase.re_enable_requests += 1
        if due:
            log.info("[%s] t = %.3f s: supervisor re-enable request", self.phase.name, t)
            request_enable(self.bus, self.robot, self.mode, seq, stamp=t)

    # ---- waiting -------------------------------------------------------------------
    def wait_for_services(self, services: tuple[str, ...], timeout: float) -> bool:
        """Until each service has published NodeStats (it is up and on the bus)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while not all(s in self.phase.stats for s in services):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.stats_seen.wait(min(left, 0.5))
        return True

    def wait_for_counter(self, service: str, counter: str, at_least: int, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        with self._lock:
            while self.phase.stats.get(service, {}).get(counter, 0) < at_least:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.stats_seen.wait(min(left, 0.5))
        return True


def _keep_for_telemetry(msg: Message) -> bool:
    """Every TELEMETRY_EVERY-th state of the 1 kHz streams (the telemetry core decimates
    further; the peaks and latencies above use every message)."""
    if isinstance(msg, JointState):
        return msg.seq % TELEMETRY_EVERY == 0
    if isinstance(msg, Wrench):
        return msg.state_seq % TELEMETRY_EVERY == 0
    if isinstance(msg, (TcpState, TorqueCommand)):
        return msg.answers_state_seq % TELEMETRY_EVERY == 0
    return True


def log_phase(telemetry: Telemetry | None, tel_lock: threading.Lock, name: str,
              time_offset: float, text: str) -> None:
    """A phase label in the recording (demo/phase), at the phase's start on demo_time."""
    if telemetry is None:
        return
    with tel_lock:
        telemetry.stream.set_time("demo_time", duration=time_offset)
        telemetry.stream.log("demo/phase", rr.TextLog(f"{name}: {text}"))
