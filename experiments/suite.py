"""Run the experiments of paper section IV and write their outputs (JSON, report, plots,
recordings, CSVs) to one directory.

Free motion and interaction run twice: in the settings' plant (default: the gentle
`services.simulator.mismatch.DEFAULT`) with the constraints identified in Table I, and in the
headline regime (docs/experiments.md: the plant most like the paper's set-up, the
sensitivity grid's headline cell, run by experiments.sensitivity's own graph and questions)
with the fixtures' ground truth. report.md's headline tables are the latter.

Dependencies: free motion and interaction use the constraints identified in the Table I
runs (as the paper does); the replays (N2-N4, C1-C3) need the recorded runs (N1, C4 per
scene). Each run starts as soon as what it needs has finished, on `Settings.jobs` worker
processes (critical path first); each run is deterministic on its own.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import se3
from experiments import free_motion, interaction, table1
from experiments.lockstep import Trajectory
from experiments.pool import Job, Runner, Task
from experiments.progress import ProgressBar
from experiments.settings import (
    DOOR_IDENTIFICATION_SCENE,
    FREE_MOTION_CONTROLLERS,
    FREE_MOTION_SCENE,
    INTERACTION_CONTROLLERS,
    INTERACTION_REPORTED,
    Settings,
)

if TYPE_CHECKING:
    from experiments.sensitivity import CellResult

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
    headline: CellResult | None = None  # the headline regime's runs and declared questions
    headline_scenes: tuple[str, ...] = ()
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
    ident_jobs = {j.spec.label: j for j in
                  table1.jobs(replace(settings, table1_scenes=ident_scenes), runs_dir)}
    needed = set(_needed_identifications(which - {"table1"}, settings))
    tasks: list[Task] = [
        Task(lab, (), _given(job), 0 if table1.scene_of(lab) in needed else 1,
             job.expected_seconds)
        for lab, job in ident_jobs.items()
    ]
    # the plan in simulated seconds (the bar's total grows if runs take longer)
    planned = sum(j.expected_seconds for j in ident_jobs.values())
    if "free-motion" in which:
        planned += 4 * PLANNED_TELEOP_RUN_S * settings.scale
        tasks += _free_motion_tasks(res, settings, runs_dir)
    if "interaction" in which:
        planned += (len(INTERACTION_CONTROLLERS) * PLANNED_TELEOP_RUN_S * settings.scale
                    * len(settings.interaction_scenes))
        tasks += _interaction_tasks(res, settings, runs_dir)
    headline = _headline_tasks(res, which, settings)
    planned += len(headline) * PLANNED_TELEOP_RUN_S * settings.scale
    tasks += headline
    bar.total = max(planned, bar.done, 1e-9)
    with Runner(settings.jobs, bar) as runner:
        results = runner.run_graph(tasks)
    for t in tasks:  # in task order (Table I order first)
        res.runs[t.label] = results[t.label].trajectory
        res.files.extend(results[t.label].files)
    res.phase_wall_s["runs"] = time.perf_counter() - t0
    if "table1" in which:
        res.table1_rows = [table1.analyse(res.runs[lab], settings) for lab in ident_jobs]
        res.table1_complete = True
    bar.note("analysis, plots, report")
    from experiments import report  # matplotlib only here

    if res.free_constraint is not None:
        fm_runs = [res.runs[free_motion.label(c)] for c in ("N1", "N2", "N3", "N4")]
        n1 = fm_runs[0]
        res.free_rows, res.free_series = free_motion.analyse(
            fm_runs, free_motion.truth_line(settings), res.free_constraint.identified,
            n1.motion_window)
    # the declared scene order, whichever identification finished first
    res.interaction_constraints = {s: res.interaction_constraints[s]
                                   for s in settings.interaction_scenes
                                   if s in res.interaction_constraints}
    if res.interaction_constraints:
        res.interaction_rows = interaction.analyse([
            res.runs[interaction.label(s, c)]
            for s in res.interaction_constraints for c in INTERACTION_REPORTED
        ])
    if headline:
        from experiments import sensitivity

        cell = sensitivity.headline_cell(settings.seed)
        res.headline = sensitivity.analyse([cell], res.runs, res.headline_scenes,
                                           free="free-motion" in which, base=settings)[0]
    res.wall_time_s = time.perf_counter() - t0
    res.files += report.write_outputs(res, which)
    res.wall_time_s = time.perf_counter() - t0
    return res


def _given(job: Job) -> Callable[[dict[str, Trajectory]], Job]:
    def make(_runs: dict[str, Trajectory]) -> Job:
        return job
    return make


def _headline_tasks(res: SuiteResult, which: set[str], settings: Settings) -> list[Task]:
    """The headline regime's runs (experiments.sensitivity's graph for its headline cell):
    the interaction runs on the settings' scenes, the free-motion runs on three seeds."""
    if not settings.headline:
        return []
    from experiments import sensitivity

    res.headline_scenes = settings.interaction_scenes if "interaction" in which else ()
    free = "free-motion" in which
    if not (res.headline_scenes or free):
        return []
    return sensitivity.tasks([sensitivity.headline_cell(settings.seed)], res.headline_scenes,
                             free=free, base=settings)


def _free_motion_tasks(res: SuiteResult, settings: Settings, runs_dir: Path) -> list[Task]:
    ident = table1.label(DOOR_IDENTIFICATION_SCENE)

    def record(runs: dict[str, Trajectory]) -> Job:
        res.free_constraint = _constraint_for(
            FREE_MOTION_SCENE, DOOR_IDENTIFICATION_SCENE, runs, settings)
        return free_motion.record_job(settings, res.free_constraint.line, runs_dir)

    def replay(controller: str) -> Callable[[dict[str, Trajectory]], Job]:
        def make(runs: dict[str, Trajectory]) -> Job:
            assert res.free_constraint is not None
            return free_motion.replay_job(runs[free_motion.label("N1")], controller, settings,
                                          res.free_constraint.line, runs_dir)
        return make

    n1 = free_motion.label("N1")
    return [Task(n1, (ident,), record, 0, PLANNED_TELEOP_RUN_S)] + [
        Task(free_motion.label(c), (n1,), replay(c), 1, PLANNED_TELEOP_RUN_S)
        for c in FREE_MOTION_CONTROLLERS[1:]
    ]


def _interaction_tasks(res: SuiteResult, settings: Settings, runs_dir: Path) -> list[Task]:
    tasks: list[Task] = []
    for i, scene in enumerate(settings.interaction_scenes):

        def record(runs: dict[str, Trajectory], scene: str = scene, i: int = i) -> Job:
            cu = _constraint_for(scene, scene, runs, settings)
            res.interaction_constraints[scene] = cu
            return interaction.record_job(scene, i, settings, cu.line, runs_dir)

        def replay(controller: str, scene: str = scene) -> Callable[[dict[str, Trajectory]], Job]:
            def make(runs: dict[str, Trajectory]) -> Job:
                cu = res.interaction_constraints[scene]
                c4 = runs[interaction.label(scene, "C4")]
                return interaction.replay_job(c4, controller, settings, cu.line, runs_dir)
            return make

        c4 = interaction.label(scene, "C4")
        tasks.append(Task(c4, (table1.label(scene),), record, 0, PLANNED_TELEOP_RUN_S))
        tasks += [Task(interaction.label(scene, c), (c4,), replay(c), 1, PLANNED_TELEOP_RUN_S)
                  for c in INTERACTION_CONTROLLERS[1:]]
    return tasks


