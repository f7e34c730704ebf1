"""Lock-step over Zenoh: steps/s and per-step period, paced and unpaced, vs in process.

Runs (on loopback, free ports) a router + simulator + controller ("loop"), and the full chain
(+ reshaper, operator bridge, emulated operator), as separate processes; the simulator runs a
fixed number of steps; the period of each step is measured from the arrival times of its
JointState at an observer. Baseline in the same run: the same cores composed in one process
(screwrail.runtime.inprocess). Prints JSON.

    .venv/bin/python -m bench.lockstep [--steps 3000]   (as a module: bench/se3.py would
    shadow the se3 package if run as a script)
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

import numpy as np

from schemas import JointState, Message
from screwrail.bus import ZenohBus
from screwrail.runtime.inprocess import run_inprocess

REPO = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _spawn(args: list[str], env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "screwrail.runtime.cli", *args], cwd=REPO,
                            env={**os.environ, **env}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


def run_stack(steps: int, pace: bool, chain: bool) -> dict[str, float]:
    zport, oport = _port(), _port()
    ep = f"tcp/127.0.0.1:{zport}"
    env = {"SCREWRAIL_SCENARIO": "door_short", "OPERATOR_PORT": str(oport),
           "SCREWRAIL_TICK_EVERY": "20" if chain else "0"}
    arrivals: dict[int, float] = {}
    lock = threading.Lock()

    def cb(key: str, msg: Message) -> None:
        if isinstance(msg, JointState):
            with lock:
                arrivals.setdefault(msg.seq, time.perf_counter())

    procs = [_spawn(["run", "router", "--listen", ep], env)]
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", zport)) == 0:
                    break
            time.sleep(0.05)
        with ZenohBus.connect(ep) as bus:
            bus.subscribe("screwrail/indy7/state/joint", cb)
            procs.append(_spawn(["run", "controller", "--connect", ep], env))
            if chain:
                procs.append(_spawn(["run", "reshaper", "--connect", ep], env))
                procs.append(_spawn(["run", "operator_bridge", "--connect", ep], env))
                procs.append(_spawn(["run", "emulated_operator"], env))
            sim_args = ["run", "simulator", "--connect", ep, "--max-steps", str(steps)]
            sim = _spawn([*sim_args, *([] if pace else ["--no-pace"])], env)
            procs.append(sim)
            sim.wait(timeout=600)
            time.sleep(0.2)
    finally:
        _stop(procs)
    with lock:
        t = np.array([arrivals[k] for k in sorted(arrivals) if k >= 100])  # skip start-up
    period = np.diff(t) * 1e6
    return {
        "steps_per_s": float((len(t) - 1) / (t[-1] - t[0])),
        "period_p50_us": float(np.median(period)),
        "period_p99_us": float(np.percentile(period, 99)),
        "period_max_us": float(period.max()),
        "steps_measured": int(len(t)),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    t0 = time.perf_counter()
    run_inprocess("door_short", args.steps)
    inproc = args.steps / (time.perf_counter() - t0)
    out = {
        "baseline_inprocess_steps_per_s": inproc,
        "loop_unpaced": run_stack(args.steps, pace=False, chain=False),
        "loop_paced": run_stack(args.steps, pace=True, chain=False),
        "chain_unpaced": run_stack(args.steps, pace=False, chain=True),
        "chain_paced": run_stack(args.steps, pace=True, chain=True),
        "cpu_count": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
