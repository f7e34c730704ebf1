"""`screwrail run summary`: listens to the whole scenario on the bus, prints progress, and
writes the summary (services.summary.core) when the scenario ends.

- progress: every ``--progress-every`` s of wall time one line: the task's phase
  (waiting / demonstrate+identify / constrained <mode> / ended), simulated time against
  wall time since the first step, and simulator steps per second of wall time;
- at the end (the simulator's final NodeStats, `screwrail.runtime.stack_end`), or after
  ``--timeout`` s of wall time, it waits ``--settle`` s for the other services' last
  stats, writes ``OUT/summary.json`` (last, after everything else it writes) and exits 0
  when the verdict passed, 1 when it failed, 2 when OUT is not writable (checked at
  start-up, before anything else), 3 when the scenario did not end within --timeout;
  stopped (SIGINT/SIGTERM) before the end, it writes nothing and exits 0.

It only listens (an observer: no re-enable requests, no commands), so the summary is the
same whatever the grouping of the services into processes or containers.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from experiments.scenes import ground_truth
from schemas import ConstraintEstimate, JointState, Message, TcpState, Wrench, all_keys_for
from screwrail.bus import Bus
from screwrail.demo.observer import Observer, PhaseData
from screwrail.runtime.config import add_common_arguments, node_config
from screwrail.runtime.environment import env, env_float, env_int
from screwrail.runtime.node import Node, stop_on_signals
from screwrail.runtime.scenarios import get_scenario
from screwrail.runtime.stack_end import watch_end
from services.simulator.mismatch import DEFAULT as DEFAULT_MISMATCH
from services.summary.core import Constrained, build, text

log = logging.getLogger(__name__)

SERVICE = "summary"
TCP_EVERY = 10  # [states] TCP samples kept for the deviation (100 Hz of simulated time)
EXIT_FAILED, EXIT_UNWRITABLE, EXIT_TIMEOUT = 1, 2, 3


class SummaryListener:
    """The Observer's collection (screwrail.demo.observer) + the constrained part."""

    def __init__(self, bus: Bus, robot: str, mode: str) -> None:
        self.data = PhaseData("task")
        self.observer = Observer(bus, robot, self.data, None, threading.Lock(), 0.0, mode)
        self.part = Constrained()
        self.estimate: ConstraintEstimate | None = None
        self.first_state_wall: float | None = None
        self._lock = threading.Lock()
        bus.subscribe(all_keys_for(robot), self.on_message)

    def on_message(self, key: str, msg: Message) -> None:
        with self._lock:
            if isinstance(msg, JointState) and self.first_state_wall is None:
                self.first_state_wall = time.monotonic()
            elif isinstance(msg, ConstraintEstimate):
                self.estimate = msg  # the newest one is the one in force
            elif self.estimate is None:
                return
            elif isinstance(msg, TcpState) and msg.answers_state_seq % TCP_EVERY == 0:
                if msg.stamp > self.estimate.stamp:
                    self.part.positions.append([float(v) for v in msg.pose.position])
            elif isinstance(msg, Wrench) and msg.stamp > self.estimate.stamp:
                self.part.force_peak_N = max(self.part.force_peak_N,
                                             float(np.linalg.norm(msg.force)))

    def progress(self, after_mode: str | None, wall0: float) -> str:
        with self._lock:
            est, first = self.estimate, self.first_state_wall
        d = self.data
        sim = d.stats.get("simulator", {})
        steps = max(d.last_state_seq, 0)
        if first is None:
            phase = "waiting for the first step"
        elif est is None:
            phase = "demonstrate + identify"
        else:
            phase = f"constrained ({after_mode})" if after_mode else "constraint in force"
        wall = time.monotonic() - (first or wall0)
        rate = steps / wall if first is not None and wall > 0 else 0.0
        return (f"progress: {phase}; simulated {d.last_stamp:6.2f} s in {wall:6.1f} s wall "
                f"({d.last_stamp / wall if wall > 0 else 0.0:.2f}x), {rate:6.0f} steps/s, "
                f"protective stops {d.count('protective_stop')}, sim steps "
                f"{sim.get('steps', steps)}")


def check_writable(out: Path) -> str | None:
    """Why `out` cannot take summary.json (None: it can)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot create {out}: {exc}"
    if not os.access(out, os.W_OK | os.X_OK):
        return (f"{out} is not writable by uid {os.getuid()} (owner uid {out.stat().st_uid}); "
                f"make the folder writable by uid {os.getuid()}")
    return None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO"))
    parser.add_argument("--seed", type=int, default=env_int("SCREWRAIL_SEED"))
    parser.add_argument("--out", type=Path, default=Path(env("SUMMARY_OUT")),
                        help="folder for summary.json (env SUMMARY_OUT)")
    parser.add_argument("--progress-every", type=float,
                        default=env_float("SUMMARY_PROGRESS_S"),
                        help="[s] wall time between progress lines (env SUMMARY_PROGRESS_S)")
    parser.add_argument("--timeout", type=float, default=env_float("SUMMARY_TIMEOUT_S"),
                        help="[s] wall time to wait for the scenario's end")
    parser.add_argument("--settle", type=float, default=1.0,
                        help="[s] after the end, for the other services' final stats")


def run(args: argparse.Namespace) -> int:
    """SIGINT/SIGTERM end the wait (never the writing of the summary)."""
    stop = threading.Event()
    with stop_on_signals(stop.set):
        return _run(args, stop)


def _run(args: argparse.Namespace, stop: threading.Event) -> int:
    out: Path = args.out
    why = check_writable(out)
    if why is not None:
        log.error("summary: %s", why)
        return EXIT_UNWRITABLE
    sc = get_scenario(args.scenario)
    if sc.end_s <= 0:
        log.warning("scenario %s has no end: the summary waits for --timeout (%.0f s)",
                    sc.name, args.timeout)
    after_mode = sc.follow_up.mode if sc.follow_up is not None else None
    scene = sc.get_scene()
    truth = ground_truth(scene, DEFAULT_MISMATCH)
    task = sc.make_task()
    travel = task.travel if task is not None else 0.0
    cfg = node_config(SERVICE, args)
    ended = threading.Event()
    wall0 = time.monotonic()
    with cfg.open_bus() as bus:
        listener = SummaryListener(bus, cfg.robot, sc.mode)
        watch_end(bus, cfg.robot, ended.set)
        node = Node(cfg, bus)  # NodeStats: "up" for the simulator's SIM_WAIT_FOR
        node.start_stats()
        log.info("summary: listening (scenario %s, end at %.1f s simulated)", sc.name, sc.end_s)
        next_line = time.monotonic() + args.progress_every
        while not ended.is_set() and not stop.is_set():
            if time.monotonic() - wall0 > args.timeout:
                break
            ended.wait(0.2)
            if time.monotonic() >= next_line:
                log.info("%s", listener.progress(after_mode, wall0))
                next_line += args.progress_every
        if ended.is_set():
            stop.wait(args.settle)
        node.stop()
        log.info("%s", listener.progress(after_mode, wall0).replace(
            "progress: ", "progress: ended; " if ended.is_set() else "progress: stopped; ", 1))
        with listener._lock, listener.observer._lock:
            summary = build(
                scenario=sc.name, description=sc.description, clock=cfg.clock, seed=args.seed,
                wall_s=time.monotonic() - wall0, data=listener.data, estimate=listener.estimate,
                truth=truth, travel=travel, part=listener.part, scene=scene.name,
                scene_description=scene.description, out=str(out / "summary.json"))
    if stop.is_set() and not ended.is_set():
        log.info("summary: stopped before the scenario's end: no summary written")
        return 0
    summary["ended"] = ended.is_set()
    path = out / "summary.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    tmp.replace(path)
    sys.stdout.write(text(summary) + "\n")
    sys.stdout.flush()
    if not ended.is_set():
        log.error("summary: the scenario did not end within %.0f s", args.timeout)
        return EXIT_TIMEOUT
    return 0 if summary["verdict"]["passed"] else EXIT_FAILED
