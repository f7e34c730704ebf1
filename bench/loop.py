"""The real-time stack's 1 kHz loop and the bare timer loop, measured in the same run.

Starts ``screwrail up --clock realtime`` with every service and telemetry (a recording into a
temporary folder), on the scenario this bench names itself (`SCENARIO`: a change of the
stack's default scenario does not change the benchmark), co-located by default (the
controller's stage in the simulator's loop, docker-compose.realtime.yml) or ``--split``
(every stage its own process, torque over Zenoh). It re-enables the arm whenever a trip holds
it, and over the measurement window it takes from the stack's own statistics (NodeStats):

- ``stack.realtime_loop``: ``on_time_fraction`` (periods whose torque was applied within
  0.5 ms of the deadline, `services.simulator.node.ON_TIME_S`), ``missed_cycles`` (periods
  applied without a fresh torque, stall periods of the wall-clock plant included),
  ``longest_stall_ms`` (the loop's largest lateness), ``watchdog_trips``;
- ``stack``: ``protective_stops``, ``setpoint_age_ms`` (p50: the median of the controller's
  5-s-window medians, p99: the largest of its 5-s-window p99s), ``setpoint_stale_holds``;
  ``--split`` also ``answered_fraction`` (joint states answered by a torque command, seen
  at this observer);
- ``bare``: a timer loop with no work (`services.simulator.rtclock.DeadlineClock`, the
  simulator's clock class: same deadlines, same lateness rule) in its own process, at the
  same scheduling, beside the stack during the window: the same timing keys plus
  ``stalls_20ms`` (waits more than 20 ms late);
- ``ratios.late_share_vs_timer_loop``: (1 - on-time fraction) of the stack over that of the
  bare loop.

    .venv/bin/python -m bench.loop [--seconds 60] [--split] [--rt-priority N] [--spin-us S]

``--rt-priority N``: the whole motion path (router, simulator with the hosted controller, or
the controller service when split) and the bare loop at SCHED_FIFO N (`screwrail up
--rt-priority`; needs root or CAP_SYS_NICE, else normal scheduling, reported). Prints one
JSON object (times in ms), with the machine's load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from schemas import JointState, Message, NodeStats, TorqueCommand
from screwrail.bus import ZenohBus, ZenohSettings
from screwrail.runtime.enable import request_enable
from screwrail.runtime.launcher import free_port
from services.simulator.node import ON_TIME_S, RESYNC_AFTER_S
from services.summary.core import realtime_loop

REPO = Path(__file__).resolve().parents[1]
ROBOT = "indy7"
SCENARIO = "door_free"
"""The bench's own scenario: a careful operator opens a free door and holds it, running until
stopped (no end of its own), every service busy."""

TIMER_LOOP = r"""
import json, sys
from services.simulator.rtclock import ClockSettings, DeadlineClock, apply_scheduling
n, spin_s, prio, on_time_ns = (int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]),
                               int(sys.argv[4]))
settings = ClockSettings(spin_s=spin_s, rt_priority=prio)
sched = apply_scheduling(settings)  # as the simulator does
clock = DeadlineClock(settings)
clock.start()
periods = on_time = missed = 0
while clock.ticks < n:
    late = clock.wait()  # no work: the floor of the stack's loop, same clock, same rule
    periods += 1 + clock.skipped_periods
    missed += clock.skipped_periods
    if not late and clock.now_ns() - clock.deadline_ns <= on_time_ns:
        on_time += 1
print(json.dumps({"periods": periods, "on_time": on_time, "missed_cycles": missed,
                  "stalls_20ms": clock.resyncs, "longest_stall_ns": clock.longest_stall_ns,
                  "scheduling": sched}))
"""


class Watch:
    """The newest NodeStats per service, every controller NodeStats of the window, the
    newest joint-state status, and (split) which states got an answer."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.stats: dict[str, NodeStats] = {}
        self.window_stats: list[dict[str, int]] = []
        self.sim_window: list[dict[str, int]] = []
        self.recording = False
        self.last_status = ""
        self.states: set[int] = set()
        self.answered: set[int] = set()

    def __call__(self, key: str, msg: Message) -> None:
        with self.lock:
            if isinstance(msg, JointState):
                self.last_status = msg.status
                if self.recording:
                    self.states.add(msg.seq)
            elif isinstance(msg, TorqueCommand):
                if self.recording:
                    self.answered.add(msg.answers_state_seq)
            elif isinstance(msg, NodeStats):
                self.stats[msg.service] = msg
                if self.recording and msg.service == "controller":
                    self.window_stats.append(dict(msg.counters))
                if self.recording and msg.service == "simulator":
                    self.sim_window.append(dict(msg.counters))

    def next_stats(self, service: str, timeout_s: float = 10.0) -> dict[str, int]:
        """The next NodeStats of `service` after now."""
        with self.lock:
            old = self.stats.get(service)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                new = self.stats.get(service)
            if new is not None and new is not old:
                return dict(new.counters)
            time.sleep(0.02)
        raise TimeoutError(f"no NodeStats of {service} within {timeout_s} s")


def delta(c1: dict[str, int], c0: dict[str, int], key: str) -> int:
    return c1.get(key, 0) - c0.get(key, 0)


def start_stack(zport: int, oport: int, split: bool, rt_priority: int, spin_us: float,
                record: Path, bound_s: float) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "screwrail.cli", "up", "--clock", "realtime",
            "--scenario", SCENARIO, "--port", str(zport), "--operator-port", str(oport),
            "--record", str(record), "--out", str(record.parent),
            "--duration", str(bound_s)]  # a bound only: this bench stops the stack
    if split:
        argv.append("--split")
    if rt_priority:
        argv += ["--rt-priority", str(rt_priority)]
    # this observer logs in without credentials: the stack runs with access control off
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "SIM_RT_SPIN_US": str(spin_us),
           "SCREWRAIL_ACCESS_CONTROL": "off"}
    return subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def stop_stack(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait(10)


def connect(ep: str, proc: subprocess.Popen[bytes], timeout_s: float) -> ZenohBus:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return ZenohBus(ZenohSettings(connect=(ep,), connect_timeout_s=2.0))
        except ConnectionError:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise


def run(seconds: float, split: bool, rt_priority: int, spin_us: float,
        startup_timeout_s: float) -> dict[str, Any]:
    zport, oport = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_loop_") as tmp:
        proc = start_stack(zport, oport, split, rt_priority, spin_us, Path(tmp) / "stack.rrd",
                           startup_timeout_s + seconds + 600)
        try:
            with connect(ep, proc, startup_timeout_s) as bus:
                w = Watch()
                for k in ("state/joint", "cmd/torque", "stats/*"):
                    bus.subscribe(f"screwrail/{ROBOT}/{k}", w)
                re_enables = 0
                t_end = time.monotonic() + startup_timeout_s
                while True:  # until the arm runs ok
                    with w.lock:
                        if w.last_status == "ok":
                            break
                    if time.monotonic() > t_end or proc.poll() is not None:
                        raise TimeoutError("the stack never ran ok")
                    request_enable(bus, ROBOT, "N1", re_enables)
                    re_enables += 1
                    time.sleep(0.5)
                s0 = w.next_stats("simulator")
                timer = subprocess.Popen(
                    [sys.executable, "-c", TIMER_LOOP, str(int(seconds * 1000)),
                     str(spin_us * 1e-6), str(rt_priority), str(int(ON_TIME_S * 1e9))],
                    cwd=REPO, stdout=subprocess.PIPE, text=True)
                with w.lock:
                    w.recording = True
                t_stop = time.monotonic() + seconds
                window_re_enables = 0
                while time.monotonic() < t_stop:
                    with w.lock:
                        held = w.last_status != "ok"
                    if held:
                        request_enable(bus, ROBOT, "N1", re_enables)
                        re_enables += 1
                        window_re_enables += 1
                    time.sleep(0.5)
                s1 = w.next_stats("simulator")
                with w.lock:
                    w.recording = False
                    ctl_window = list(w.window_stats)
                    sim_window = list(w.sim_window)
                    states, answered = set(w.states), set(w.answered)
                out_timer, _ = timer.communicate(timeout=seconds * 10 + 120)
        finally:
            stop_stack(proc)
    bare = json.loads(out_timer)
    periods = delta(s1, s0, "rt.periods")
    on_time = delta(s1, s0, "rt.on_time")
    stack_late = 1 - on_time / periods if periods else float("nan")
    bare_late = 1 - bare["on_time"] / bare["periods"] if bare["periods"] else float("nan")
    p50s = [c["setpoint_age_p50_us"] / 1e3 for c in ctl_window if "setpoint_age_p50_us" in c]
    p99s = [c["setpoint_age_p99_us"] / 1e3 for c in ctl_window if "setpoint_age_p99_us" in c]
    stalls = [c.get("rt.recent_longest_stall_us", 0) / 1e3 for c in sim_window]
    c_last = ctl_window[-1] if ctl_window else {}
    c_first = ctl_window[0] if ctl_window else {}
    stack: dict[str, Any] = {
        "topology": "split" if split else "co-located",
        "scenario": SCENARIO,
        "realtime_loop": realtime_loop(
            s1, s0, longest_stall_ms=max(stalls, default=float("nan")),
            scheduling=f"SCHED_FIFO {rt_priority}" if s1.get("rt.fifo") else "normal"),
        "protective_stops": delta(s1, s0, "protective_stops"),
        "setpoint_age_ms": {"p50": statistics.median(p50s) if p50s else float("nan"),
                            "p99": max(p99s, default=float("nan"))},
        "setpoint_stale_holds": delta(c_last, c_first, "setpoint_stale_holds"),
        "re_enables_in_window": window_re_enables,
        "publisher_dropped": delta(s1, s0, "rt.publisher.dropped"),
    }
    if split:
        stack["answered_fraction"] = len(states & answered) / len(states) if states else 0.0
    return {
        "stack": stack,
        "bare": {
            "periods": bare["periods"],
            "on_time_fraction": bare["on_time"] / bare["periods"] if bare["periods"] else 0.0,
            "missed_cycles": bare["missed_cycles"],
            "longest_stall_ms": bare["longest_stall_ns"] / 1e6,
            "stalls_20ms": bare["stalls_20ms"],
            "scheduling": bare["scheduling"],
        },
        "ratios": {"late_share_vs_timer_loop": (stack_late / bare_late if bare_late > 0
                                                else float("inf") if stack_late > 0 else 1.0)},
        "settings": {"seconds": seconds, "rt_priority": rt_priority, "spin_us": spin_us,
                     "on_time_ms": ON_TIME_S * 1e3, "stall_ms": RESYNC_AFTER_S * 1e3},
        "machine": {"cpus": os.cpu_count(), "loadavg_at_start": load0,
                    "loadavg_after": os.getloadavg()},
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="measurement window [s]")
    ap.add_argument("--split", action="store_true",
                    help="every stage its own process (torque over Zenoh)")
    ap.add_argument("--rt-priority", type=int, default=0, choices=range(0, 100), metavar="N",
                    help="SCHED_FIFO N for the motion path and the bare loop (0: normal)")
    ap.add_argument("--spin-us", type=float, default=0.0,
                    help="both loops sleep to deadline - S us, then busy-wait")
    ap.add_argument("--startup-timeout", type=float, default=150.0)
    args = ap.parse_args(argv)
    print(json.dumps(run(args.seconds, args.split, args.rt_priority, args.spin_us,
                         args.startup_timeout), indent=2))


if __name__ == "__main__":
    main()
