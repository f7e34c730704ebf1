"""The real-time 1 kHz loop over Zenoh with every service running, and its floors, in one run.

Starts `screwrail up --clock realtime` (router, simulator, controller, reshaper, identifier,
operator bridge, emulated operator; free loopback ports), re-enables the arm whenever a stall
trips it, and measures while it runs:

- stack: state -> torque round trip: at this (observer) process, arrival of TorqueCommand
  answering state k minus arrival of JointState k (the controller's whole turn: router ->
  controller -> decode, control law, encode -> router; the observer's own delivery latency
  appears in both arrivals and mostly cancels); the simulator's deadline misses (its
  ``overruns`` counter, see below) per tick, from its NodeStats, over the same window, with
  its wake-late and per-tick work histograms (``rt.*``); watchdog trips.
- floors, same run, the stack still running: a bare Python loop keeping 1 ms deadlines with
  the simulator's own clock class (`services.simulator.rtclock.DeadlineClock`, no work between
  ticks: the same miss rule by the same code, the same spin and priority settings; its own
  process, alongside the stack during the stack window); a bare Zenoh ping-pong between two
  Python processes through the same router (callbacks, express; and the same with both sides
  polling a FIFO channel; and with a computing Python thread in the pong process, at the
  default and at a 0.1 ms GIL switch interval); raw UDP ping-pong between two Python
  processes on loopback.

Deadline miss (docs/performance.md): tick k is missed when the loop comes to wait for
deadline t0 + k·1 ms and finds it already passed (wake-up latency + the previous tick's work
exceeded the period).

    .venv/bin/python -m bench.loop [--seconds 10] [--pings 3000] [--loop-only]
        [--switch-interval 1e-4] [--rt-priority N [--rt-services router,controller]]
        [--nice N] [--spin-us S] [--commands poll|callback]

``--rt-priority N``: the simulator runs at SCHED_FIFO N (its ``--rt-priority``, every thread)
and so does the bare timer loop; ``--rt-services``: these services too (started by this
bench, not by `screwrail up`), and then this observer and the ping-pong floors as well;
``--nice N``: the simulator and the bare loop at nice N instead (normal scheduling).
Prints one JSON object (times in ms; histograms in µs buckets). Aims: stack
round-trip p50 <= 1.5x the Zenoh ping-pong's; deadline-miss rate <= 1.5x the bare loop's.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from schemas import JointState, Message, NodeStats, TorqueCommand
from screwrail.bus import ZenohBus, ZenohSettings
from screwrail.runtime.enable import request_enable
from services.simulator.rtclock import set_realtime_priority

REPO = Path(__file__).resolve().parents[1]
ROBOT = "indy7"

TIMER_LOOP = r"""
import json, sys
from services.simulator.rtclock import ClockSettings, DeadlineClock, apply_scheduling
n, spin_s, prio, nice = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
settings = ClockSettings(spin_s=spin_s, rt_priority=prio, nice=nice)
sched = apply_scheduling(settings)  # as the simulator does
clock = DeadlineClock(settings)
clock.start()
for _ in range(n):
    clock.wait()  # no work: the floor of the simulator's loop, same clock, same miss rule
print(json.dumps({"steps": clock.ticks, "misses": clock.misses, "resyncs": clock.resyncs,
                  "scheduling": sched, "hist": clock.counters()}))
"""

ZENOH_PONG = r"""
import json, sys, threading, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"client"')
cfg.insert_json5("scouting/multicast/enabled", "false")
cfg.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(cfg)
pub = s.declare_publisher("bench/pong", express=True, priority=zenoh.Priority.REAL_TIME)
if float(sys.argv[4]) > 0:
    sys.setswitchinterval(float(sys.argv[4]))
import os  # explicit policy: a FIFO parent's is inherited
os.sched_setscheduler(0, os.SCHED_FIFO if int(sys.argv[5]) > 0 else os.SCHED_OTHER,
                      os.sched_param(int(sys.argv[5])))
if sys.argv[3] == "busy":  # a Python thread that computes, like a node's control step
    def spin():
        x = 0
        while True:
            x = (x + 1) % 1000003
    threading.Thread(target=spin, daemon=True).start()
if sys.argv[2] == "callback":
    sub = s.declare_subscriber("bench/ping", lambda smp: pub.put(smp.payload.to_bytes()))
    print("ready", flush=True)
    sys.stdin.read()
else:  # polling: the default FIFO channel, received on this (main) thread
    sub = s.declare_subscriber("bench/ping")
    print("ready", flush=True)
    while True:
        smp = sub.recv()
        if smp.payload.to_bytes() == b"stop":
            break
        pub.put(smp.payload.to_bytes())
"""

UDP_PONG = r"""
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    data, addr = s.recvfrom(2048)
    if data == b"stop":
        break
    s.sendto(data, addr)
"""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stats_ms(samples_s: list[float] | np.ndarray) -> dict[str, float]:
    a = np.asarray(samples_s, dtype=np.float64) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "p50": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


class Watch:
    """Arrival times of states and of the commands answering them; simulator NodeStats."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.recording = False
        self.state_t: dict[int, float] = {}
        self.rtt: list[float] = []
        self.states_seen = 0
        self.sim_stats: NodeStats | None = None
        self.last_status = ""

    def __call__(self, key: str, msg: Message) -> None:
        now = time.perf_counter()
        with self.lock:
            if isinstance(msg, JointState):
                self.last_status = msg.status
                if self.recording and msg.seq not in self.state_t:
                    self.state_t[msg.seq] = now
                    self.states_seen += 1
            elif isinstance(msg, TorqueCommand):
                t0 = self.state_t.pop(msg.answers_state_seq, None)
                if t0 is not None:
                    self.rtt.append(now - t0)
                if len(self.state_t) > 5000:
                    for k in sorted(self.state_t)[:2500]:
                        del self.state_t[k]
            elif isinstance(msg, NodeStats) and msg.service == "simulator":
                self.sim_stats = msg


def sim_counters(w: Watch, timeout: float = 5.0) -> dict[str, int]:
    """The next simulator NodeStats (published at 1 Hz) after now."""
    with w.lock:
        old = w.sim_stats
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with w.lock:
            if w.sim_stats is not None and w.sim_stats is not old:
                return dict(w.sim_stats.counters)
        time.sleep(0.05)
    raise TimeoutError("no simulator NodeStats")


def zenoh_ping_pong(endpoint: str, n: int, style: str = "callback", busy: bool = False,
                    switch_interval: float = 0.0, priority: int = 0) -> dict[str, float]:
    """Round trips ping -> pong process -> ping through the router; `style` callback (a
    Zenoh thread runs Python, as in the nodes) or polling (FIFO channel, recv on the main
    thread) on both sides; `busy`: the pong process also runs a Python thread that computes
    (holds the GIL), with `switch_interval` [s] (sys.setswitchinterval; 0 = default 5 ms)."""
    import zenoh

    pong = subprocess.Popen([sys.executable, "-c", ZENOH_PONG, endpoint, style,
                             "busy" if busy else "idle", str(switch_interval), str(priority)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert pong.stdout is not None
        pong.stdout.readline()
        cfg = ZenohSettings(connect=(endpoint,)).to_config()
        s = zenoh.open(cfg)
        got = threading.Event()
        sub: Any
        if style == "callback":
            sub = s.declare_subscriber("bench/pong", lambda smp: got.set())
        else:
            sub = s.declare_subscriber("bench/pong")
        pub = s.declare_publisher("bench/ping", express=True, priority=zenoh.Priority.REAL_TIME)
        time.sleep(0.5)
        out = []
        for i in range(n + 50):
            got.clear()
            t0 = time.perf_counter()
            pub.put(b"x" * 200)
            if style == "callback":
                if not got.wait(1.0):
                    continue
            else:
                sub.recv()
            if i >= 50:
                out.append(time.perf_counter() - t0)
            time.sleep(0.001)
        pub.put(b"stop")
        sub.undeclare()
        s.close()
        return stats_ms(out)
    finally:
        pong.kill()
        pong.wait(5)


def udp_ping_pong(n: int) -> dict[str, float]:
    pong = subprocess.Popen([sys.executable, "-c", UDP_PONG], stdout=subprocess.PIPE, text=True)
    try:
        assert pong.stdout is not None
        port = int(pong.stdout.readline())
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.settimeout(1.0)
        out = []
        for i in range(n + 50):
            t0 = time.perf_counter()
            s.sendto(b"x" * 200, ("127.0.0.1", port))
            try:
                s.recvfrom(2048)
            except TimeoutError:
                continue
            if i >= 50:
                out.append(time.perf_counter() - t0)
            time.sleep(0.001)
        s.sendto(b"stop", ("127.0.0.1", port))
        return stats_ms(out)
    finally:
        pong.kill()
        pong.wait(5)


LOOP_ONLY = ("reshaper", "identifier", "operator_bridge", "emulated_operator")


WITH_INTERVAL = (
    "import os, sys; si = float(sys.argv.pop(1)); prio = int(sys.argv.pop(1))\n"
    "if si > 0: sys.setswitchinterval(si)\n"
    "os.sched_setscheduler(0, os.SCHED_FIFO if prio > 0 else os.SCHED_OTHER, "
    "os.sched_param(prio))  # explicit: a FIFO parent's policy is inherited\n"
    "from screwrail.runtime.cli import main; sys.exit(main())"
)
"""A service process with sys.setswitchinterval and SCHED_FIFO (set on the main thread before
anything starts, so every thread of the process inherits it)."""


def spawn_stack(ep: str, oport: int, loop_only: bool, switch_interval: float,
                env: dict[str, str], rt_services: tuple[str, ...] = (),
                rt_priority: int = 0) -> list[subprocess.Popen[bytes]]:
    """The `screwrail up` topology, each process with sys.setswitchinterval(switch_interval)
    and the services named in `rt_services` at SCHED_FIFO `rt_priority` (the router first;
    it is procs[0], so the wait-for-router logic is the same)."""
    common = ["--connect", ep, "--clock", "realtime"]
    scenario = ["--scenario", "door_free"]
    services: list[list[str]] = [
        ["run", "router", "--listen", ep],
        ["run", "simulator", *common, *scenario],
        ["run", "controller", *common],
    ]
    if not loop_only:
        services += [
            ["run", "reshaper", *common], ["run", "identifier", *common],
            ["run", "operator_bridge", *common, "--port", str(oport)],
            ["run", "emulated_operator", "--port", str(oport), "--clock", "realtime",
             *scenario],
        ]
    return [subprocess.Popen([sys.executable, "-c", WITH_INTERVAL, str(switch_interval),
                              str(rt_priority if a[1] in rt_services else 0), *a],
                             cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
            for a in services]


def hist_summary(counters: dict[str, int], prefix: str) -> dict[str, Any]:
    """A DeadlineClock histogram from counters (rt.wake_late / rt.work, see
    services/simulator/rtclock.py): fraction of ticks per bucket and the bucket holding the
    p50 / p99 ("<= edge" in µs)."""
    items = [(k[len(prefix) + 1:], v) for k, v in counters.items() if k.startswith(prefix + ".")]
    total = sum(v for _, v in items)
    if total == 0:
        return {"n": 0}
    out: dict[str, Any] = {"n": total}
    acc = 0
    for q in (0.5, 0.99):
        acc = 0
        for name, v in items:
            acc += v
            if acc >= q * total:
                out[f"p{round(q * 100)}_bucket"] = name
                break
    out["fractions"] = {name: round(v / total, 4) for name, v in items}
    return out


def diff(c1: dict[str, int], c0: dict[str, int], prefix: str) -> dict[str, int]:
    return {k: v - c0.get(k, 0) for k, v in c1.items() if k.startswith(prefix)}


def run(seconds: float, pings: int, startup_timeout: float, loop_only: bool = False,
        switch_interval: float = 0.0, rt_priority: int = 0, spin_us: float = 0.0,
        commands: str = "poll", rt_services: tuple[str, ...] = (),
        nice: int = 0) -> dict[str, Any]:
    zport, oport = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    load0 = os.getloadavg()
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "SIM_RT_PRIORITY": str(rt_priority),
           "SIM_RT_SPIN_US": str(spin_us), "SIM_RT_COMMANDS": commands,
           "SIM_RT_NICE": str(nice),
           # this observer logs in without credentials, so `screwrail up` runs without access
           # control here (as every figure of this bench was measured)
           "SCREWRAIL_ACCESS_CONTROL": "off"}
    if rt_services:
        # the observer (this process: arrival times, the ping side of the floors) and the
        # pong processes run at the same priority as the services it compares
        set_realtime_priority(rt_priority, whole_process=True)
    if switch_interval > 0 or rt_services:
        procs = spawn_stack(ep, oport, loop_only, switch_interval, env, rt_services,
                            rt_priority)
    else:
        procs = [subprocess.Popen(
            [sys.executable, "-m", "screwrail.runtime.cli", "up", "--clock", "realtime",
             "--scenario", "door_free", "--port", str(zport), "--operator-port", str(oport),
             # a bound only (this bench stops the stack); the floors after the window need
             # its router, and take minutes at high load
             "--duration", str(startup_timeout + seconds + 1800),
             *(a for s in (LOOP_ONLY if loop_only else ()) for a in ("--without", s))],
            cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)]
    up = procs[0]
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                bus = ZenohBus(ZenohSettings(connect=(ep,), connect_timeout_s=2.0))
                break
            except ConnectionError:
                if time.monotonic() > deadline or up.poll() is not None:
                    raise
        with bus:
            w = Watch()
            for k in ("state/joint", "cmd/torque", "stats/simulator"):
                bus.subscribe(f"screwrail/{ROBOT}/{k}", w)
            seq = 0
            t_end = time.monotonic() + startup_timeout
            while time.monotonic() < t_end:  # until the arm runs ok
                with w.lock:
                    ok = w.last_status == "ok"
                if ok:
                    break
                request_enable(bus, ROBOT, "N1", seq)
                seq += 1
                time.sleep(0.5)
            else:
                raise TimeoutError("the stack never ran ok")
            time.sleep(1.0)
            c0 = sim_counters(w)
            timer = subprocess.Popen([sys.executable, "-c", TIMER_LOOP, str(int(seconds * 1000)),
                                      str(spin_us * 1e-6), str(rt_priority), str(nice)],
                                     cwd=REPO, stdout=subprocess.PIPE, text=True)
            with w.lock:
                w.recording = True
            t_stop = time.monotonic() + seconds
            while time.monotonic() < t_stop:
                with w.lock:
                    held = w.last_status != "ok"
                if held:
                    request_enable(bus, ROBOT, "N1", seq)
                    seq += 1
                time.sleep(0.5)
            with w.lock:
                w.recording = False
                rtt = list(w.rtt)
                seen = w.states_seen
            c1 = sim_counters(w)
            out_timer, _ = timer.communicate(timeout=seconds * 10 + 60)
            tl = json.loads(out_timer)
            steps = c1.get("steps", 0) - c0.get("steps", 0)
            overruns = c1.get("overruns", 0) - c0.get("overruns", 0)
            fifo = rt_priority if rt_services else 0
            zen = zenoh_ping_pong(ep, pings, priority=fifo)
            zen_poll = zenoh_ping_pong(ep, pings, "polling", priority=fifo)
            zen_busy = zenoh_ping_pong(ep, pings // 3, busy=True)
            zen_busy_si = zenoh_ping_pong(ep, pings // 3, busy=True, switch_interval=1e-4)
            udp = udp_ping_pong(pings)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, 9)
                    p.wait(10)
    rt = stats_ms(rtt)
    miss = overruns / steps if steps else float("nan")
    timer_miss = tl["misses"] / tl["steps"]
    load1 = os.getloadavg()
    return {
        "stack": {
            "round_trip_ms": rt,
            "answered_fraction": len(rtt) / seen if seen else float("nan"),
            "realtime_loop": {
                "steps": steps, "overruns": overruns, "miss_rate": miss,
                "resyncs": c1.get("resyncs", 0) - c0.get("resyncs", 0),
                "watchdog_trips": c1.get("watchdog_trips", 0) - c0.get("watchdog_trips", 0),
                "stale_commands": c1.get("stale_commands", 0) - c0.get("stale_commands", 0),
                "window_s": seconds,
                "scheduling": "SCHED_FIFO" if c1.get("rt.fifo") else f"normal, nice {nice}",
                "commands": commands,
                "wake_late_us": hist_summary(diff(c1, c0, "rt.wake_late"), "rt.wake_late"),
                "work_us": hist_summary(diff(c1, c0, "rt.work"), "rt.work"),
            },
        },
        "floors": {
            "zenoh_ping_pong_ms": zen,
            "zenoh_ping_pong_polling_ms": zen_poll,
            "zenoh_ping_pong_busy_peer_ms": zen_busy,
            "zenoh_ping_pong_busy_peer_switch_0.1ms_ms": zen_busy_si,
            "timer_loop": {"steps": tl["steps"], "misses": tl["misses"],
                           "miss_rate": timer_miss, "resyncs": tl["resyncs"],
                           "scheduling": tl["scheduling"],
                           "wake_late_us": hist_summary(tl["hist"], "rt.wake_late"),
                           "work_us": hist_summary(tl["hist"], "rt.work")},
            "udp_ping_pong_ms": udp,
        },
        "ratios": {
            "round_trip_p50_vs_zenoh_p50": rt.get("p50", float("nan")) / zen["p50"],
            "round_trip_p99_vs_zenoh_p99": rt.get("p99", float("nan")) / zen["p99"],
            "miss_rate_vs_timer_loop": miss / timer_miss if timer_miss else float("inf"),
        },
        "aims": {"round_trip_p50_within_1.5x": rt.get("p50", 1e9) <= 1.5 * zen["p50"],
                 "miss_rate_within_1.5x": miss <= 1.5 * timer_miss},
        "services": "router, simulator, controller" if loop_only else "all (7 processes)",
        "switch_interval_s": switch_interval or sys.getswitchinterval(),
        "rt_priority": rt_priority, "nice": nice, "spin_us": spin_us,
        "rt_services": list(rt_services),
        "machine": {"cpus": os.cpu_count(), "loadavg_1min": os.getloadavg()[0],
                    "loadavg_at_start": load0, "loadavg_after_window": load1},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="stack measurement window")
    ap.add_argument("--pings", type=int, default=3000, help="round trips per floor")
    ap.add_argument("--startup-timeout", type=float, default=150.0)
    ap.add_argument("--loop-only", action="store_true",
                    help="only router, simulator and controller (where the process count goes)")
    ap.add_argument("--switch-interval", type=float, default=0.0,
                    help="start every service with sys.setswitchinterval(S) (0: default "
                    "5 ms, via `screwrail up`)")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="SCHED_FIFO priority of the simulator's loop thread AND of the bare "
                    "timer loop (0: normal scheduling)")
    ap.add_argument("--nice", type=int, default=0,
                    help="without --rt-priority: nice value of the simulator (every thread) "
                    "AND of the bare timer loop")
    ap.add_argument("--spin-us", type=float, default=0.0,
                    help="both loops sleep to deadline - S us, then busy-wait")
    ap.add_argument("--commands", choices=("poll", "callback"), default="poll",
                    help="how the simulator reads torque commands in real time")
    ap.add_argument("--rt-services", default="",
                    help="comma-separated services (e.g. router,controller) started at SCHED_FIFO "
                    "--rt-priority too (then this observer and the ping-pong floors run at it "
                    "as well); the simulator takes --rt-priority itself")
    args = ap.parse_args()
    rt_services = tuple(x.strip() for x in args.rt_services.split(",") if x.strip())
    if rt_services and args.rt_priority <= 0:
        ap.error("--rt-services needs --rt-priority > 0")
    print(json.dumps(run(args.seconds, args.pings, args.startup_timeout, args.loop_only,
                         args.switch_interval, args.rt_priority, args.spin_us, args.commands,
                         rt_services, args.nice), indent=2))


if __name__ == "__main__":
    main()
