"""Harness of the driver contract suite: the driver under test as a process, a Zenoh router
process, and a test-side client that plays the controller (docs/driver-contract.md).

Configuration (environment; defaults run our MuJoCo simulator node):

    SCREWRAIL_DRIVER_CMD    command template of the driver under test (shlex-split after
                            formatting). Placeholders: {python} {connect} {robot} {clock}
                            {watchdog_steps} {fault_after_s} {attached} {stats_period_s}
                            {plant_clock} {robot_model}.
    SCREWRAIL_DRIVER_CAPS   comma-separated capabilities the driver declares (default: all of
                            CAPABILITIES). A test needing a capability the driver does not
                            declare is skipped, and the skip reason says so.
    SCREWRAIL_DRIVER_SERVICE  service name of the driver's NodeStats key (default simulator).
    SCREWRAIL_WATCHDOG_STEPS  N of the watchdog the driver is started with (default 20).
    SCREWRAIL_DRIVER_ROBOT_MODEL  the robot model the driver drives, a name of
                            `screwrail robot list` (default indy7): the suite's torque laws,
                            joint count and limits are that robot's.

Nothing here asserts on wall-clock time: waits are bounded (a test fails instead of hanging)
and every check is on sequence numbers, step counts, statuses, torques and events.
"""

from __future__ import annotations

import json
import logging
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
from numpy.typing import NDArray

from robots import indy7, registry
from robots.indy7 import RobotModel
from robots.urdf_robot import MissingRobotDataError
from schemas import (
    ControllerMode,
    JointState,
    Message,
    NodeStats,
    SafetyEvent,
    TorqueCommand,
    Wrench,
    key_for,
)
from screwrail.bus import ZenohBus

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
T = TypeVar("T")

REPO = Path(__file__).resolve().parents[2]

CAPABILITIES: tuple[str, ...] = ("lockstep", "realtime", "attach", "stall", "ticks_plant")
"""Optional capabilities a driver may declare.

lockstep: paced lock-step clock (a simulator; a real robot usually runs real time only).
realtime: own 1 kHz clock with the watchdog.
attach: the tool can be attached to a fixed fixture on request ({attached} = yes), so that a
    commanded push meets the environment (the wrench-sign and protective-stop tests).
stall: the driver process may be paused with SIGSTOP/SIGCONT (the stall tests). A robot's
    driver is paused only in the wall-clock test (its plant moves on); the ticks-clock test
    is a simulator-only rule ({plant_clock} = ticks: physics pauses with the process).
ticks_plant: the driver is a simulator that can pause its physics with the process
    ({plant_clock} = ticks); a robot's driver cannot.
"""

DEFAULT_DRIVER_CMD = (
    "{python} -m screwrail.cli run simulator --connect {connect} --robot {robot} "
    "--clock {clock} --watchdog-steps {watchdog_steps} --fault-after {fault_after_s} "
    "--attached {attached} --stats-period {stats_period_s} --scenario hold "
    "--plant-clock {plant_clock}"
)

MUJOCO_DRIVER_CMD = (
    "{python} -m drivers.mujoco_torque --connect {connect} --robot {robot} --clock {clock} "
    "--watchdog-steps {watchdog_steps} --stats-period {stats_period_s} "
    "--robot-model {robot_model}"
)
"""The stand-alone MuJoCo torque driver (drivers/mujoco_torque), run for every robot of the
registry."""

CONTRACT_COUNTERS: tuple[str, ...] = (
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
"""NodeStats counters the contract names (docs/driver-contract.md, safety item 5)."""

STATUSES = ("ok", "safe_hold", "protective_stop", "fault")
INDY7_HOLD_DAMPING = np.array([20.0, 20.0, 10.0, 4.0, 4.0, 2.0])
"""[N m s/rad] the contract's D of safe hold for indy7; another robot's joint takes the value
of the indy7 joint of the same role (its sidecar's bound_c.indy7_roles)."""
STREAM_OFFSET_NM = 1e-3
"""[N m] on the last joint, see ModelLaws.stream."""
DEFAULT_ROBOT_MODEL = "indy7"

WAIT_S = 20.0
"""Bound of every wait for the driver (generous: the machine is shared and slow)."""


@dataclass(frozen=True)
class DriverSettings:
    """How to start the driver under test (see the module docstring)."""

    command: str
    capabilities: frozenset[str]
    service: str
    watchdog_steps: int
    robot_model: str = DEFAULT_ROBOT_MODEL

    @classmethod
    def from_env(cls) -> DriverSettings:
        caps_text = os.environ.get("SCREWRAIL_DRIVER_CAPS", ",".join(CAPABILITIES))
        caps = frozenset(c.strip() for c in caps_text.split(",") if c.strip())
        unknown = caps - set(CAPABILITIES)
        if unknown:
            raise ValueError(
                f"SCREWRAIL_DRIVER_CAPS has unknown capabilities {sorted(unknown)}; "
                f"known: {CAPABILITIES}"
            )
        return cls(
            command=os.environ.get("SCREWRAIL_DRIVER_CMD", "") or DEFAULT_DRIVER_CMD,
            capabilities=caps,
            service=os.environ.get("SCREWRAIL_DRIVER_SERVICE", "") or "simulator",
            watchdog_steps=int(os.environ.get("SCREWRAIL_WATCHDOG_STEPS", "") or 20),
            robot_model=os.environ.get("SCREWRAIL_DRIVER_ROBOT_MODEL", "")
            or DEFAULT_ROBOT_MODEL,
        )

    def argv(self, **values: object) -> list[str]:
        """The driver's argv with the placeholders filled in."""
        try:
            text = self.command.format(python=shlex.quote(sys.executable),
                                       robot_model=self.robot_model, **values)
        except KeyError as exc:
            raise ValueError(
                f"SCREWRAIL_DRIVER_CMD uses an unknown placeholder {exc}: {self.command!r}"
            ) from None
        return shlex.split(text)


DRIVERS: tuple[str, ...] = ("env", *(f"mujoco_torque-{name}" for name in registry.ROBOTS))
"""The drivers under test: the environment's (`DriverSettings.from_env`), then the stand-alone
driver on each registry robot (`mujoco_driver`)."""


def mujoco_driver(robot_model: str) -> DriverSettings:
    """The stand-alone driver as the suite runs it, on `robot_model`: its own real-time clock
    only, no fixture."""
    return DriverSettings(MUJOCO_DRIVER_CMD, frozenset({"realtime", "stall"}), "simulator", 20,
                          robot_model)


@dataclass(frozen=True)
class DriverConfig:
    """One driver instance: which clock, attached or not, and a tag making its robot id unique.

    clock "primary" (the physical tests, which work on either clock): lock-step when the
    driver declares it, else real time (see `resolved`)."""

    clock: str
    attached: bool
    tag: str
    fault_after_s: float = 30.0
    stats_period_s: float = 0.2
    plant_clock: str = "wall"
    """Real time: "wall" (the robot's rule: a stall's periods pass for the plant too) or
    "ticks" (a simulator-only rule: the plant pauses with the process)."""
    shared: bool = False
    """Kept running for the whole session (else stopped when its test module ends)."""

    def resolved(self, capabilities: frozenset[str]) -> DriverConfig:
        """The concrete configuration for a driver with these capabilities."""
        if self.clock != "primary":
            return self
        if "lockstep" in capabilities:
            return replace(self, clock="lockstep")
        return replace(self, clock="realtime", shared=False)  # a spinning driver: per module


# ---- processes -------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(port: int, proc: subprocess.Popen[bytes], log_path: Path) -> None:
    deadline = time.monotonic() + 3 * WAIT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"router exited with {proc.returncode} before port {port} opened; "
                f"log {log_path}:\n{tail(log_path)}"
            )
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"router port {port} not listening after {3 * WAIT_S} s; log "
                       f"{log_path}:\n{tail(log_path)}")


def tail(path: Path, n: int = 30) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


def start(argv: list[str], log_path: Path) -> subprocess.Popen[bytes]:
    """Start `argv` in its own process group (so the whole driver can be stopped/paused)."""
    with open(log_path, "wb") as out:
        return subprocess.Popen(
            argv,
            cwd=REPO,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def stop(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    """SIGTERM to the process group, bounded wait, then SIGKILL (only the group we started)."""
    if proc.poll() is not None:
        return
    pgid = proc.pid  # start_new_session: the group id is the child's pid
    for sig, wait_s in ((signal.SIGCONT, 0.0), (signal.SIGTERM, timeout), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        if wait_s:
            try:
                proc.wait(timeout=wait_s)
                return
            except subprocess.TimeoutExpired:
                continue


@contextmanager
def router_process(log_dir: Path) -> Iterator[str]:
    """A Zenoh router (`screwrail run router`) on a free loopback port; yields its endpoint."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log_path = log_dir / "router.log"
    proc = start([sys.executable, "-m", "screwrail.cli", "run", "router", "--listen", endpoint],
                 log_path)
    try:
        wait_port(port, proc, log_path)
        yield endpoint
    finally:
        stop(proc)


# ---- the test-side client ----------------------------------------------------------------

Law = Callable[[JointState], Array | None]
"""State -> torque command to answer it with (None: do not answer this state)."""


class DriverClient:
    """Plays the controller against the driver: records everything the driver publishes and
    answers joint states with a torque law (each state seq at most once)."""

    def __init__(self, bus: ZenohBus, robot: str, service: str,
                 robot_model: str = DEFAULT_ROBOT_MODEL) -> None:
        self.bus = bus
        self.robot = robot
        self.service = service
        self.robot_model = robot_model
        self.cond = threading.Condition()
        self.states: list[JointState] = []
        self.by_seq: dict[int, JointState] = {}
        self.wrenches: dict[int, Wrench] = {}
        self.wrench_msgs: list[Wrench] = []
        self.events: list[SafetyEvent] = []
        self.stats: list[NodeStats] = []
        self.sent: list[TorqueCommand] = []
        self._law: Law | None = None
        self._answered = -1
        self._cmd_seq = 0
        self._mode_seq = 0
        self._law_lock = threading.Lock()
        # the newest state not yet handed to the answering thread (a controller answers the
        # newest state it has: when its answers fall behind, it skips, it never queues)
        self._newest: JointState | None = None
        self._newest_cond = threading.Condition()
        self._answering = threading.Thread(target=self._answer_newest, daemon=True,
                                           name=f"answers-{robot}")
        self.k_cmd = key_for(TorqueCommand, robot)
        self.k_mode = key_for(ControllerMode, robot)
        bus.subscribe(key_for(JointState, robot), self._on)
        bus.subscribe(key_for(Wrench, robot), self._on)
        bus.subscribe(key_for(SafetyEvent, robot), self._on)
        bus.subscribe(key_for(NodeStats, robot, service), self._on)
        self._answering.start()

    # ---- receiving (Zenoh threads) ---------------------------------------------------
    def _on(self, key: str, msg: Message) -> None:
        with self.cond:
            if isinstance(msg, JointState):
                self.states.append(msg)
                self.by_seq.setdefault(msg.seq, msg)
            elif isinstance(msg, Wrench):
                self.wrench_msgs.append(msg)
                self.wrenches.setdefault(msg.state_seq, msg)
            elif isinstance(msg, SafetyEvent):
                self.events.append(msg)
            elif isinstance(msg, NodeStats):
                self.stats.append(msg)
            self.cond.notify_all()
        if isinstance(msg, JointState):
            with self._newest_cond:
                if self._newest is None or msg.seq > self._newest.seq:
                    self._newest = msg
                self._newest_cond.notify()

    def _answer_newest(self) -> None:
        """Answering thread: the law runs on the newest state received. The Zenoh callback
        only records, so a law slower than the driver's period (a loaded machine, the real-time
        clock) skips states instead of answering an ever older backlog."""
        while True:
            with self._newest_cond:
                while self._newest is None:
                    self._newest_cond.wait(0.5)
                st, self._newest = self._newest, None
            try:
                self._maybe_answer(st)
            except RuntimeError:  # the bus was closed: the client is done
                return

    def _maybe_answer(self, st: JointState) -> None:
        with self._law_lock:
            law = self._law
            if law is None or st.seq <= self._answered:
                return
            tau = law(st)
            if tau is None:
                return
            self._answered = st.seq
            self.send(tau, st.seq)

    def laws(self) -> ModelLaws:
        """Torque laws from the nominal model of the robot the driver drives."""
        return ModelLaws(self.robot_model)

    # ---- sending ---------------------------------------------------------------------
    def send(self, tau: Array | tuple[float, ...], answers: int) -> TorqueCommand:
        """Publish one TorqueCommand answering state `answers` (own seq counting up)."""
        with self.cond:
            seq = self._cmd_seq
            self._cmd_seq += 1
        cmd = TorqueCommand(seq=seq, stamp=time.monotonic(), answers_state_seq=answers,
                            tau=tuple(float(x) for x in tau))
        self.bus.publish(self.k_cmd, cmd)
        with self.cond:
            self.sent.append(cmd)
        return cmd

    def send_raw(self, payload: bytes) -> None:
        """Publish raw bytes on the torque-command key (fault injection)."""
        self.bus.publish_raw(self.k_cmd, payload)

    def next_cmd_seq(self) -> int:
        with self.cond:
            seq = self._cmd_seq
            self._cmd_seq += 1
            return seq

    def request_enable(self) -> None:
        """The operator's re-enable: ControllerMode(enabled=True) on controller/mode."""
        with self.cond:
            seq = self._mode_seq
            self._mode_seq += 1
        self.bus.publish(self.k_mode, ControllerMode(
            seq=seq, stamp=time.monotonic(), mode="N1", enabled=True,
            requested_by="contract_suite"))

    # ---- the law -----------------------------------------------------------------------
    def set_law(self, law: Law | None) -> None:
        """Answer every new state with `law` from now on (None: stop answering)."""
        with self._law_lock:
            self._law = law
        if law is not None:
            last = self.latest()
            if last is not None:
                self._maybe_answer(last)

    def stop_answering(self) -> int:
        """Stop answering; returns the highest state seq answered so far (-1 if none)."""
        with self._law_lock:
            self._law = None
            return self._answered

    # ---- waiting and reading -------------------------------------------------------------
    def wait(self, pred: Callable[[], T | None], what: str, timeout: float = WAIT_S) -> T:
        """Wait until `pred()` is truthy (checked under the lock); fail after `timeout`."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                got = pred()
                if got is not None and got is not False:
                    return got
                left = deadline - time.monotonic()
                if left <= 0:
                    last = self.states[-1] if self.states else None
                    raise AssertionError(
                        f"timed out after {timeout} s waiting for {what}; last state: "
                        f"{_brief(last)}; events: {[e.kind for e in self.events]}"
                    )
                self.cond.wait(min(left, 0.1))

    def latest(self) -> JointState | None:
        with self.cond:
            return self.states[-1] if self.states else None

    def max_seq(self) -> int:
        with self.cond:
            return max(self.by_seq) if self.by_seq else -1

    def wait_seq(self, seq: int, timeout: float = WAIT_S) -> JointState:
        """Wait for the state with this seq; returns it."""
        return self.wait(lambda: self.by_seq.get(seq), f"joint state seq {seq}", timeout)

    def wait_wrench(self, state_seq: int, timeout: float = WAIT_S) -> Wrench:
        """Wait for the wrench of the state with this seq; returns it."""
        return self.wait(lambda: self.wrenches.get(state_seq), f"wrench of state {state_seq}",
                         timeout)

    def states_between(self, lo: int, hi: int) -> list[JointState]:
        """First copy of every state with lo <= seq <= hi (in seq order; gaps left out)."""
        with self.cond:
            return [self.by_seq[s] for s in range(lo, hi + 1) if s in self.by_seq]

    def run_law(self, law: Law, steps: int, timeout: float = WAIT_S * 3) -> list[JointState]:
        """Answer with `law` until `steps` more states arrived; stop; return those states."""
        start_seq = self.max_seq()
        self.set_law(law)
        try:
            self.wait(lambda: self.max_seq() >= start_seq + steps,
                      f"{steps} steps under a torque law", timeout)
        finally:
            self.stop_answering()
        return self.states_between(start_seq, start_seq + steps)

    def run_law_ok(self, law: Law, steps: int, recover: Law, tries: int = 3
                   ) -> list[JointState]:
        """`run_law`, but a window the driver's watchdog tripped in (the suite's own answers
        were late: real-time clock on a loaded machine) is re-enabled (streaming `recover`)
        and run again, at most `tries` times; the trip stays visible in `events`. A trip in
        the gap before the window (the suite's answers paused between two laws) counts too:
        the window then starts held, the newest event being that trip. Windows with other
        non-ok states are returned as they are (the test's assertions see them)."""
        states: list[JointState] = []
        for _ in range(tries):
            n_ev = self.n_events()
            states = self.run_law(law, steps)
            if all(s.status == "ok" for s in states[1:]):
                return states
            with self.cond:
                newest = self.events[-1].kind if self.events else None
            tripped = any(e.kind == "watchdog_trip" for e in self.events_since(n_ev))
            held_before = bool(states) and states[0].status == "safe_hold" and \
                newest == "watchdog_trip"
            if not (tripped or held_before):
                return states
            self.set_law(recover)
            try:  # settle (by the newest seq: a real-time driver may skip periods under load)
                settled = re_enable(self, self.max_seq()).seq + 100
                self.wait(lambda settled=settled: self.max_seq() >= settled,
                          f"state {settled} after the re-enable")
            finally:
                self.stop_answering()
        return states

    def events_since(self, n: int) -> list[SafetyEvent]:
        with self.cond:
            return list(self.events[n:])

    def n_events(self) -> int:
        with self.cond:
            return len(self.events)

    def latest_counters(self) -> dict[str, int]:
        """Counters of the newest NodeStats received so far (none yet: empty)."""
        with self.cond:
            return dict(self.stats[-1].counters) if self.stats else {}

    def fresh_counters(self, timeout: float = WAIT_S) -> dict[str, int]:
        """Counters of a NodeStats published after this call (waits for the next one)."""
        with self.cond:
            n = len(self.stats)
        # two more: the first may have been assembled before the call
        self.wait(lambda: len(self.stats) >= n + 2, f"NodeStats on stats/{self.service}",
                  timeout)
        with self.cond:
            return dict(self.stats[-1].counters)


def _brief(st: JointState | None) -> str:
    if st is None:
        return "none"
    return f"seq {st.seq} status {st.status} q {np.round(st.q, 4).tolist()}"


def raw_command(**fields: object) -> bytes:
    """A torque-command-like JSON payload with arbitrary (possibly invalid) fields."""
    base: dict[str, object] = {"type": "torque_command", "schema_version": 1, "seq": 0,
                               "stamp": 0.0, "tau": [0.0] * 6, "answers_state_seq": 0}
    base.update(fields)
    return json.dumps(base, allow_nan=True).encode()


class Driver:
    """A running driver under test with its client."""

    def __init__(self, cfg: DriverConfig, proc: subprocess.Popen[bytes], client: DriverClient,
                 log_path: Path, settings: DriverSettings) -> None:
        self.cfg = cfg
        self.proc = proc
        self.client = client
        self.log_path = log_path
        self.settings = settings

    @property
    def n(self) -> int:
        """The watchdog's N the driver was started with."""
        return self.settings.watchdog_steps

    def log_tail(self) -> str:
        return tail(self.log_path)


DriverFactory = Callable[[DriverConfig], Driver]
"""`drivers(cfg)`: the running driver of a configuration (the `drivers` fixture)."""


# ---- driver configurations used by the tests ---------------------------------------------

# the shared driver idles between modules: its peer-silence limit must outlast the session
LOCKSTEP_FREE = DriverConfig(clock="lockstep", attached=False, tag="free", shared=True,
                             fault_after_s=3600.0)
LOCKSTEP_UNKNOWN_SEQ = DriverConfig(clock="lockstep", attached=False, tag="unknownseq")
LOCKSTEP_FAULT = DriverConfig(clock="lockstep", attached=False, tag="fault", fault_after_s=1.0)
PHYSICAL_FREE = DriverConfig(clock="primary", attached=False, tag="free", shared=True,
                             fault_after_s=3600.0)
PHYSICAL_ATTACHED = DriverConfig(clock="primary", attached=True, tag="attached")
PHYSICAL_PSTOP = DriverConfig(clock="primary", attached=True, tag="pstop")
# the watchdog's rules (trip after N, recovery needs commands and a re-enable) on the ticks
# plant clock: on the wall clock a machine too loaded for this suite's Python client to answer
# every period trips the re-enabled arm again, as a robot would (the wall-clock stall test)
REALTIME_WATCHDOG = DriverConfig(clock="realtime", attached=False, tag="watchdog",
                                 plant_clock="ticks")
REALTIME_STALL = DriverConfig(clock="realtime", attached=False, tag="stall", plant_clock="ticks")
REALTIME_WALL_STALL = DriverConfig(clock="realtime", attached=False, tag="wallstall")


# ---- torque laws from the shared robot model ------------------------------------------------


def nominal_model(robot_model: str) -> tuple[RobotModel, Array, Array, Array]:
    """(the nominal Pinocchio model, position limits (n, 2) [rad], velocity limits (n,)
    [rad/s], torque limits (n,) [N m]) of a registry robot: indy7's in-code description, any
    other's URDF and sidecar (skipped when its URDF's package is missing, failed under
    CI=true)."""
    if robot_model == "indy7":
        return (indy7.RobotModel(), indy7.POSITION_LIMITS, indy7.VELOCITY_LIMITS,
                indy7.TORQUE_LIMITS)
    try:
        r = registry.robot(robot_model)
    except MissingRobotDataError as e:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and {e}")
        pytest.skip(str(e))
    model = r.pinocchio_model()
    limits = np.stack([model.lowerPositionLimit, model.upperPositionLimit], axis=1)
    return (indy7.RobotModel(model), limits, np.array(model.velocityLimit),
            r.array("torque_limits"))


def contract_hold_damping(robot_model: str) -> Array:
    """The contract's D for `robot_model`: indy7's for the joint of the same role."""
    roles = registry.sidecar(robot_model).indy7_roles
    return np.array(INDY7_HOLD_DAMPING[list(roles)], dtype=float)


class ModelLaws:
    """Torque laws from the nominal model of robot `robot_model` (indy7's
    `robots.indy7.RobotModel`, another's from its URDF), safe to call from Zenoh threads. A
    tiny tag (k * 1e-6 N m, 1 <= k <= 99) on the last joint makes every command's torque
    vector unique among the last 99, so `tau_measured` tells which command a step applied
    (the driver must report it in double precision)."""

    def __init__(self, robot_model: str = DEFAULT_ROBOT_MODEL) -> None:
        self.robot_model = robot_model
        self.model, self.position_limits, self.velocity_limits, self.torque_limits = \
            nominal_model(robot_model)
        self.n = int(self.model.model.nq)
        """The robot's joint count."""
        self.hold_damping = contract_hold_damping(robot_model)
        self.stream_offset = np.zeros(self.n)
        self.stream_offset[-1] = STREAM_OFFSET_NM
        self._lock = threading.Lock()
        self._tag = 0

    def on_last_joints(self, value: float, k: int = 3) -> Array:
        """A torque [N m] of `value` on the last `k` joints, 0 on the others (a kick)."""
        out = np.zeros(self.n)
        out[-k:] = value
        return out

    def _tagged(self, tau: Array) -> Array:
        with self._lock:
            self._tag = self._tag % 99 + 1  # 1..99: never 0
            tag = self._tag
        out = np.array(tau, dtype=float)
        out[-1] += 1e-6 * tag
        return out

    def gravity(self, q: Array | tuple[float, ...]) -> Array:
        with self._lock:
            return self.model.gravity(np.asarray(q, dtype=float))

    def mass_matrix(self, q: Array | tuple[float, ...]) -> Array:
        with self._lock:
            return self.model.mass_matrix(np.asarray(q, dtype=float))

    def ft_jacobian(self, q: Array | tuple[float, ...]) -> tuple[Array, Array]:
        """(R_base_sensor (3, 3), J_ft_sensor LOCAL (6, n)) at q."""
        qa = np.asarray(q, dtype=float)
        with self._lock:
            T = self.model.fk(qa, "ft_sensor")
            J = self.model.jacobian_local(qa, "ft_sensor")
        return T[:3, :3], J

    def stream(self, st: JointState) -> Array:
        """g(q) - D dq + STREAM_OFFSET: like safe hold, but never equal to the driver's own
        safe-hold torque, so `tau_measured` tells a followed command from safe hold."""
        return self._tagged(self.gravity(st.q) - self.hold_damping * np.asarray(st.dq)
                            + self.stream_offset)

    def hold(self, st: JointState) -> Array:
        """Safe-hold-like law g(q) - D dq (keeps the arm where it is)."""
        return self._tagged(self.gravity(st.q) - self.hold_damping * np.asarray(st.dq))

    def g(self, st: JointState) -> Array:
        """The model's gravity torque g(q) only."""
        return self._tagged(self.gravity(st.q))

    def zero(self, st: JointState) -> Array:
        return self._tagged(np.zeros(self.n))

    def push(self, force_base: Array, ramp_steps: int = 0) -> Law:
        """g(q) - D dq + J_ft^T (f_s, 0): the tool pushes ON the environment with force
        `force_base` (base frame, at the sensor origin), ramped in over `ramp_steps` states."""
        first: list[int] = []

        def law(st: JointState) -> Array:
            if not first:
                first.append(st.seq)
            scale = 1.0 if ramp_steps <= 0 else min(1.0, (st.seq - first[0] + 1) / ramp_steps)
            R, J = self.ft_jacobian(st.q)
            w = np.concatenate([R.T @ (scale * np.asarray(force_base, float)), np.zeros(3)])
            return self._tagged(self.gravity(st.q) - self.hold_damping * np.asarray(st.dq)
                                + J.T @ w)

        return law


def same_torque(a: tuple[float, ...] | Array, b: tuple[float, ...] | Array) -> bool:
    """Equal to 3e-7 N m (a JSON float round trip is exact; tags are 1e-6 N m apart)."""
    return bool(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))) < 3e-7)


RE_ENABLE_STEPS = 2000
RE_ENABLE_TRIES = 20
"""Re-enable requests (one per RE_ENABLE_STEPS / RE_ENABLE_TRIES steps) within which a hold
must be released while fresh commands flow. A driver refuses a request while commands are
not fresh (N ticks); on a loaded machine the suite's own answers are sometimes that late, so
a refused request is repeated, as an operator would."""


def re_enable(c: DriverClient, start: int, status: str = "ok") -> JointState:
    """Request a re-enable (repeated, as an operator would) until a state reports `status`;
    fail after RE_ENABLE_STEPS steps with fresh commands flowing."""
    per_try = RE_ENABLE_STEPS // RE_ENABLE_TRIES
    for _ in range(RE_ENABLE_TRIES):
        c.request_enable()
        stop_at = c.max_seq() + per_try

        def released(stop_at: int = stop_at) -> JointState | bool | None:
            for s in c.states_between(start, c.max_seq()):
                if s.status == status:
                    return s
            return True if c.max_seq() >= stop_at else None

        got = c.wait(released, f"status {status} after a re-enable request")
        if isinstance(got, JointState):
            return got
    counters = c.fresh_counters()
    raise AssertionError(
        f"no release within {RE_ENABLE_STEPS} steps of fresh commands after "
        f"{RE_ENABLE_TRIES} re-enable "
        f"requests (ControllerMode enabled=true on {c.k_mode}); last state {c.latest()}; "
        f"driver counters {counters}")
