"""The experiment suite: Table I as documented (all eight fixtures, full length, 2 worker
processes) against docs/experiments.md's results, and a shortened run of every experiment
(files written, metrics finite and within the documented figures plus stated margins).

Both are lock-step runs: deterministic on one machine. The margins cover other CPUs and BLAS
builds (the last bits of a fit) and the shortened tasks; they are far tighter than the
paper's errors, so a regression (e.g. the grasp's compliance no longer corrected: axis
0.11 deg, the 30 cm door typed helical) fails.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from experiments.cli import main
from experiments.settings import TABLE1_SCENES, Settings
from experiments.suite import SuiteResult, run_suite
from services.operator_bridge.emulated_operator import CAREFUL, CARELESS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]

# Table I, docs/experiments.md (seed 0, full settings): all eight types right, axis error
# <= 0.002 deg, radius error <= 0.009 mm, lead error <= 0.03 mm/rev.
T1_AXIS_MAX_DEG = 0.005
"""Documented 0.002 deg + 0.003 deg margin."""
T1_RADIUS_MAX_MM = 0.02
"""Documented 0.009 mm + 0.011 mm margin."""
T1_LEAD_MAX_MM_PER_REV = 0.06
"""Documented 0.03 mm/rev + 0.03 mm/rev margin."""
# Free motion, door, docs/experiments.md (full length): N3 = N4 max 0.3 mm, RMS 0.1 mm; the
# shortened run below measures 0.23 / 0.09 mm (N1 5.2 mm: a shorter, slower motion).
N3_MAX_MM = 0.5
"""Documented 0.3 mm + 0.2 mm margin (another task length: another worst moment)."""
N3_RMS_MM = 0.2
"""Documented 0.1 mm + 0.1 mm margin."""
# Interaction, door, docs/experiments.md: C4 peak |f| 1.6 N (1.6-3.1 N over the fixtures),
# no protective stop; the shortened run measures 1.6 N (C3 7.8 N).
C4_PEAK_MAX_N = 3.0
"""Documented 1.6 N on the door + 1.4 N margin (still below the 3.1 N of the valve)."""


@pytest.fixture(scope="module")
def table_one(tmp_path_factory: pytest.TempPathFactory) -> SuiteResult:
    """Table I exactly as documented: default settings (seed 0, careful operator, every
    fixture at full length), 2 worker processes; no per-run files (they are tested below)."""
    settings = Settings(jobs=2, rrd=False, csv=False)
    return run_suite({"table1"}, settings, tmp_path_factory.mktemp("table1"))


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
    labels = [lab for lab in suite.runs if "/" not in lab]  # the headline's write no files
    assert len(labels) == 1 + 4 + 5
    assert len(suite.runs) - len(labels) == 5 + 3 * 3  # headline: C1-C4, N3; 3 seeds N1/N3/N4
    for lab in labels:
        csv = out / "runs" / f"{lab}.csv"
        rrd = out / "runs" / f"{lab}.rrd"
        assert rrd.stat().st_size > 1000
        header = csv.read_text().splitlines()[0]
        assert header == "t,x,y,z,qx,qy,qz,qw,fx,fy,fz,mx,my,mz"
        assert len(csv.read_text().splitlines()) == suite.runs[lab].counters.steps + 1
    report = (out / "report.md").read_text()
    for section in ("Table I", "Free motion", "Interaction", "Set-up", "Headline regime",
                    "Can N3 (C4 without the bound) be used for interaction?"):
        assert section in report
    assert (out / "headline_fig10_interaction_contact.png").stat().st_size > 100


def test_metrics_are_finite(suite: SuiteResult) -> None:
    for r in suite.table1_rows:
        assert _finite([r.axis_error_deg, r.r_error_cm, r.h_error_mm_per_rad, r.peak_force_N])
    assert len(suite.free_rows) == 4
    for f in suite.free_rows:
        assert _finite([f.max_mm_truth, f.rms_mm_truth, f.max_mm_identified])
    assert len(suite.interaction_rows) == 5
    for c in suite.interaction_rows:
        assert _finite([c.force_peak_N, c.force_rms_N, c.moment_peak_Nm, c.moment_rms_Nm])
        assert c.force_peak_N >= c.force_rms_N > 0
    data = json.loads((suite.out_dir / "interaction.json").read_text())
    assert {row["controller"] for row in data["rows"]} == {"C1", "C2", "C3", "C4", "N3"}
    free = json.loads((suite.out_dir / "free_motion.json").read_text())
    declared = ("force_peak_N", "force_rms_N", "protective_stops", "bound_active_steps",
                "max_tau_a_over_c", "oscillation")
    for row in data["rows"] + free["rows"]:
        missing = [k for k in declared if not isinstance(row.get(k), int | float)]
        assert not missing, (row["controller"], missing)
        assert row["max_tau_a_over_c"] >= 0 and row["oscillation"] >= 0
    for row in data["rows"]:
        assert row["bound_active_steps"] == row["energy_flow_clipped_steps"]
    n3 = next(row for row in data["rows"] if row["controller"] == "N3")
    assert n3["bound_active_steps"] == 0  # N3 attached: C4 without the bound
    headline = [*data["headline"]["runs"].values(), *free["headline"]["runs"].values()]
    assert len(headline) == 5 + 3 * 2
    for row in headline:
        missing = [k for k in (*declared, "lie_error_clipped_steps")
                   if not isinstance(row.get(k), int | float)]
        assert not missing, missing
    assert data["headline"]["constraint"] == free["headline"]["constraint"] == "ground truth"
    assert set(data["headline"]["verdicts"]) == {
        f"revolute_r30: {q}" for q in ("C1 oscillates / stops", "C3 differs from C1",
                                       "C4 peak <= C3/3 with 0 stops",
                                       "N3 attached oscillates / stops")}
    assert list(free["headline"]["verdicts"]) == ["door: N4 vs N3 (RMS deviation)"]


def test_headline_runs_are_the_grid_headline_cell(suite: SuiteResult) -> None:
    """The suite runs the sensitivity grid's headline cell with its own graph (same labels,
    same plant), on the suite's seed and scenes."""
    from experiments.sensitivity import HEADLINE, headline_cell, tasks

    assert headline_cell(0) == HEADLINE
    assert suite.headline is not None and suite.headline.cell == HEADLINE
    want = {t.label for t in tasks([HEADLINE], ("revolute_r30",), base=suite.settings)}
    assert {lab for lab in suite.runs if "/" in lab} == want
    assert suite.headline.mismatch == HEADLINE.mismatch().description()
    assert headline_cell(5).seeds == (5, 6, 7)


def test_table1_all_types_right_within_the_documented_accuracy(table_one: SuiteResult) -> None:
    rows = table_one.table1_rows
    assert table_one.table1_complete
    assert [r.scene for r in rows] == list(TABLE1_SCENES) and len(rows) == 8
    for r in rows:
        assert r.kind_identified == r.kind_true, (r.scene, r.kind_identified)
        assert r.axis_error_deg is not None and r.axis_error_deg <= T1_AXIS_MAX_DEG, (
            r.scene, r.axis_error_deg)
        assert r.protective_stops == 0, r.scene
        if r.kind_true == "prismatic":
            continue
        assert r.r_error_cm is not None and r.r_error_cm * 10 <= T1_RADIUS_MAX_MM, (
            r.scene, r.r_error_cm)
        assert r.lead_identified_cm_per_rev is not None
        assert r.lead_true_cm_per_rev is not None
        lead_err_mm = abs(r.lead_identified_cm_per_rev - r.lead_true_cm_per_rev) * 10
        assert lead_err_mm <= T1_LEAD_MAX_MM_PER_REV, (r.scene, lead_err_mm)
        if r.kind_true == "revolute":
            assert r.h_identified_mm_per_rad == 0.0  # the type rule sets it
    report = (table_one.out_dir / "report.md").read_text()
    assert "Table I" in report


def test_table1_by_the_papers_algorithm_beside_ours(table_one: SuiteResult) -> None:
    """Algorithm 1 as printed on the same samples: the type given, a fit per 10 cm / 10 deg
    of travel, the MED acceptance; reported beside ours (report.md, table1.json)."""
    for r in table_one.table1_rows:
        a = r.paper_algorithm
        assert a is not None, r.scene
        assert a.kind_given == r.kind_true
        assert 1 <= a.accepted_fits <= a.fits and a.samples > 100, (r.scene, a)
        assert math.isfinite(a.axis_error_deg) and math.isfinite(a.med) and a.med > 0
        assert (a.r_identified_cm is None) == (r.kind_true == "prismatic"), r.scene
    report = (table_one.out_dir / "report.md").read_text()
    assert "Table I by the paper's Algorithm 1 as printed" in report
    rows = json.loads((table_one.out_dir / "table1.json").read_text())["rows"]
    assert all(row["paper_algorithm"]["fits"] >= 1 for row in rows)


def test_projection_keeps_the_door_on_its_path_in_free_motion(suite: SuiteResult) -> None:
    by = {r.controller: r for r in suite.free_rows}
    assert by["N3"].max_mm_truth <= N3_MAX_MM, by["N3"]
    assert by["N3"].rms_mm_truth <= N3_RMS_MM, by["N3"]
    assert abs(by["N4"].max_mm_truth - by["N3"].max_mm_truth) <= 0.05  # bound never reached
    assert by["N3"].max_mm_truth < 0.1 * by["N1"].max_mm_truth
    assert by["N2"].max_mm_truth < by["N1"].max_mm_truth
    assert all(r.protective_stops == 0 for r in suite.free_rows)


def test_c4_contact_force_within_the_documented_figure(suite: SuiteResult) -> None:
    by = {r.controller: r for r in suite.interaction_rows}
    assert by["C4"].force_peak_N <= C4_PEAK_MAX_N, by["C4"]
    assert by["C4"].force_peak_N < 0.5 * by["C3"].force_peak_N
    assert all(r.protective_stops == 0 for r in suite.interaction_rows)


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
    """The rerun CLI that rerun-sdk ships (its `rerun_cli` package, run with this
    interpreter: no PATH lookup, no skip)."""
    import subprocess
    import sys

    rrd = suite.out_dir / "runs" / "free_N3.rrd"
    done = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify", str(rrd)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert "verified" in done.stdout + done.stderr
