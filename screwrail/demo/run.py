"""The demo: identify the attached door once, then one careless stream under C3 and C4.

Phases, each a fresh `screwrail up` stack (paced lock-step by default), the orchestrator a
Zenoh client of its router and the operator-protocol client of its bridge (the stack runs
``--without emulated_operator``; the orchestrator runs the same emulated-operator core
through the runtime's lock-step adapter, so it can record and replay the stream):

1. identify (scenario demo_identify, controller IDENT = modified admittance, eq. 24 gains):
   the careful operator presses identify, opens the door, presses identify; the haptic
   warning makes it pause; the identifier node fits online and publishes the estimate.
2. C4 (scenario demo_careless, a new stack: the scene reset): the identifier node publishes
   the stored estimate (``--publish-estimate out/identified_estimate.json``) and reports
   itself up only once the reshaper and controller count it (so the simulator, which waits
   for it, starts with the constraint in force); then the careless operator (constrain
   pressed) runs and its device frames are recorded.
3. C3 (a new stack): the recorded frames are replayed tick by tick. C3 runs without a
   constraint: its law has no projection, and with an estimate in force the reshaper would
   project C3's commands as well (the constrain press is in the stream).
After a protective stop / fault / watchdog trip the orchestrator (supervisor role) requests a
re-enable 2 s of simulated time later.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import se3
from experiments.scenes import GroundTruth, ground_truth, start_pose
from schemas import ConstraintEstimate, encode
from screwrail.demo.observer import Observer, PhaseData, log_phase
from screwrail.demo.operator import RecordingClient, ReplayClient, serve_in_thread
from screwrail.demo.realtime import RealtimeRecording, RealtimeReplay
from screwrail.demo.stack import Stack, StackError
from screwrail.runtime.emulated_operator import start_anchor
from screwrail.runtime.scenarios import get_scenario
from services.operator_bridge.emulated_operator import EmulatedOperator
from services.operator_bridge.protocol import DeviceFrame
from services.simulator.mismatch import DEFAULT as DEFAULT_MISMATCH
from services.telemetry.core import Telemetry
from services.telemetry.sinks import open_recording

log = logging.getLogger(__name__)

ROBOT = "indy7"
IDENTIFY_SCENARIO = "demo_identify"
CARELESS_SCENARIO = "demo_careless"
TAIL_S = 0.5  # [s] simulated, after the operator finished / the estimate arrived
RE_ENABLE_AFTER_S = 2.0  # [s] simulated, as the experiments' operator
STARTUP_TIMEOUT_S = 300.0  # [s] wall: the shared machines are slow to start 6 processes
PHASE_WALL_LIMIT_S = 900.0
CORE_SERVICES = ("simulator", "controller", "reshaper", "operator_bridge")
ESTIMATE_FILE = "identified_estimate.json"  # the identify phase's estimate (wire JSON)


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    clock: str = "lockstep"
    seed: int = 0
    quick: bool = False

    @property
    def travel(self) -> float:
        """Door opening [rad] of both tasks."""
        return math.radians(30.0 if self.quick else 40.0)

    def identify_duration(self) -> float:
        return 2.0 if self.quick else get_scenario(IDENTIFY_SCENARIO).make_task().duration  # type: ignore[union-attr]

    def careless_duration(self) -> float:
        return 1.5 if self.quick else get_scenario(CARELESS_SCENARIO).make_task().duration  # type: ignore[union-attr]


@dataclass
class PhaseResult:
    data: PhaseData
    wall_s: float
    restarts: dict[str, int]
    gave_up: tuple[str, ...]
    operator_haptics: int = 0
    operator_haptic_stops: int = 0


class _OperatorHandle(Protocol):
    def start(self) -> None: ...
    def stop(self) -> None: ...
    def finished(self) -> bool: ...
    def frames(self) -> dict[int, DeviceFrame]: ...
    def haptics(self) -> tuple[int, int]: ...


class _LockstepOperator:
    def __init__(self, client: RecordingClient | ReplayClient,
                 operator: EmulatedOperator | None) -> None:
        self.client, self.operator = client, operator
        self._stop = threading.Event()

    def start(self) -> None:
        serve_in_thread(self.client, self._stop)

    def stop(self) -> None:
        self._stop.set()

    def finished(self) -> bool:
        return self.operator is not None and self.operator.finished

    def frames(self) -> dict[int, DeviceFrame]:
        return dict(getattr(self.client, "frames", {}))

    def haptics(self) -> tuple[int, int]:
        if self.operator is None:
            return self.client.stats.haptics, 0
        return self.operator.haptics_received, self.operator.haptic_stops


class _RealtimeOperator:
    def __init__(self, rec: RealtimeRecording | None, rep: RealtimeReplay | None) -> None:
        self.rec, self.rep = rec, rep

    def start(self) -> None:
        (self.rec or self.rep).start()  # type: ignore[union-attr]

    def stop(self) -> None:
        (self.rec or self.rep).stop()  # type: ignore[union-attr]

    def finished(self) -> bool:
        return self.rec is not None and self.rec.operator.finished

    def frames(self) -> dict[int, DeviceFrame]:
        return self.rec.frames() if self.rec is not None else {}

    def haptics(self) -> tuple[int, int]:
        if self.rec is None:
            return 0, 0
        return self.rec.operator.haptics_received, self.rec.operator.haptic_stops


def _operator(cfg: DemoConfig, scenario: str, duration: float, address: tuple[str, int],
              replay: dict[int, DeviceFrame] | None, seed: int) -> _OperatorHandle:
    anchor = start_anchor(scenario)
    if replay is not None:
        if cfg.clock == "lockstep":
            return _LockstepOperator(ReplayClient(replay, address, anchor), None)
        return _RealtimeOperator(None, RealtimeReplay(replay, address))
    sc = get_scenario(scenario)
    task = sc.make_task()
    assert task is not None
    task = replace(task, travel=cfg.travel, duration=duration)
    op = EmulatedOperator(task, sc.operator_profile(), seed=seed)
    if cfg.clock == "lockstep":
        return _LockstepOperator(RecordingClient(op, address, anchor), op)
    return _RealtimeOperator(RealtimeRecording(op, address), None)


class Demo:
    """Runs the three phases (module docstring) and keeps what they saw."""

    def __init__(self, cfg: DemoConfig) -> None:
        self.cfg = cfg
        cfg.out.mkdir(parents=True, exist_ok=True)
        scene = get_scenario(IDENTIFY_SCENARIO).get_scene()
        self.scene = scene
        self.truth: GroundTruth = ground_truth(scene, DEFAULT_MISMATCH)
        self.truth_line: se3.ConstraintLine = self.truth.line(start_pose(scene))
        self.rrd = cfg.out / "demo.rrd"
        self.telemetry = Telemetry(open_recording(record=self.rrd), reference=self.truth_line)
        self.tel_lock = threading.Lock()
        self.offset = 0.0
        self.phases: dict[str, PhaseResult] = {}
        self.estimate: ConstraintEstimate | None = None
        self.recorded: dict[int, DeviceFrame] = {}

    def close(self) -> None:
        with self.tel_lock:
            self.telemetry.close()

    # ---- one phase -----------------------------------------------------------------
    def run_phase(self, name: str, scenario: str, mode: str, text: str, *,
                  identify: bool, duration: float = 0.0,
                  replay: dict[int, DeviceFrame] | None = None,
                  publish: Path | None = None,
                  end_stamp: float | None = None) -> PhaseResult:
        cfg = self.cfg
        identifier = identify or publish is not None
        without = ("emulated_operator",) if identifier else ("emulated_operator", "identifier")
        log.info("=== phase %s: %s", name, text)
        log_phase(self.telemetry, self.tel_lock, name, self.offset, text)
        wall0 = time.monotonic()
        extra = {"identifier": ("--publish-estimate", str(publish))} if publish else {}
        stack = Stack(scenario, mode, cfg.clock, cfg.seed, without, extra)
        data = PhaseData(name)
        op: _OperatorHandle | None = None
        try:
            bus = stack.start()
            obs = Observer(bus, ROBOT, data, self.telemetry, self.tel_lock, self.offset, mode,
                           RE_ENABLE_AFTER_S)
            needed = CORE_SERVICES + (("identifier",) if identifier else ())
            if not obs.wait_for_services(needed, STARTUP_TIMEOUT_S):
                raise StackError(f"phase {name}: services not up after {STARTUP_TIMEOUT_S:.0f} s"
                                 f" (NodeStats seen from {sorted(data.stats)}, need {needed})")
            log.info("[%s] stack up after %.1f s", name, time.monotonic() - wall0)
            if publish is not None:
                self._check_estimate_in_force(obs)
            op = _operator(cfg, scenario, duration, stack.operator_address, replay,
                           cfg.seed + 101)
            op.start()
            self._wait_end(name, data, obs, op, identify, end_stamp, wall0)
        finally:
            if op is not None:
                op.stop()
            report = stack.stop()
        haptics, stops = op.haptics() if op is not None else (0, 0)
        if op is not None and replay is None and not identify:
            self.recorded = op.frames()
        res = PhaseResult(data, time.monotonic() - wall0,
                          dict(report.restarts) if report else {},
                          tuple(report.gave_up) if report else (), haptics, stops)
        self.phases[name] = res
        self.offset += data.last_stamp + 1.0
        log.info("[%s] done: %.2f s simulated, %d steps in %.1f s wall", name, data.last_stamp,
                 data.last_state_seq, res.wall_s)
        return res

    def _check_estimate_in_force(self, obs: Observer) -> None:
        """The identifier published the stored estimate (``--publish-estimate``) and reported
        itself up only once reshaper and controller counted it: check that they did."""
        if not (obs.wait_for_counter("reshaper", "constraints", 1, STARTUP_TIMEOUT_S)
                and obs.wait_for_counter("controller", "constraints", 1, STARTUP_TIMEOUT_S)):
            raise StackError("the reshaper / controller never counted the stored estimate")
        log.info("identified constraint in force (reshaper and controller have it)")

    def _wait_end(self, name: str, data: PhaseData, obs: Observer, op: _OperatorHandle,
                  identify: bool,
                  end_stamp: float | None, wall0: float) -> None:
        t_finished: float | None = None
        next_progress = time.monotonic() + 2.0
        while True:
            time.sleep(0.05)
            obs.maybe_re_enable()
            now = time.monotonic()
            t = data.last_stamp
            if now >= next_progress:
                next_progress = now + 2.0
                rate = (data.last_state_seq / (data.last_state_wall - data.first_state_wall)
                        if data.first_state_wall and data.last_state_wall
                        and data.last_state_wall > data.first_state_wall else 0.0)
                log.info("[%s] t = %5.2f s simulated, step %d, %.0f steps/s, |f| peak %.1f N, "
                         "events %d", name, t, data.last_state_seq, rate, data.force_peak,
                         len(data.events))
            if now - wall0 > PHASE_WALL_LIMIT_S:
                raise StackError(f"phase {name}: not done after {PHASE_WALL_LIMIT_S:.0f} s wall "
                                 f"(simulated t = {t:.2f} s)")
            if identify:  # the estimate's stamp is the simulator's only in lock-step
                if t_finished is None and data.estimates:
                    t_finished = t
                if t_finished is not None and t >= t_finished + TAIL_S:
                    return
                continue
            if end_stamp is not None:
                if t >= end_stamp:
                    return
                continue
            if t_finished is None and op.finished():
                t_finished = t
            if t_finished is not None and t >= t_finished + TAIL_S:
                return

    # ---- the demo ------------------------------------------------------------------
    def run(self) -> None:
        cfg = self.cfg
        ident = self.run_phase(
            "identify", IDENTIFY_SCENARIO, "IDENT",
            "careful operator opens the attached door once, identify pressed "
            "(modified admittance, eq. 24 gains)", identify=True,
            duration=cfg.identify_duration())
        if not ident.data.estimates:
            raise StackError("identification produced no estimate")
        self.estimate = ident.data.estimates[-1]
        stored = cfg.out / ESTIMATE_FILE
        stored.write_bytes(encode(self.estimate))
        c4 = self.run_phase(
            "C4", CARELESS_SCENARIO, "C4",
            "scene reset (new stack); careless operator under C4 with the identified "
            "constraint; device frames recorded", identify=False,
            duration=cfg.careless_duration(), publish=stored)
        if not self.recorded:
            raise StackError("the C4 phase recorded no operator frames")
        self.run_phase(
            "C3", CARELESS_SCENARIO, "C3",
            "scene reset (new stack); C4's recorded stream replayed under C3 (no projection)",
            identify=False, replay=self.recorded, end_stamp=c4.data.last_stamp)
