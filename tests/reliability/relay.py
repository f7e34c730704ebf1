"""A fault-injecting relay between the simulator and the controller (a test tool, run as a
process: ``python tests/reliability/relay.py --connect EP --sim-robot A --ctl-robot B ...``).

The simulator runs with ``--robot A``, the controller with ``--robot B``; the relay forwards,
as raw bytes (no decoding, like a network would):
  screwrail/A/state/{joint,wrench}  ->  screwrail/B/state/...   (down: states)
  screwrail/B/cmd/torque            ->  screwrail/A/cmd/torque  (up: commands)
Faults come from a JSON control file the test rewrites while running (polled every 20 ms):
  {"up_delay_ms": 0, "down_delay_ms": 0, "up_drop": 0.0, "down_drop": 0.0, "hold": false}
``hold`` buffers everything until released (a latency spike). Counters are written to
``--stats`` (JSON) every 100 ms: forwarded/dropped per direction.

Without delay or hold a sample is forwarded from Zenoh's callback itself (no hand-over to
the sender thread: a thread switch costs up to the interpreter's switch interval, 5 ms by
default, per hop; `sys.setswitchinterval` shortens it for the delayed path), so the relay
adds one Python callback per hop, like a node does.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import random
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--sim-robot", required=True)
    ap.add_argument("--ctl-robot", required=True)
    ap.add_argument("--control", type=Path, required=True)
    ap.add_argument("--stats", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sys.setswitchinterval(2e-4)
    rng = random.Random(args.seed)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([args.connect]))
    session = zenoh.open(cfg)
    params: dict[str, Any] = {}
    lock = threading.Condition()
    queue: list[tuple[float, int, str, bytes]] = []
    counters = {"up_forwarded": 0, "up_dropped": 0, "down_forwarded": 0, "down_dropped": 0}
    order = [0]
    stop = threading.Event()
    pubs: dict[str, Any] = {}

    def publisher(key: str) -> Any:
        if key not in pubs:
            pubs[key] = session.declare_publisher(
                key, express=True, priority=zenoh.Priority.REAL_TIME,
                congestion_control=zenoh.CongestionControl.BLOCK)
        return pubs[key]

    def on_sample(direction: str, out_key: str) -> Any:
        pub = publisher(out_key)

        def cb(sample: Any) -> None:
            payload = sample.payload.to_bytes()
            with lock:
                if rng.random() < float(params.get(f"{direction}_drop", 0.0)):
                    counters[f"{direction}_dropped"] += 1
                    return
                delay = float(params.get(f"{direction}_delay_ms", 0)) / 1e3
                counters[f"{direction}_forwarded"] += 1
                direct = delay <= 0 and not params.get("hold") and not queue
                if not direct:
                    order[0] += 1
                    heapq.heappush(queue, (time.monotonic() + delay, order[0], out_key,
                                           payload))
                    lock.notify()
            if direct:  # the fast path: forward now, from this callback
                pub.put(payload)
        return cb

    subs = []
    for leaf in ("joint", "wrench"):
        subs.append(session.declare_subscriber(
            f"screwrail/{args.sim_robot}/state/{leaf}",
            on_sample("down", f"screwrail/{args.ctl_robot}/state/{leaf}")))
    subs.append(session.declare_subscriber(
        f"screwrail/{args.ctl_robot}/cmd/torque",
        on_sample("up", f"screwrail/{args.sim_robot}/cmd/torque")))

    def sender() -> None:
        while not stop.is_set():
            with lock:
                while not stop.is_set() and (
                        not queue or params.get("hold") or queue[0][0] > time.monotonic()):
                    wait = 0.01 if not queue or params.get("hold") else (
                        queue[0][0] - time.monotonic())
                    lock.wait(max(0.0, min(wait, 0.01)))
                if stop.is_set():
                    return
                _, _, key, payload = heapq.heappop(queue)
            publisher(key).put(payload)

    def control() -> None:
        mtime = 0.0
        last_stats = 0.0
        while not stop.wait(0.02):
            try:
                m = os.stat(args.control).st_mtime
                if m != mtime:
                    new = json.loads(args.control.read_text())
                    with lock:
                        params.clear()
                        params.update(new)
                        lock.notify()
                    mtime = m
            except (OSError, ValueError):
                pass
            now = time.monotonic()
            if now - last_stats > 0.1:
                last_stats = now
                with lock:
                    text = json.dumps({**counters, "params": params})
                tmp = args.stats.with_suffix(".tmp")
                tmp.write_text(text)
                tmp.replace(args.stats)

    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    threads = [threading.Thread(target=f, daemon=True) for f in (sender, control)]
    for t in threads:
        t.start()
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    for s in subs:
        s.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
