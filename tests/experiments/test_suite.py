"""A shortened run of every experiment: files written, metrics finite, N3 below N1."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from experiments.cli import main
from experiments.settings import Settings
from experiments.suite import SuiteResult, run_suite
from services.operator_bridge.emulated_operator import CAREFUL, CARELESS


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> SuiteResult:
    settings = Settings(
        scale=0.2,
        identification_profile=replace(CAREFUL, lead_in=0.2),
        teleoperation_profile=replace(CARELESS, lead_in=0.2, pause_duration=(0.2, 0.3)),
        table1_scenes=("revolute_r30",),
        interaction_scenes=("revolute_r30",),
        jobs=1,
    )
    out = tmp_path_factory.mktemp("experiments")
    return run_suite({"table1", "free-motion", "interaction"}, settings, out)


def _finite(values: list[float | None]) -> bool:
    return all(v is None or math.isfinite(v) for v in values)


def test_files_are_written(suite: SuiteResult) -> None:
    out = suite.out_dir
    for name in ("table1.json", "free_motion.json", "interaction.json", "report.md",
                 "fig8_free_motion_paths.png", "fig9_free_motion_deviation.png",
                 "fig10_interaction_contact.png"):
        assert (out / name).stat().st_size > 100, name
    labels = list(suite.runs)
    assert len(labels) == 1 + 4 + 4
    for lab in labels:
        csv = out / "runs" / f"{lab}.csv"
        rrd = out / "runs" / f"{lab}.rrd"
        assert rrd.stat().st_size > 1000
        header = csv.read_text().splitlines()[0]
        assert header == "t,x,y,z,qx,qy,qz,qw,fx,fy,fz,mx,my,mz"
        assert len(csv.read_text().splitlines()) == suite.runs[lab].counters.steps + 1
    report = (out / "report.md").read_text()
    for section in ("Table I", "Free motion", "Interaction", "Set-up"):
        assert section in report


def test_metrics_are_finite(suite: SuiteResult) -> None:
    for r in suite.table1_rows:
        assert _finite([r.axis_error_deg, r.r_error_cm, r.h_error_mm_per_rad, r.peak_force_N])
    assert len(suite.free_rows) == 4
    for f in suite.free_rows:
        assert _finite([f.max_mm_truth, f.rms_mm_truth, f.max_mm_identified])
    assert len(suite.interaction_rows) == 4
    for c in suite.interaction_rows:
        assert _finite([c.force_peak_N, c.force_rms_N, c.moment_peak_Nm, c.moment_rms_Nm])
        assert c.force_peak_N >= c.force_rms_N > 0
    data = json.loads((suite.out_dir / "interaction.json").read_text())
    assert {row["controller"] for row in data["rows"]} == {"C1", "C2", "C3", "C4"}


def test_projection_beats_task_pd_in_free_motion(suite: SuiteResult) -> None:
    by = {r.controller: r for r in suite.free_rows}
    assert by["N3"].max_mm_truth < by["N1"].max_mm_truth
    assert by["N3"].rms_mm_truth < by["N1"].rms_mm_truth


def test_cli_registers_the_experiment_command() -> None:
    """`screwrail experiment ...` parses to the handler that `register` installs."""
    import argparse

    from experiments.cli import handle, register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["experiment", "free-motion", "--out", "x", "--seed", "3"])
    assert args.handler is handle
    assert (args.which, args.out, args.seed) == ("free-motion", Path("x"), 3)
    with pytest.raises(SystemExit):
        parser.parse_args(["experiment", "nonsense"])


def test_cli_main_needs_an_experiment() -> None:
    with pytest.raises(SystemExit):
        main([])


def test_recordings_verify_with_the_rerun_cli(suite: SuiteResult) -> None:
    import shutil
    import subprocess
    import sys

    rerun = Path(sys.executable).parent / "rerun"
    exe = str(rerun) if rerun.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("no rerun CLI in this environment")
    rrd = suite.out_dir / "runs" / "free_N3.rrd"
    done = subprocess.run([exe, "rrd", "verify", str(rrd)], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
