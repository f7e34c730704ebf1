"""Harness of the reliability suite (conftest.py puts this folder on sys.path): real
processes, a recording observer, bounded waits. Every child is killed in a finally (fixture
teardown); every wait has a timeout; ports are free ones picked at run time. Assertions are on
the simulator's event log, statuses and step counts, never on wall-clock time."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import schemas as s
from schemas import (
    ConstraintEstimate,
    JointState,
    Message,
    NodeStats,
    OperatorCommand,
    SafetyEvent,
    Setpoint,
    TorqueCommand,
    Wrench,
)
from schemas.dedupe import EventDedupe
from schemas.keys import KEYS
from schemas.keys import SERVICES as SERVICE_ROLES
from screwrail.bus import ZenohBus, ZenohSettings
from screwrail.runtime.enable import request_enable

REPO = Path(__file__).resolve().parents[2]
ROBOT = "indy7"
WATCHDOG_STEPS = 20
PROTECTIVE_FORCE_N = 100.0  # services.simulator.safety.ProtectiveLimits defaults
PROTECTIVE_TORQUE_NM = 30.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(port: int, host: str = "127.0.0.1", proc: subprocess.Popen[bytes] | None = None,
              timeout: float = 30.0, netns: str | None = None) -> None:
    """Until something accepts TCP on host:port (inside `netns` if given)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode} before {host}:{port}")
        if netns is None:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.settimeout(0.3)
                if s.connect_ex((host, port)) == 0:
                    return
        else:
            probe = subprocess.run(
                ["ip", "netns", "exec", netns, sys.executable, "-c",
                 f"import socket; socket.create_connection(('{host}', {port}), 0.5).close()"],
                capture_output=True, timeout=20,
            )
            if probe.returncode == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"{host}:{port} not listening after {timeout} s")


@dataclass
class Child:
    name: str
    argv: tuple[str, ...]
    proc: subprocess.Popen[bytes]
    log_path: Path


class Processes:
    """`python -m screwrail.runtime.cli ...` children (optionally inside a network namespace);
    all of them killed at teardown."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: dict[str, Child] = {}
        self._all: list[Child] = []

    def spawn(self, name: str, args: Sequence[str], netns: str | None = None,
              env: dict[str, str] | None = None,
              script: str | None = None) -> subprocess.Popen[bytes]:
        """Start `screwrail <args>` (or ``python <script> <args>``) as child `name`
        (replacing a dead one of the same name)."""
        old = self.children.get(name)
        if old is not None and old.proc.poll() is None:
            raise RuntimeError(f"{name} is still running")
        entry = [script] if script is not None else ["-m", "screwrail.runtime.cli"]
        argv: list[str] = [sys.executable, *entry, *args]
        if netns is not None:
            argv = ["ip", "netns", "exec", netns, *argv]
        n = sum(c.name == name for c in self._all)
        log_path = self.log_dir / (f"{name}.log" if n == 0 else f"{name}.{n}.log")
        out = open(log_path, "wb")  # noqa: SIM115 - closed with the child
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        proc = subprocess.Popen(argv, cwd=REPO, env=full_env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
        out.close()
        child = Child(name, tuple(argv), proc, log_path)
        self.children[name] = child
        self._all.append(child)
        return proc

    def proc(self, name: str) -> subprocess.Popen[bytes]:
        return self.children[name].proc

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Kill child `name` (SIGKILL by default: a crash, no clean shutdown) and reap it."""
        proc = self.children[name].proc
        if proc.poll() is None:
            os.kill(proc.pid, sig)
        proc.wait(timeout=15)

    def alive(self, name: str) -> bool:
        return self.children[name].proc.poll() is None

    def log(self, name: str, tail: int = 3000) -> str:
        child = self.children.get(name)
        if child is None or not child.log_path.exists():
            return ""
        return child.log_path.read_text(errors="replace")[-tail:]

    def logs(self) -> str:
        return "\n".join(f"--- {c.name} (rc {c.proc.poll()}) ---\n{self.log(c.name, 1500)}"
                         for c in self.children.values())

    def stop_all(self) -> None:
        for child in reversed(self._all):
            proc = child.proc
            if proc.poll() is None:
                try:
                    proc.terminate()
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5)


@dataclass
class StateRow:
    seq: int
    status: str
    q: tuple[float, ...]
    dq: tuple[float, ...]


@dataclass(frozen=True)
class PoseRow:
    """A pose-carrying message as the observer received it: the simulator step it had seen
    last (`step`), the position, and the message's flags."""

    step: int
    position: tuple[float, ...]
    enable: bool = True  # OperatorCommand: buttons.enable as published
    stale: bool = False  # OperatorCommand: stale
    answers: int = -1  # Setpoint: answers_command_seq


_FK: list[object] = []


def tcp_position(q: Sequence[float]) -> tuple[float, float, float]:
    """The TCP position (base frame) the controller reports for joint positions q (the same
    nominal model: robots.indy7)."""
    if not _FK:
        from robots.indy7 import RobotModel
        _FK.append(RobotModel())
    T = _FK[0].fk(list(q))  # type: ignore[attr-defined]
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.dist(a, b)


@dataclass
class Observer:
    """Records what the stack publishes (the simulator's log, as a supervisor sees it)."""

    cond: threading.Condition = field(default_factory=threading.Condition)
    states: list[StateRow] = field(default_factory=list)
    events: list[SafetyEvent] = field(default_factory=list)
    stats: dict[str, NodeStats] = field(default_factory=dict)
    last_cmd_answers: int = -1
    last_cmd_seq: int = -1
    commands: int = 0
    setpoints: int = 0
    operator_commands: int = 0
    constraints: int = 0
    max_force: float = 0.0
    max_torque: float = 0.0
    non_finite: int = 0
    setpoint_log: list[PoseRow] = field(default_factory=list)
    command_log: list[PoseRow] = field(default_factory=list)
    stats_received: dict[str, int] = field(default_factory=dict)
    event_dedupe: EventDedupe = field(default_factory=EventDedupe)
    """Drops the copies of safety events an outbox re-publishes after a router outage
    (same key, source, seq, stamp): `events` and `n_events` count each event once."""

    def __call__(self, key: str, msg: Message) -> None:
        with self.cond:
            if isinstance(msg, JointState):
                self.states.append(StateRow(msg.sim_step, msg.status, msg.q, msg.dq))
                if not all(math.isfinite(v) for v in (*msg.q, *msg.dq)):
                    self.non_finite += 1
            elif isinstance(msg, Wrench):
                self.max_force = max(self.max_force, math.hypot(*msg.force))
                self.max_torque = max(self.max_torque, math.hypot(*msg.torque))
            elif isinstance(msg, TorqueCommand):
                self.commands += 1
                self.last_cmd_answers = max(self.last_cmd_answers, msg.answers_state_seq)
                self.last_cmd_seq = max(self.last_cmd_seq, msg.seq)
            elif isinstance(msg, SafetyEvent):
                if self.event_dedupe.first(key, msg):
                    self.events.append(msg)
            elif isinstance(msg, NodeStats):
                self.stats[msg.service] = msg
                self.stats_received[msg.service] = self.stats_received.get(msg.service, 0) + 1
            elif isinstance(msg, Setpoint):
                self.setpoints += 1
                self.setpoint_log.append(PoseRow(self._step(), msg.pose_des.position,
                                                 answers=msg.answers_command_seq))
            elif isinstance(msg, OperatorCommand):
                self.operator_commands += 1
                self.command_log.append(PoseRow(self._step(), msg.pose.position,
                                                enable=msg.buttons.enable, stale=msg.stale))
            elif isinstance(msg, ConstraintEstimate):
                self.constraints += 1
            self.cond.notify_all()

    def _step(self) -> int:
        return self.states[-1].seq if self.states else -1

    # ---- queries (take the lock) -------------------------------------------------------
    def state_at(self, step: int) -> StateRow:
        """The last state published at or before `step` (searched from the newest)."""
        with self.cond:
            for row in reversed(self.states):
                if row.seq <= step:
                    return row
            return self.states[0]

    def wait_fresh_stats(self, services: Sequence[str], timeout: float) -> None:
        """Until every service's NodeStats has come twice more: its counters then include
        everything it had received when this was called (one full 1 s period)."""
        with self.cond:
            start = {svc: self.stats_received.get(svc, 0) for svc in services}
        self.wait(lambda: all(self.stats_received.get(svc, 0) >= n + 2
                              for svc, n in start.items()), timeout, f"NodeStats of {services}")

    @property
    def last(self) -> StateRow | None:
        with self.cond:
            return self.states[-1] if self.states else None

    def step(self) -> int:
        last = self.last
        return -1 if last is None else last.seq

    def n_events(self, kind: str) -> int:
        with self.cond:
            return sum(e.kind == kind for e in self.events)

    def counter(self, service: str, name: str) -> int:
        with self.cond:
            st = self.stats.get(service)
            return 0 if st is None else int(st.counters.get(name, 0))

    def states_since(self, seq: int) -> list[StateRow]:
        """The states from `seq` on (searched from the newest: the log grows at 1 kHz)."""
        with self.cond:
            i = len(self.states)
            while i > 0 and self.states[i - 1].seq >= seq:
                i -= 1
            return self.states[i:]

    def wait(self, pred: Callable[[], bool], timeout: float, what: str,
             on_fail: Callable[[], str] = lambda: "") -> None:
        """Block until `pred()` (evaluated under the lock) or fail after `timeout` s."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    last = self.states[-1] if self.states else None
                    raise AssertionError(
                        f"timed out after {timeout} s waiting for {what}; last state {last}; "
                        f"events {[(e.kind, e.source) for e in self.events[-6:]]}\n{on_fail()}"
                    )
                self.cond.wait(min(left, 0.5))

    def wait_steps(self, n: int, timeout: float, what: str = "steps",
                   on_fail: Callable[[], str] = lambda: "") -> int:
        """Until the simulator has advanced `n` steps past now; returns the new step."""
        start = self.step()
        self.wait(lambda: bool(self.states) and self.states[-1].seq >= start + n, timeout,
                  f"{n} {what} after step {start}", on_fail)
        return self.step()

    def ok_run(self, n: int) -> Callable[[], bool]:
        """Predicate: the last `n` published states are all status ok (consecutive steps)."""

        def pred() -> bool:
            if len(self.states) < n:
                return False
            tail = self.states[-n:]
            return all(row.status == "ok" for row in tail) and tail[-1].seq - tail[0].seq <= 2 * n

        return pred


DEFAULT_KEYS = ("state/joint", "state/wrench", "cmd/torque", "events/safety", "stats/*",
                "reshaper/setpoint", "operator/command",
                "identifier/constraint")


def observe(bus: ZenohBus, obs: Observer, keys: Sequence[str] = DEFAULT_KEYS,
            robot: str = ROBOT) -> None:
    for k in keys:
        bus.subscribe(f"screwrail/{robot}/{k}", obs)


class Enabler:
    """Re-enable requests as the supervisor (`screwrail enable`) sends them."""

    def __init__(self, bus: ZenohBus, robot: str = ROBOT) -> None:
        self.bus = bus
        self.robot = robot
        self.seq = 0

    def once(self) -> None:
        request_enable(self.bus, self.robot, "N1", self.seq)
        self.seq += 1

    def until_ok(self, obs: Observer, timeout: float, run: int = 200,
                 on_fail: Callable[[], str] = lambda: "") -> int:
        """Repeat the request until `run` consecutive ok states; returns the step it held at.

        A request while commands are not flowing yet is refused by the simulator (counted),
        so it is repeated; spurious trips on a loaded machine are re-enabled the same way.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.once()
            try:
                obs.wait(obs.ok_run(run), 1.5, "ok")
                return obs.step()
            except AssertionError:
                continue
        raise AssertionError(
            f"not ok within {timeout} s after re-enable requests; last {obs.last}; "
            f"events {[(e.kind, e.detail[:60]) for e in obs.events[-5:]]}\n{on_fail()}"
        )


def client_bus(endpoint: str, config_file: str | None = None) -> ZenohBus:
    return ZenohBus(ZenohSettings(mode="client", connect=(endpoint,), config_file=config_file,
                                  connect_timeout_s=30.0))


def max_abs(a: Sequence[float], b: Sequence[float]) -> float:
    return max(abs(x - y) for x, y in zip(a, b, strict=True))



SERVICES = ("simulator", "controller", "reshaper", "identifier", "operator_bridge",
            "emulated_operator")


@dataclass
class Stack:
    """Command lines of one stack on a router at `endpoint` (all flags explicit)."""

    endpoint: str
    clock: str = "realtime"
    scenario: str = "door_short"
    attached: bool = False
    operator_port: int = field(default_factory=free_port)
    robot: str = ROBOT
    sim_extra: tuple[str, ...] = ()
    tick_every: int | None = None  # controller; None: 20 in lock-step (operator chain), else 0

    def common(self, endpoint: str | None = None) -> list[str]:
        return ["--connect", endpoint or self.endpoint, "--clock", self.clock,
                "--robot", self.robot]

    def args(self, service: str, endpoint: str | None = None) -> list[str]:
        c = self.common(endpoint)
        if service == "router":
            return ["run", "router", "--listen", self.endpoint]
        if service == "simulator":
            # the runtime's failure rules on the split grouping, on the ticks plant clock: on
            # the wall-clock plant a 2-core machine cannot hold the split 1 kHz loop at all
            # (docs/performance.md), and these tests are about the rules, not that loop
            plant = ["--plant-clock", "ticks"] if self.clock == "realtime" else []
            return ["run", "simulator", *c, "--scenario", self.scenario,
                    "--attached", "yes" if self.attached else "no", *plant, *self.sim_extra]
        if service == "controller":
            tick = self.tick_every
            if tick is None:
                tick = 20 if self.clock == "lockstep" else 0
            return ["run", "controller", *c, "--tick-every", str(tick)]
        if service == "operator_bridge":
            return ["run", "operator_bridge", *c, "--port", str(self.operator_port),
                    "--host", "127.0.0.1"]
        if service == "emulated_operator":
            return ["run", "emulated_operator", "--port", str(self.operator_port),
                    "--bridge-host", "127.0.0.1", "--clock", self.clock,
                    "--scenario", self.scenario]
        return ["run", service, *c]

    def start(self, procs: Processes, services: Sequence[str] = SERVICES,
              router: bool = True) -> None:
        if router:
            procs.spawn("router", self.args("router"))
            wait_port(int(self.endpoint.rsplit(":", 1)[1]), proc=procs.proc("router"))
        for svc in services:
            procs.spawn(svc, self.args(svc))


def _pose(x: float) -> s.Pose:
    return s.Pose(position=(x, 0.1, 0.5), quaternion_xyzw=(0.0, 0.0, 0.0, 1.0))


def valid_samples() -> dict[type[s.Message], s.Message]:
    """One valid message of every type (benign values)."""
    z6 = (0.0,) * 6
    msgs: list[s.Message] = [
        s.JointState(seq=1, stamp=0.1, q=z6, dq=z6, tau_measured=z6, status="ok", sim_step=1),
        s.Wrench(seq=1, stamp=0.1, force=(0.0,) * 3, torque=(0.0,) * 3, state_seq=1),
        s.TcpState(seq=1, stamp=0.1, pose=_pose(0.4), twist=z6, answers_state_seq=1),
        s.TorqueCommand(seq=1, stamp=0.1, tau=z6, answers_state_seq=1),
        s.OperatorCommand(seq=1, stamp=0.1, pose=_pose(0.4),
                          buttons=s.Buttons(enable=False, clutch=False, identify=False,
                                            constrained=False),
                          stale=True, device_seq=1),
        s.HapticFeedback(seq=1, stamp=0.1, strength=0.5, duration_s=0.1, reason="other"),
        s.Setpoint(seq=1, stamp=0.1, t0=_pose(0.4), lambda_des=z6, pose_des=_pose(0.4),
                   constrained=False, alpha=0.0, answers_command_seq=1),
        s.ConstraintEstimate(
            seq=1, stamp=0.1, t0=_pose(0.4), line=(0.1, 0, 0, 0, 0, 0), lambda_bar=z6, rho=0.1,
            kind="prismatic", axis=(1.0, 0.0, 0.0), point=None, pitch=None, radius=None,
            uncertainty=s.Uncertainty(axis_deg=1.0, radius_m=None, pitch_m_per_rad=None),
            med=0.01, samples_used=100, singular_value_ratio=0.01),
        s.ControllerMode(seq=1, stamp=0.1, mode="hold", enabled=False, requested_by="test"),
        s.SafetyEvent(seq=1, stamp=0.1, kind="recovered", source="controller", detail="x",
                      values={}),
        s.SimGroundTruth(seq=1, stamp=0.1, tcp_pose=_pose(0.4), fixture_q={},
                         realised_pitch=None, state_seq=1),
        s.NodeStats(seq=1, stamp=0.1, service="controller", counters={}),
    ]
    return {type(m): m for m in msgs}


def every_key(robot: str = ROBOT) -> list[tuple[str, type[s.Message]]]:
    """Every concrete key of `robot` (stats: one per service) with the type it carries."""
    out: list[tuple[str, type[s.Message]]] = []
    for spec in KEYS:
        if spec.per_service:
            out += [(s.key_for(spec.message, robot, svc), spec.message) for svc in SERVICE_ROLES]
        else:
            out.append((s.key_for(spec.message, robot), spec.message))
    return out


GARBAGE_REASONS = ("invalid_json", "unknown_version", "non_finite", "non_finite",
                   "invalid_value", "too_large", "wrong_type")
"""The SchemaError.reason each payload of `garbage_payloads` is rejected with, in order."""


def garbage_payloads(cls: type[s.Message], rng: random.Random) -> list[bytes]:
    """Random bytes, unknown schema version, NaN, an overflowing number (inf), an out-of-range
    seq, an oversized frame, and a valid message of another type (GARBAGE_REASONS)."""
    samples = valid_samples()
    own = json.loads(s.encode(samples[cls]))
    other_cls = s.JointState if cls is not s.JointState else s.TorqueCommand
    bad_version = {**own, "schema_version": 99}
    nan = json.dumps({**own, "stamp": "@NAN@"}).replace('"@NAN@"', "NaN")
    overflow = json.dumps({**own, "stamp": "@BIG@"}).replace('"@BIG@"', "1e999")
    huge_seq = {**own, "seq": 2**70}
    return [
        bytes(rng.getrandbits(8) for _ in range(64)) + b"\xff",
        json.dumps(bad_version).encode(),
        nan.encode(),
        overflow.encode(),
        json.dumps(huge_seq).encode(),
        b"[" + b"1e300," * 12000 + b"1]",
        s.encode(samples[other_cls]),
    ]
