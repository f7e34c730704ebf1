"""The simulator node in real time over a real Zenoh router: polled commands, the deadline
clock's counting rule, and safety events that survive a router restart.

The node runs in this process (its thread); the router is a real `screwrail run router`
subprocess; this test's own Zenoh client plays the controller. Nothing asserts on wall-clock
durations: the waits are bounded by generous timeouts only.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from schemas import JointState, Message, NodeStats, SafetyEvent, TorqueCommand
from screwrail.bus import InMemoryBus, ZenohBus, ZenohSettings
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.enable import request_enable
from screwrail.runtime.event_outbox import OutboxSettings
from services.simulator.inbox import PolledInbox
from services.simulator.node import SimNodeConfig, SimulatorNode
from services.simulator.rtclock import ClockSettings, DeadlineClock, set_realtime_priority
from services.simulator.watchdog import WatchdogState

REPO = Path(__file__).resolve().parents[2]
ROBOT = "rtsim"
TIMEOUT = 60.0  # bound of every wait on this loaded machine (never a timing assertion)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_router(endpoint: str, log: Path) -> subprocess.Popen[bytes]:
    port = int(endpoint.rsplit(":", 1)[1])
    proc = subprocess.Popen(
        [sys.executable, "-m", "screwrail.runtime.cli", "run", "router", "--listen", endpoint],
        cwd=REPO, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        stdout=log.open("ab"), stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: _listening(port) or proc.poll() is not None, f"router on {endpoint}")
        assert proc.poll() is None, log.read_text()
    except BaseException:
        proc.kill()  # never leave a router behind when the start fails
        proc.wait(10)
        raise
    return proc


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def wait_for(pred: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {timeout} s")
        time.sleep(0.02)


class Controller:
    """Answers every joint state with its measured torque (holds the arm roughly where it
    is) while `answering`; records safety events."""

    def __init__(self, bus: ZenohBus) -> None:
        self.bus = bus
        self.answering = True
        self.lock = threading.Lock()
        self.events: list[SafetyEvent] = []
        self.states = 0
        self._seq = 0
        self._k_cmd = f"screwrail/{ROBOT}/cmd/torque"
        bus.subscribe(f"screwrail/{ROBOT}/state/joint", self._on)
        bus.subscribe(f"screwrail/{ROBOT}/events/safety", self._on)

    def _on(self, key: str, msg: Message) -> None:
        if isinstance(msg, SafetyEvent):
            with self.lock:
                self.events.append(msg)
        elif isinstance(msg, JointState):
            with self.lock:
                self.states += 1
                seq, self._seq = self._seq, self._seq + 1
            if self.answering:
                self.bus.publish(self._k_cmd, TorqueCommand(
                    seq=seq, stamp=msg.stamp, tau=msg.tau_measured, answers_state_seq=msg.seq))

    def received(self, kind: str) -> list[SafetyEvent]:
        with self.lock:
            return [e for e in self.events if e.kind == kind]


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def router(endpoint: str, tmp_path: Path) -> Iterator[list[subprocess.Popen[bytes]]]:
    """The router process (a list: a test may replace it); killed at teardown."""
    procs = [start_router(endpoint, tmp_path / "router.log")]
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)


def start_node(endpoint: str, **kw: object) -> tuple[SimulatorNode, ZenohBus, threading.Thread]:
    cfg = NodeConfig(service="simulator", robot=ROBOT, connect=(endpoint,), clock="realtime",
                     stats_period_s=0.5)
    bus = ZenohBus(ZenohSettings(connect=(endpoint,)))
    node = SimulatorNode(cfg, bus, SimNodeConfig(scenario="hold", **kw))  # type: ignore[arg-type]
    th = threading.Thread(target=node.run, name="sim-under-test", daemon=True)
    th.start()
    return node, bus, th


def stop_node(node: SimulatorNode, bus: ZenohBus, th: threading.Thread) -> None:
    node.stop()
    th.join(30)
    bus.close()
    assert not th.is_alive()


def test_safety_event_raised_while_the_router_is_down_arrives_after_its_restart(
    endpoint: str, router: list[subprocess.Popen[bytes]], tmp_path: Path
) -> None:
    """SIGKILL the router while commands flow: the watchdog trips while no router carries
    events/safety; after a new router starts on the same port the trip event reaches a
    subscriber, with the seq it was raised with (receivers dedupe by (source, seq))."""
    node, nbus, th = start_node(
        endpoint, watchdog_steps=500,  # long: no spurious trip before the kill under load
        outbox=OutboxSettings(poll_s=0.1, replay_after_s=(0.0, 1.0, 2.0, 4.0)))
    with ZenohBus(ZenohSettings(connect=(endpoint,))) as bus:
        ctl = Controller(bus)
        try:
            running_since = [0]

            def running() -> bool:  # fresh commands flow; re-enable after a spurious trip
                wd = node._rt_watchdog
                if wd.state is WatchdogState.TRIPPED:
                    request_enable(bus, ROBOT, "N1", running_since[0])
                    running_since[0] += 1
                    time.sleep(0.2)
                return wd.state is WatchdogState.RUNNING

            wait_for(running, "commands flowing (watchdog running)")
            seq_before = max((m.seq for m in node._outbox.kept), default=-1)
            router[0].send_signal(signal.SIGKILL)
            router[0].wait(10)
            ctl.answering = False  # (nothing would arrive anyway)

            def trips_after_kill() -> list[SafetyEvent]:
                return [m for m in list(node._outbox.kept)
                        if m.kind == "watchdog_trip" and m.seq > seq_before]

            wait_for(lambda: bool(trips_after_kill()), "watchdog trip during the outage")
            trip = trips_after_kill()[0]
            assert trip.seq not in {e.seq for e in ctl.received("watchdog_trip")}  # lost
            router.append(start_router(endpoint, tmp_path / "router.log"))
            wait_for(lambda: trip.seq in {e.seq for e in ctl.received("watchdog_trip")},
                     "the trip event through the new router")
            got = [e for e in ctl.received("watchdog_trip") if e.seq == trip.seq]
            assert all(e == trip for e in got), (got, trip)  # the same message, re-published
            assert node._outbox.reconnects >= 1
            assert node.counter("events_republished") >= 1
        finally:
            stop_node(node, nbus, th)


def test_polled_commands_drive_the_loop_and_bad_ones_are_counted(
    endpoint: str, router: list[subprocess.Popen[bytes]]
) -> None:
    """Real time with the default polled command inbox: the controller's answers keep the
    watchdog running; a payload that does not decode and a command beyond the torque limits
    are counted as rejected commands, like on the callback path."""
    node, nbus, th = start_node(endpoint)
    assert node._inbox is not None and node._inbox.polled
    with ZenohBus(ZenohSettings(connect=(endpoint,))) as bus:
        Controller(bus)  # answers every state
        stats: list[NodeStats] = []
        bus.subscribe(f"screwrail/{ROBOT}/stats/simulator",
                      lambda k, m: stats.append(m) if isinstance(m, NodeStats) else None)
        try:
            wait_for(lambda: node.counter("commands_received") > 50, "polled commands taken")
            bus.publish_raw(f"screwrail/{ROBOT}/cmd/torque", b"\x00 not json")
            bus.publish(f"screwrail/{ROBOT}/cmd/torque", TorqueCommand(
                seq=10**6, stamp=0.0, tau=(1e6,) * 6, answers_state_seq=0))
            wait_for(lambda: node.counters()["rejected_commands"] >= 2, "rejections counted")
            wait_for(lambda: bool(stats) and "rt.wake_late.le_00050us" in stats[-1].counters,
                     "NodeStats with the clock's histograms")
            c = stats[-1].counters
            hist = sum(v for k, v in c.items() if k.startswith("rt.wake_late."))
            assert 0 < hist <= c["rt.ticks"] - c["overruns"]  # not-missed ticks only
        finally:
            stop_node(node, nbus, th)


def test_in_memory_bus_inbox_queues_by_callback() -> None:
    bus = InMemoryBus()
    inbox = PolledInbox(bus, "screwrail/x/cmd/torque", capacity=2)
    assert not inbox.polled
    for i in range(3):
        bus.publish("screwrail/x/cmd/torque",
                    TorqueCommand(seq=i, stamp=0.0, tau=(0.0,) * 6, answers_state_seq=i))
    assert [m.seq for m in inbox.drain()] == [1, 2]  # bounded: the oldest dropped
    assert inbox.drain() == []
    inbox.close()


class FakeTime:
    """A clock the test moves: `sleep` advances it, `work` simulates a step's duration."""

    def __init__(self) -> None:
        self.t = 0

    def now(self) -> int:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += round(s * 1e9) + 30_000  # wakes 30 µs late

    def work(self, us: int) -> None:
        self.t += us * 1000


def test_deadline_clock_counts_a_miss_when_the_work_overran_the_period() -> None:
    ft = FakeTime()
    clock = DeadlineClock(ClockSettings(period_s=1e-3, resync_after_s=0.02), ft.now, ft.sleep)
    clock.start()
    assert clock.wait() is False  # sleeps to deadline 1, wakes 30 µs late
    ft.work(500)
    assert clock.wait() is False
    ft.work(1200)  # woke at +30 µs, worked 1.2 ms: deadline 3 has passed
    assert clock.wait() is True
    ft.work(100)
    assert clock.wait() is False  # back on schedule (no resync for a small overrun)
    ft.work(25_000)  # a stall: more than resync_after_s late -> re-based
    assert clock.wait() is True
    assert (clock.ticks, clock.misses, clock.resyncs) == (5, 2, 1)
    c = clock.counters()
    assert c["rt.wake_late.le_00050us"] == 3  # only ticks that slept are in it
    work = {k[8:]: v for k, v in c.items() if k.startswith("rt.work.") and v}
    assert work == {"le_00050us": 1, "le_00500us": 1, "le_02000us": 1, "le_00100us": 1,
                    "gt_20000us": 1}  # 0 (start), 0.5, 1.2, 0.1, 25 ms


def test_spin_wait_sleeps_short_of_the_deadline_then_reaches_it() -> None:
    ft = FakeTime()
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        ft.t += round(s * 1e9)  # an exact sleep: the spin covers the rest

    ticks = iter(range(10**9))

    def now() -> int:  # each read of the clock costs 1 µs while spinning
        next(ticks)
        ft.t += 1000
        return ft.t

    clock = DeadlineClock(ClockSettings(period_s=1e-3, spin_s=2e-4), now, sleep)
    clock.start()
    assert clock.wait() is False
    assert slept and slept[0] == pytest.approx(0.8e-3 - 1e-6, abs=2e-6)
    assert clock.counters()["rt.wake_late.le_00050us"] == 1


PRIORITY_PROBE = (
    "import os, sys, threading\n"
    "from services.simulator.rtclock import set_realtime_priority\n"
    "if sys.argv[1] == 'drop':\n"
    "    os.setgid(65534); os.setuid(65534)  # nobody: no CAP_SYS_NICE, RLIMIT_RTPRIO 0\n"
    "t = threading.Thread(target=threading.Event().wait, daemon=True); t.start()\n"
    "print(set_realtime_priority(10, whole_process=True))\n"
    "print(os.sched_getscheduler(t.native_id) == os.SCHED_FIFO)\n"
)


def test_realtime_priority_zero_is_normal() -> None:
    assert set_realtime_priority(0) == "normal"


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to compare both paths")
def test_realtime_priority_applies_to_every_thread_and_degrades_without_permission() -> None:
    def probe(mode: str) -> list[str]:
        out = subprocess.run([sys.executable, "-c", PRIORITY_PROBE, mode], cwd=REPO,
                             capture_output=True, text=True, timeout=60, check=True)
        return out.stdout.split()

    assert probe("root") == ["SCHED_FIFO", "10", "(all", "threads)", "True"]
    assert probe("drop") == ["normal", "False"]


NICE_PROBE = (
    "import os, sys, threading\n"
    "from services.simulator.rtclock import ClockSettings, apply_scheduling\n"
    "if sys.argv[1] == 'drop':\n"
    "    os.setgid(65534); os.setuid(65534)  # nobody: may not lower its nice value\n"
    "t = threading.Thread(target=threading.Event().wait, daemon=True); t.start()\n"
    "print(apply_scheduling(ClockSettings(nice=-5)))\n"
    "print(os.getpriority(os.PRIO_PROCESS, t.native_id))\n"
)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to compare both paths")
def test_nice_applies_to_every_thread_and_degrades_without_permission() -> None:
    def probe(mode: str) -> list[str]:
        out = subprocess.run([sys.executable, "-c", NICE_PROBE, mode], cwd=REPO,
                             capture_output=True, text=True, timeout=60, check=True)
        return out.stdout.split()

    base = os.getpriority(os.PRIO_PROCESS, 0)
    assert probe("root") == ["normal,", "nice", "-5", "-5"]
    assert probe("drop") == ["normal,", "nice", "0", str(base)]
