"""`screwrail experiment sensitivity`: the interaction and free-motion runs over a declared
grid of plant regimes (docs/experiments.md, "Plant presets and the sensitivity grid").

A cell is one regime: the NRIC bandwidth ω, the attachment stiffness k (its rotational
stiffness k·(0.1 m)²), the F/T sensor (`mild` = today's, `rft80` = the headline's), the
friction level (×1 today's, ×3 the headline's with Stribeck and spread) and joint elasticity
(off: rigid joints; on: the harmonic-drive two-mass joints of services.simulator.elasticity).
Per cell: C4 records the careless operator on the drawer, the 30 cm door and the valve,
C1-C3 and N3 (C4 without the bound, attached) replay its stream; N1 records on the detached
door, N3 and N4 replay it. Every controller that uses
a constraint gets the fixture's ground truth (no re-identification). The default grid is the
whole ω × k plane at the headline's F/T and friction, plus the other axes one at a time
around the headline; the headline cell's free-motion runs are repeated with seeds 1 and 2
(the rule "N4 deviates more than N3"). `--full` runs the product of every axis.
"""

from __future__ import annotations

import itertools
import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

import se3
from experiments import free_motion, interaction
from experiments.jsonio import write_json
from experiments.lockstep import Trajectory
from experiments.pool import Job, Runner, Task
from experiments.progress import ProgressBar
from experiments.run_metrics import OSCILLATION_THRESHOLD_N, RunMetrics, run_metrics
from experiments.settings import (
    FREE_MOTION_SCENE,
    HEADLINE_NRIC_BANDWIDTH,
    INTERACTION_CONTROLLERS,
    INTERACTION_SCENES,
    Settings,
)
from experiments.teleoperation import truth_line
from services.metrics import path_deviation
from services.simulator.mismatch import (
    MILD_FT,
    RFT80_FT,
    ROTATIONAL_LEVER_SQ,
    FTSensorConfig,
    ModelMismatch,
    realistic,
)

log = logging.getLogger(__name__)

OMEGAS = (50.0, 100.0, 200.0)  # [rad/s]
STIFFNESSES = (3.0e4, 1.0e5, 3.0e5)  # [N/m]
SENSORS: dict[str, FTSensorConfig] = {"mild": MILD_FT, "rft80": RFT80_FT}
FRICTIONS = (1.0, 3.0)
ELASTICITY = (False, True)
SEEDS_FOR_N3_N4 = (0, 1, 2)
INTERACTION = INTERACTION_CONTROLLERS  # the suite's: C4 recorded, C1-C3 and N3 attached
FREE = ("N1", "N3", "N4")
C3_DIFFERS_REL = 0.05  # C3 differs from C1: peak force differs by more than 5 % ...
C4_AIM = 1.0 / 3.0  # C4's peak <= 1/3 of C3's, with 0 stops
PLANNED_RUN_S = 11.0  # [s simulated] per run, for the progress plan
METRICS = ("force_peak_N", "force_rms_N", "protective_stops", "bound_active_steps",
           "max_tau_a_over_c", "oscillation", "rms_deviation_mm")


@dataclass(frozen=True)
class Cell:
    """One regime of the grid."""

    omega: float
    k: float
    ft: str
    friction: float
    seeds: tuple[int, ...] = (0,)
    elastic: bool = False  # harmonic-drive joint elasticity

    @property
    def name(self) -> str:
        base = f"w{self.omega:g}_k{self.k:.0e}_{self.ft}_f{self.friction:g}".replace("+0", "")
        return base + ("_elastic" if self.elastic else "")

    @property
    def rotational_stiffness(self) -> float:
        return self.k * ROTATIONAL_LEVER_SQ

    def mismatch(self) -> ModelMismatch:
        return realistic(k=self.k, ft=SENSORS[self.ft], friction=self.friction,
                         elastic=self.elastic, name=f"grid {self.name}")

    def settings(self, seed: int, base: Settings | None = None) -> Settings:
        """``base`` (default: the default settings) in this cell's plant and NRIC bandwidth,
        with ``seed``, without per-run files."""
        return replace(base or Settings(), seed=seed, mismatch=self.mismatch(),
                       nric_bandwidth=self.omega, rrd=False, csv=False)


HEADLINE = Cell(HEADLINE_NRIC_BANDWIDTH, 1.0e5, "rft80", 3.0, SEEDS_FOR_N3_N4)


def headline_cell(seed: int = 0) -> Cell:
    """The headline regime with its free-motion runs on seeds ``seed`` .. ``seed`` + 2 (the
    interaction runs on ``seed``); ``headline_cell(0)`` is HEADLINE."""
    return replace(HEADLINE, seeds=tuple(seed + i for i in range(len(SEEDS_FOR_N3_N4))))


def default_cells() -> list[Cell]:
    """The ω × k plane at the headline's sensor and friction, then each other axis alone."""
    cells = [HEADLINE if (w, k) == (HEADLINE.omega, HEADLINE.k)
             else Cell(w, k, HEADLINE.ft, HEADLINE.friction)
             for w, k in itertools.product(OMEGAS, STIFFNESSES)]
    cells.append(Cell(HEADLINE.omega, HEADLINE.k, "mild", HEADLINE.friction))
    cells.append(Cell(HEADLINE.omega, HEADLINE.k, HEADLINE.ft, 1.0))
    cells.append(Cell(HEADLINE.omega, HEADLINE.k, HEADLINE.ft, HEADLINE.friction, elastic=True))
    return cells


def full_cells() -> list[Cell]:
    """The product of every axis."""
    out = []
    for w, k, ft, f, e in itertools.product(OMEGAS, STIFFNESSES, SENSORS, FRICTIONS, ELASTICITY):
        c = Cell(w, k, ft, f, elastic=e)
        out.append(HEADLINE if replace(c, seeds=HEADLINE.seeds) == HEADLINE else c)
    return out


def select_cells(full: bool, names: list[str] | None = None) -> list[Cell]:
    """The default or full grid, or only the cells named (``headline``: the headline's)."""
    cells = full_cells() if full else default_cells()
    if not names:
        return cells
    by = {c.name: c for c in cells} | {"headline": HEADLINE}
    unknown = [n for n in names if n not in by]
    if unknown:
        raise ValueError(f"unknown grid cells {unknown}; valid: {sorted(by)}")
    return list(dict.fromkeys(by[n] for n in names))


def _label(cell: Cell, seed: int | None, label: str) -> str:
    return f"{cell.name}/{label}" if seed is None else f"{cell.name}/s{seed}/{label}"


def _renamed(job: Job, name: str) -> Job:
    return replace(job, spec=replace(job.spec, name=name), out_dir=None)


def tasks(cells: list[Cell], scenes: tuple[str, ...] = INTERACTION_SCENES, free: bool = True,
          base: Settings | None = None) -> list[Task]:
    """Every run of every cell, as a dependency graph (records before their replays): the
    interaction runs on ``scenes`` (seed: the cell's first), the free-motion runs if ``free``
    (every seed of the cell); ``base``: the settings the cell's plant is put into."""
    out: list[Task] = []
    for cell in cells:
        st0 = cell.settings(cell.seeds[0], base)
        for i, scene in enumerate(scenes):
            line = truth_line(scene, st0)
            rec = _label(cell, None, interaction.label(scene, "C4"))

            def record(_runs: dict[str, Trajectory], scene: str = scene, i: int = i,
                       line: se3.ConstraintLine = line, rec: str = rec,
                       st: Settings = st0) -> Job:
                return _renamed(interaction.record_job(scene, i, st, line, None), rec)

            out.append(Task(rec, (), record, 0, PLANNED_RUN_S))
            for c in INTERACTION[1:]:
                lab = _label(cell, None, interaction.label(scene, c))

                def replay(runs: dict[str, Trajectory], c: str = c, rec: str = rec,
                           line: se3.ConstraintLine = line, st: Settings = st0,
                           lab: str = lab) -> Job:
                    return _renamed(interaction.replay_job(runs[rec], c, st, line, None), lab)

                out.append(Task(lab, (rec,), replay, 1, PLANNED_RUN_S))
        for seed in cell.seeds if free else ():
            st = cell.settings(seed, base)
            line = free_motion.truth_line(st)
            rec = _label(cell, seed, free_motion.label("N1"))

            def frecord(_runs: dict[str, Trajectory], st: Settings = st,
                        line: se3.ConstraintLine = line, rec: str = rec) -> Job:
                return _renamed(free_motion.record_job(st, line, None), rec)

            out.append(Task(rec, (), frecord, 0, PLANNED_RUN_S))
            for c in FREE[1:]:
                lab = _label(cell, seed, free_motion.label(c))

                def freplay(runs: dict[str, Trajectory], c: str = c, st: Settings = st,
                            line: se3.ConstraintLine = line, rec: str = rec,
                            lab: str = lab) -> Job:
                    return _renamed(free_motion.replay_job(runs[rec], c, st, line, None), lab)

                out.append(Task(lab, (rec,), freplay, 1, PLANNED_RUN_S))
    return out


@dataclass
class CellResult:
    cell: Cell
    mismatch: str
    runs: dict[str, dict[str, float | int]] = field(default_factory=dict)  # run -> metric
    verdicts: dict[str, str] = field(default_factory=dict)
    answers: list[Answer] = field(default_factory=list)  # the verdicts, as data


def _metrics_dict(rm: RunMetrics) -> dict[str, float | int]:
    return {"force_peak_N": rm.force_peak_N, "force_rms_N": rm.force_rms_N,
            "protective_stops": rm.protective_stops,
            "bound_active_steps": rm.bound_active_steps,
            "max_tau_a_over_c": rm.max_tau_a_over_c, "oscillation": rm.oscillation,
            "lie_error_clipped_steps": rm.lie_error_clipped_steps}


def _deviation_mm(tr: Trajectory, n1: Trajectory, st: Settings) -> float:
    lo, hi = n1.motion_window
    sel = (tr.t >= lo) & (tr.t <= hi) & (np.arange(len(tr.t)) % free_motion.METRIC_EVERY == 0)
    if not sel.any():
        sel = np.ones_like(tr.t, dtype=bool)
    return float(path_deviation(free_motion.truth_line(st), tr.position[sel]).rms_mm)


def run_label(cell: Cell, seed: int | None, label: str) -> str:
    """The label of one run of ``cell`` in a run graph (``seed`` None: an interaction run)."""
    return _label(cell, seed, label)


def analyse(cells: list[Cell], runs: dict[str, Trajectory],
            scenes: tuple[str, ...] = INTERACTION_SCENES, free: bool = True,
            base: Settings | None = None) -> list[CellResult]:
    """The metrics and the declared questions of every cell (the runs of ``tasks``)."""
    out = []
    for cell in cells:
        res = CellResult(cell, cell.mismatch().description())
        for scene in scenes:
            for c in INTERACTION:
                tr = runs[_label(cell, None, interaction.label(scene, c))]
                res.runs[f"{scene}/{c}"] = _metrics_dict(run_metrics(tr))
        dev: dict[str, list[float]] = {"N3": [], "N4": []}
        for seed in cell.seeds if free else ():
            st = cell.settings(seed, base)
            n1 = runs[_label(cell, seed, free_motion.label("N1"))]
            for c in FREE[1:]:
                tr = runs[_label(cell, seed, free_motion.label(c))]
                m = _metrics_dict(run_metrics(tr))
                m["rms_deviation_mm"] = _deviation_mm(tr, n1, st)
                dev[c].append(float(m["rms_deviation_mm"]))
                key = (f"{FREE_MOTION_SCENE}/{c}"
                       + ("" if seed == cell.seeds[0] else f"/seed{seed}"))
                res.runs[key] = m
        res.answers = answers(res.runs, scenes, dev)
        res.verdicts = {a.key: a.text for a in res.answers}
        out.append(res)
    return out


@dataclass(frozen=True)
class Answer:
    """One declared question answered for one fixture (or the free door) of one cell."""

    scene: str
    question: str
    yes: bool | None  # None: not resolved (N4 vs N3 within the seeds' spread, one seed)
    text: str  # the answer as printed: "yes (...)", "no (...)", ...

    @property
    def key(self) -> str:
        return f"{self.scene}: {self.question}"


Q_C1 = "C1 oscillates / stops"
Q_C3 = "C3 differs from C1"
Q_C4 = "C4 peak <= C3/3 with 0 stops"
Q_N3_ATTACHED = "N3 attached oscillates / stops"
Q_N4 = "N4 vs N3 (RMS deviation)"


def _yes(b: bool) -> str:
    return "yes" if b else "no"


def answers(runs: dict[str, dict[str, float | int]], scenes: tuple[str, ...],
            dev: dict[str, list[float]]) -> list[Answer]:
    """The declared questions of docs/experiments.md, answered for one cell (``dev``: the
    free door's RMS deviations of N3 and N4 per seed; empty: no free-motion runs)."""
    out: list[Answer] = []
    for scene in scenes:
        c1, c3, c4 = (runs[f"{scene}/{c}"] for c in ("C1", "C3", "C4"))
        osc = float(c1["oscillation"]) > OSCILLATION_THRESHOLD_N
        stops = int(c1["protective_stops"]) > 0
        out.append(Answer(scene, Q_C1, osc and stops,
                          f"{_yes(osc)} ({c1['oscillation']:.2f} N) / "
                          f"{_yes(stops)} ({c1['protective_stops']})"))
        p1, p3 = float(c1["force_peak_N"]), float(c3["force_peak_N"])
        differs = abs(p3 - p1) > C3_DIFFERS_REL * max(p1, 1e-9) or int(c3["bound_active_steps"]) > 0
        out.append(Answer(scene, Q_C3, differs,
                          f"{_yes(differs)} (peak {p3:.1f} vs {p1:.1f} N, bound active "
                          f"{c3['bound_active_steps']} steps)"))
        p4 = float(c4["force_peak_N"])
        aim = p4 <= C4_AIM * p3 and int(c4["protective_stops"]) == 0
        out.append(Answer(scene, Q_C4, aim,
                          f"{_yes(aim)} ({p4:.1f} vs {p3:.1f} N, "
                          f"{c4['protective_stops']} stops)"))
        att = runs.get(f"{scene}/N3")
        if att is not None:
            osc3 = float(att["oscillation"]) > OSCILLATION_THRESHOLD_N
            stops3 = int(att["protective_stops"]) > 0
            out.append(Answer(
                scene, Q_N3_ATTACHED, osc3 or stops3,
                f"{_yes(osc3)} ({att['oscillation']:.2f} N) / {_yes(stops3)} "
                f"({att['protective_stops']}); peak {float(att['force_peak_N']):.1f} N vs "
                f"C4's {p4:.1f} N"))
    n3, n4 = np.array(dev.get("N3", [])), np.array(dev.get("N4", []))
    d = n4 - n3
    if len(d) >= 2:
        spread = max(float(np.ptp(n3)), float(np.ptp(n4)))
        mean = float(d.mean())
        more, less = mean > spread, mean < -spread
        word = ("N4 deviates more" if more else "N4 deviates less" if less
                else "no difference resolved")
        out.append(Answer("door", Q_N4, True if more else False if less else None,
                          f"{word} (mean N4 - N3 {mean:+.2f} mm over seeds {len(d)}, "
                          f"spread {spread:.2f} mm)"))
    elif len(d) == 1:
        out.append(Answer("door", Q_N4, None, f"N4 - N3 = {float(d[0]):+.2f} mm (one seed: "
                          "the rule needs seeds 0-2)"))
    return out


def verdicts(runs: dict[str, dict[str, float | int]], scenes: tuple[str, ...],
             dev: dict[str, list[float]]) -> dict[str, str]:
    """The declared questions of docs/experiments.md, answered for one cell, as text."""
    return {a.key: a.text for a in answers(runs, scenes, dev)}


def cell_table(runs: dict[str, dict[str, float | int]]) -> list[str]:
    """A cell's runs as markdown table lines, one row per run."""
    lines = ["| run | peak \\|f\\| [N] | RMS \\|f\\| [N] | stops | bound active [steps] "
             "| max \\|τa\\|/c | oscillation [N] | Lie error clipped [steps] | RMS dev. [mm] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for lab, m in runs.items():
        dev = m.get("rms_deviation_mm")
        lines.append(
            f"| {lab} | {m['force_peak_N']:.1f} | {m['force_rms_N']:.1f} "
            f"| {m['protective_stops']} | {m['bound_active_steps']} "
            f"| {m['max_tau_a_over_c']:.2f} | {m['oscillation']:.2f} "
            f"| {m.get('lie_error_clipped_steps', '–')} "
            f"| {'–' if dev is None else f'{dev:.1f}'} |")
    return lines


def markdown(results: list[CellResult], wall_s: float, n_runs: int) -> str:
    lines = [f"# Sensitivity grid: {len(results)} cells, {n_runs} runs, {wall_s:.0f} s wall",
             "", "Constraint given to C2, C4, N3, N4 in every cell: the fixture's ground truth "
             "(not re-identified). Joint elasticity: on in the cells named `..._elastic` "
             "(harmonic-drive two-mass joints), off (rigid joints) in the others.", ""]
    for r in results:
        c = r.cell
        lines += [f"## {c.name}", "",
                  f"ω = {c.omega:g} rad/s, k = {c.k:.0e} N/m with {c.rotational_stiffness:.0f} "
                  f"N m/rad, F/T {c.ft}, friction ×{c.friction:g}, joint elasticity "
                  f"{'on' if c.elastic else 'off'}, seeds {list(c.seeds)}"
                  + (" — **the headline regime**" if c == HEADLINE else ""), "",
                  f"Plant: {r.mismatch}", "", *cell_table(r.runs)]
        lines += [""] + [f"- {k}: {v}" for k, v in r.verdicts.items()] + [""]
    return "\n".join(lines) + "\n"


def heatmaps(results: list[CellResult], out_dir: Path) -> list[Path]:
    """One PNG per metric: rows = cells, columns = runs, each cell annotated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = list(dict.fromkeys(k for r in results for k in r.runs if "/seed" not in k))
    files = []
    for metric in METRICS:
        data = np.full((len(results), len(cols)), np.nan)
        for i, r in enumerate(results):
            for j, col in enumerate(cols):
                v = r.runs.get(col, {}).get(metric)
                if v is not None:
                    data[i, j] = float(v)
        if np.isnan(data).all():
            continue
        fig, ax = plt.subplots(figsize=(1.0 + 0.75 * len(cols), 1.2 + 0.42 * len(results)))
        im = ax.imshow(data, aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(cols)), [_short(c) for c in cols], fontsize=6)
        ax.set_yticks(range(len(results)),
                      [r.cell.name + (" *" if r.cell == HEADLINE else "") for r in results],
                      fontsize=7)
        lo, hi = np.nanmin(data), np.nanmax(data)
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                if np.isfinite(data[i, j]):
                    bright = hi > lo and (data[i, j] - lo) / (hi - lo) > 0.6
                    ax.text(j, i, f"{data[i, j]:.3g}", ha="center", va="center", fontsize=5,
                            color="k" if bright else "w")
        ax.set_title(f"{metric} (* = headline)", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.03)
        fig.tight_layout()
        path = out_dir / f"sensitivity_{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


SHORT_SCENES = {"prismatic": "drawer", "revolute_r30": "door", "helical_r7p7_h3": "valve",
                FREE_MOTION_SCENE: "free door"}


def _short(column: str) -> str:
    scene, _, rest = column.partition("/")
    return f"{SHORT_SCENES.get(scene, scene)}\n{rest}"


def run_grid(out_dir: Path, jobs: int, full: bool = False, bar: ProgressBar | None = None,
             cells: list[Cell] | None = None,
             scenes: tuple[str, ...] = INTERACTION_SCENES) -> tuple[list[CellResult], list[Path]]:
    """Run the grid, write sensitivity.md, sensitivity.json and the heat maps."""
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    cells = cells if cells is not None else (full_cells() if full else default_cells())
    graph = tasks(cells, scenes)
    bar = bar or ProgressBar(1.0, "sensitivity", enabled=False)
    bar.total = PLANNED_RUN_S * len(graph)
    log.info("sensitivity: %d cells, %d runs", len(cells), len(graph))
    with Runner(jobs, bar) as runner:
        done = runner.run_graph(graph)
    runs = {k: r.trajectory for k, r in done.items()}
    results = analyse(cells, runs, scenes)
    wall = time.perf_counter() - t0
    files = [out_dir / "sensitivity.md"]
    files[0].write_text(markdown(results, wall, len(graph)))
    files.append(write_json({
        "cells": [{"name": r.cell.name, "omega_rad_s": r.cell.omega, "k_N_m": r.cell.k,
                   "k_rot_Nm_rad": r.cell.rotational_stiffness, "ft": r.cell.ft,
                   "friction": r.cell.friction, "elasticity": r.cell.elastic,
                   "seeds": list(r.cell.seeds), "headline": r.cell == HEADLINE,
                   "constraint": "ground truth", "mismatch": r.mismatch, "runs": r.runs,
                   "verdicts": r.verdicts} for r in results],
        "runs": len(graph), "wall_time_s": wall,
        "run_wall_time_s": {k: t.wall_time_s for k, t in runs.items()},
    }, out_dir / "sensitivity.json"))
    files += heatmaps(results, out_dir)
    return results, files
