"""Run the experiments of paper section IV and write their outputs (JSON, report, plots,
recordings, CSVs) to one directory.

Order (dependencies): the Table I identification runs first (free motion and interaction
use the identified constraints, as the paper does), then the recorded runs (N1, C4 per
scene), then the replays (N2-N4, C1-C3). Runs of one phase are independent and run in
parallel (`Settings.jobs` worker processes); each is deterministic on its own.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

import se3
from experiments import free_motion, interaction, table1
from experiments.lockstep import Trajectory
from experiments.pool import Job, JobResult, Runner
from experiments.progress import ProgressBar
from experiments.settings import (
    DOOR_IDENTIFICATION_SCENE,
    FREE_MOTION_SCENE,
    Settings,
)

log = logging.getLogger(__name__)

EXPERIMENTS = ("table1", "free-motion", "interaction")
PLANNED_TELEOP_RUN_S = 11.0  # [s simulated] a careless-operator run, for the progress plan


@dataclass
class ConstraintUsed:
    """Which constraint a later experiment used (identified, or ground truth as fallback)."""

    scene: str
    source: str  # "identified (Table I run <label>)" or "ground truth (...)"
    line: se3.ConstraintLine
    identified: se3.ConstraintLine | None


@dataclass
class SuiteResult:
    out_dir: Path
    settings: Settings
    table1_rows: list[table1.Table1Row] = field(default_factory=list)
    table1_complete: bool = False
    free_rows: list[free_motion.DeviationRow] = field(default_factory=list)
    free_series: list[free_motion.DeviationSeries] = field(default_factory=list)
    free_constraint: ConstraintUsed | None = None
    interaction_rows: list[interaction.ContactRow] = field(default_factory=list)
    interaction_constraints: dict[str, ConstraintUsed] = field(default_factory=dict)
    runs: dict[str, Trajectory] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    phase_wall_s: dict[str, float] = field(default_factory=dict)


def _needed_identifications(which: set[str], settings: Settings) -> tuple[str, ...]:
    if "table1" in which:
        return settings.table1_scenes
    need: list[str] = []
    if "free-motion" in which:
        need.append(DOOR_IDENTIFICATION_SCENE)
    if "interaction" in which:
        need.extend(s for s in settings.interaction_scenes if s not in need)
    return tuple(need)


def _constraint_for(
    scene: str, ident_scene: str, runs: dict[str, Trajectory], settings: Settings
) -> ConstraintUsed:
    lab = table1.label(ident_scene)
    tr = runs.get(lab)
    truth = (free_motion.truth_line(settings) if scene == FREE_MOTION_SCENE
             else interaction.truth_line(scene, settings))
    if tr is not None and table1.usable_line(tr.estimate):
        assert tr.estimate is not None
        line = tr.estimate.constraint_line()
        return ConstraintUsed(scene, f"identified in Table I run {lab} ({tr.estimate.kind})",
                              line, line)
    why = "no identification run" if tr is None else (
        "the identifier gave no estimate" if tr.estimate is None
        else f"the identifier left the type {tr.estimate.kind}")
    return ConstraintUsed(scene, f"ground truth of the fixture ({why})", truth, None)


def run_suite(
    which: set[str], settings: Settings, out_dir: Path, bar: ProgressBar | None = None
) -> SuiteResult:
    """Run the requested experiments (subset of EXPERIMENTS) and write every output."""
    unknown = which - set(EXPERIMENTS)
    if unknown:
        raise ValueError(f"unknown experiments {sorted(unknown)}; choose from {EXPERIMENTS}")
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    runs_dir = out_dir / "runs"
    res = SuiteResult(out_dir, settings)
    bar = bar or ProgressBar(1.0, "experiments", enabled=False)
    ident_scenes = _needed_identifications(which, settings)
    phase1 = table1.jobs(replace(settings, table1_scenes=ident_scenes), runs_dir)
    # the plan in simulated seconds (the bar's total grows if runs take longer)
    planned = sum(j.expected_seconds for j in phase1)
    if "free-motion" in which:
        planned += 4 * PLANNED_TELEOP_RUN_S * settings.scale
    if "interaction" in which:
        planned += 4 * PLANNED_TELEOP_RUN_S * settings.scale * len(settings.interaction_scenes)
    bar.total = max(planned, bar.done, 1e-9)
    with Runner(settings.jobs, bar) as runner:
        tp = time.perf_counter()
        _collect(res, runner.run(phase1))
        res.phase_wall_s["identification"] = time.perf_counter() - tp
        if "table1" in which:
            res.table1_rows = [table1.analyse(res.runs[j.spec.label], settings) for j in phase1]
            res.table1_complete = True

        phase2: list[Job] = []
        if "free-motion" in which:
            res.free_constraint = _constraint_for(
                FREE_MOTION_SCENE, DOOR_IDENTIFICATION_SCENE, res.runs, settings)
            phase2.append(free_motion.record_job(settings, res.free_constraint.line, runs_dir))
        if "interaction" in which:
            for i, scene in enumerate(settings.interaction_scenes):
                cu = _constraint_for(scene, scene, res.runs, settings)
                res.interaction_constraints[scene] = cu
                phase2.append(interaction.record_job(scene, i, settings, cu.line, runs_dir))
        tp = time.perf_counter()
        _collect(res, runner.run(phase2))
        res.phase_wall_s["recorded runs"] = time.perf_counter() - tp

        phase3: list[Job] = []
        if res.free_constraint is not None:
            n1 = res.runs[free_motion.label("N1")]
            phase3 += free_motion.replay_jobs(n1, settings, res.free_constraint.line, runs_dir)
        for scene, cu in res.interaction_constraints.items():
            c4 = res.runs[interaction.label(scene, "C4")]
            phase3 += interaction.replay_jobs(c4, settings, cu.line, runs_dir)
        tp = time.perf_counter()
        _collect(res, runner.run(phase3))
        res.phase_wall_s["replays"] = time.perf_counter() - tp
    bar.note("analysis, plots, report")
    from experiments import report  # matplotlib only here

    if res.free_constraint is not None:
        fm_runs = [res.runs[free_motion.label(c)] for c in ("N1", "N2", "N3", "N4")]
        n1 = fm_runs[0]
        res.free_rows, res.free_series = free_motion.analyse(
            fm_runs, free_motion.truth_line(settings), res.free_constraint.identified,
            n1.motion_window)
    if res.interaction_constraints:
        res.interaction_rows = interaction.analyse([
            res.runs[interaction.label(s, c)]
            for s in res.interaction_constraints for c in ("C1", "C2", "C3", "C4")
        ])
    res.wall_time_s = time.perf_counter() - t0
    res.files += report.write_outputs(res, which)
    res.wall_time_s = time.perf_counter() - t0
    return res


def _collect(res: SuiteResult, results: list[JobResult]) -> None:
    for r in results:
        res.runs[r.trajectory.label] = r.trajectory
        res.files.extend(r.files)


def to_jsonable(x: Any) -> Any:
    """Dataclasses, numpy arrays and scalars, paths -> JSON-compatible values."""
    if is_dataclass(x) and not isinstance(x, type):
        return {k: to_jsonable(v) for k, v in asdict(x).items()}
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.floating | float):
        v = float(x)
        return v if np.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(obj: Any, path: Path) -> Path:
    path.write_text(json.dumps(to_jsonable(obj), indent=1, allow_nan=False) + "\n")
    return path
