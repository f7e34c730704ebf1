"""`screwrail up --clock realtime`: the co-located grouping by default, with access control on.

The stack runs as a user starts it (its own router, the run's credentials); the controller's
stage runs in the simulator's process (no controller process), and the stack ends by itself
after the steps asked for. The loop's timing is measured by bench/loop.py, not here."""

from __future__ import annotations

import os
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
