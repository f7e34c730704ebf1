"""`screwrail up` and the supervisor, over real processes (bounded waits, all killed)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from screwrail.runtime.supervisor import ProcessSpec, Supervisor

REPO = Path(__file__).resolve().parents[2]


def stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM (the launcher stops its children), bounded wait, then SIGKILL."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def up(tmp_path: Path, *args: str) -> tuple[int, str]:
    """`screwrail up ARGS` to its end (bounded); (exit code, its output)."""
    log = tmp_path / "up.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "screwrail.runtime.cli", "up", *args],
            cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
        )
        try:
            rc = proc.wait(timeout=240)
        finally:
            stop(proc)
    return rc, log.read_text()


def test_up_runs_the_compose_topology_until_the_simulator_is_done(tmp_path: Path) -> None:
    rrd = tmp_path / "stack.rrd"
    rc, text = up(tmp_path, "--steps", "600", "--scenario", "door_short", "--record", str(rrd))
    assert rc == 0, text[-4000:]
    assert "simulator stopped at step 600" in text
    assert "'lockstep_faults': 0" in text
    for name in ("router", "simulator", "controller", "reshaper", "identifier",
                 "operator_bridge", "emulated_operator", "telemetry"):
        assert f"started {name} " in text, name
        assert f"{name:<18s} restarts 0" in text, name
    assert "CRASHED" not in text
    assert rrd.stat().st_size > 1000, "telemetry wrote no recording"


def _script(tmp_path: Path, body: str) -> tuple[str, ...]:
    path = tmp_path / "child.py"
    path.write_text(body)
    return (sys.executable, str(path))


def test_crashed_service_is_reported_and_restarted(tmp_path: Path) -> None:
    marker = tmp_path / "ran_once"
    argv = _script(tmp_path, f"""
import pathlib, sys, time
m = pathlib.Path({str(marker)!r})
if not m.exists():
    m.write_text("x")
    sys.exit(3)          # first run crashes
time.sleep(60)           # second run stays up until stopped
""")
    sup = Supervisor([ProcessSpec("flaky", argv, {}, "on-failure")], backoff_s=(0.05,))
    sup.start()
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            sup.poll_once(time.monotonic())
            child = sup.children[0]
            if child.exit_codes and child.proc is not None:
                break
            time.sleep(0.05)
        report = sup.report()
        assert report.exit_codes["flaky"] == [3]
        assert report.restarts["flaky"] == 1
        assert sup.children[0].proc is not None and sup.children[0].proc.poll() is None
    finally:
        sup.stop_all()
    assert sup.children[0].proc is None
    assert sup.report().exit_codes["flaky"][-1] == -signal.SIGTERM


def test_supervisor_gives_up_after_repeated_crashes(tmp_path: Path) -> None:
    argv = _script(tmp_path, "import sys; sys.exit(5)\n")
    sup = Supervisor([ProcessSpec("broken", argv, {}, "on-failure")], backoff_s=(0.01,),
                     max_restarts=2)
    sup.start()
    try:
        deadline = time.monotonic() + 30
        while not sup.children[0].gave_up and time.monotonic() < deadline:
            sup.poll_once(time.monotonic())
            time.sleep(0.02)
    finally:
        sup.stop_all()
    report = sup.report()
    assert report.gave_up == ("broken",)
    assert report.exit_codes["broken"] == [5, 5, 5]


def test_sigterm_stops_the_whole_stack(tmp_path: Path, procs: Any) -> None:
    log = tmp_path / "up.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "screwrail.runtime.cli", "up", "--without",
             "emulated_operator", "--without", "operator_bridge", "--without", "identifier",
             "--without", "reshaper"],
            cwd=REPO, stdout=out, stderr=subprocess.STDOUT,
        )
        try:
            deadline = time.monotonic() + 120
            while "started controller" not in log.read_text() and time.monotonic() < deadline:
                assert proc.poll() is None, log.read_text()[-3000:]
                time.sleep(0.2)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(timeout=60)
        finally:
            stop(proc)
    text = log.read_text()
    assert rc == 0, text[-3000:]
    assert "stack stopped (signal)" in text
    assert "did not stop" not in text


def test_without_drops_the_service_from_the_simulators_wait_list() -> None:
    import argparse

    from screwrail.runtime.compose import COMPOSE_FILE
    from screwrail.runtime.launcher import build

    def wait_list(without: list[str]) -> list[str]:
        args = argparse.Namespace(scenario="door_short", clock="lockstep", record=None,
                                  duration=None, steps=0, seed=0, mode=None, port=0,
                                  operator_port=0, compose_file=COMPOSE_FILE, without=without)
        procs, _ = build(args)
        sim = next(p for p in procs if p.name == "simulator")
        return sim.env["SIM_WAIT_FOR"].split(",")

    full = wait_list([])
    assert "identifier" in full and "operator_bridge" in full
    dropped = wait_list(["identifier", "operator_bridge"])
    assert dropped == [s for s in full if s not in ("identifier", "operator_bridge")]


def test_up_without_a_waited_for_service_still_steps(tmp_path: Path) -> None:
    """The simulator waits (SIM_WAIT_FOR) only for services that are started."""
    rc, text = up(tmp_path, "--steps", "200", "--scenario", "door_short", "--without",
                  "identifier")
    assert rc == 0, text[-4000:]
    assert "simulator stopped at step 200" in text, text[-4000:]
    assert "started identifier" not in text
