"""`screwrail up --clock realtime`: the co-located grouping by default, with access control on.

The stack runs as a user starts it (its own router, the run's credentials); the controller's
stage runs in the simulator's process (no controller process), and the stack ends by itself
after the steps asked for. The loop's timing is measured by bench/loop.py, not here."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_realtime_up_hosts_the_controller_in_the_simulator_and_ends(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "SCREWRAIL_ACCESS_CONTROL"}
    res = subprocess.run(
        [sys.executable, "-m", "screwrail.cli", "up", "--clock", "realtime",
         "--scenario", "door_free", "--steps", "3000", "--out", str(tmp_path)],
        cwd=tmp_path, env={**env, "PYTHONPATH": str(REPO)}, capture_output=True, text=True,
        timeout=240)
    log = res.stdout + res.stderr
    assert res.returncode == 0, log[-4000:]
    assert "run simulator --host controller" in log, log[-4000:]
    assert "started controller" not in log, "a controller process was started"
    assert "hosting controller" in log, log[-4000:]
    assert "simulator finished (exit 0)" in log, log[-4000:]


def test_realtime_up_runs_the_whole_door_task_and_ends_by_itself(tmp_path: Path) -> None:
    """The default scenario (the whole door task: demonstrate, identify, constrained closing)
    in real time: the operator streams the task sequence at 50 Hz of wall time, and at the
    scenario's end every service exits by itself, the emulated operator too (its connection
    ends after its own clock passed the end). The exit code is the summary's verdict: 0
    passed, 1 failed. Whether it passes depends on the loop's timing on this machine (a
    watchdog trip holds the arm: bench/loop.py measures that), so only the end is asserted."""
    res = subprocess.run(
        [sys.executable, "-m", "screwrail.cli", "up", "--clock", "realtime",
         "--port", "0", "--operator-port", "0", "--out", str(tmp_path)],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True,
        text=True, timeout=300)
    log = res.stdout + res.stderr
    assert res.returncode in (0, 1), log[-4000:]
    assert "emulated operator: the scenario ended" in log, log[-4000:]
    assert "realtime streaming needs a scenario with a task" not in log
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scenario"] == "door_task" and summary["ended"], summary
    assert res.returncode == (0 if summary["verdict"]["passed"] else 1), summary["verdict"]
    loop = summary["realtime_loop"]  # the loop's own figures, as bench/loop.py names them
    assert loop["periods"] >= 14_000 and 0.0 <= loop["on_time_fraction"] <= 1.0, loop
    assert "real-time loop (" in log
    for service in ("router", "simulator", "reshaper", "identifier", "operator_bridge",
                    "emulated_operator"):
        assert re.search(rf"{service}\s+restarts 0, exit codes \[0\]", log), (service, log[-3000:])
