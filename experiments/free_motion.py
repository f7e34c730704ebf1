"""Free motion (paper IV-B, Figs. 8-9): the door, robot detached, N1 recorded, N2-N4 replayed.

N1 (task PD, eq. 25) runs with the careless operator opening the 30 cm door; its operator
command stream is replayed into N2 (N1 + virtual fixture toward the constraint), N3 (Lie
control + projection filter, eq. 26) and N4 (N3 + bounded energy flow). The constraint is the
door identified in the Table I run of the 30 cm door (same fixture geometry and start pose);
if that identification is unavailable the fixture's ground truth is used and the report
says so. Metric: TCP position deviation from the constraint path during teleoperation
(the operator's motion window of the N1 run, the same for all), against the fixture's
ground-truth path and against the identified line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import se3
from experiments import teleoperation
from experiments.lockstep import (
    EmulatedSource,
    ReplaySource,
    RunSpec,
    Trajectory,
    replay_of,
)
from experiments.pool import Job
from experiments.run_metrics import run_metrics
from experiments.scenes import TASK_DURATION, as_scene, task_for_scene
from experiments.settings import FREE_MOTION_SCENE, Settings
from experiments.teleoperation import TAIL, teleoperation_spec
from services.metrics import path_deviation

METRIC_EVERY = 5  # deviation evaluated at 200 Hz (the closest-point search is the cost)


def label(controller: str) -> str:
    return f"free_{controller}"


def truth_line(settings: Settings) -> se3.ConstraintLine:
    return teleoperation.truth_line(FREE_MOTION_SCENE, settings)


def _spec(controller: str, source: EmulatedSource | ReplaySource, settings: Settings,
          line: se3.ConstraintLine, duration: float) -> RunSpec:
    return teleoperation_spec(FREE_MOTION_SCENE, controller, source, settings, line, duration,
                              uses_line=controller != "N1", name=label(controller))


def record_job(settings: Settings, line: se3.ConstraintLine, out_dir: Path | None) -> Job:
    """N1 with the careless operator (its commands are replayed into N2-N4)."""
    sc = as_scene(FREE_MOTION_SCENE)
    kind = sc.fixture.kind
    lo, hi = sc.demo_range
    task = task_for_scene(sc, duration=TASK_DURATION[kind] * settings.scale,
                          travel=max(abs(lo), abs(hi)) * settings.scale)
    prof = settings.teleoperation_profile
    src = EmulatedSource(task, prof, seed=settings.seed + 101)
    expected = task.duration * prof.time_scale + prof.lead_in + 2.0 + TAIL
    spec = _spec("N1", src, settings, line, settings.max_duration)
    return Job(spec, out_dir, truth_line(settings), expected, settings.rrd, settings.csv)


def replay_job(
    n1: Trajectory, controller: str, settings: Settings, line: se3.ConstraintLine,
    out_dir: Path | None,
) -> Job:
    """`controller` (N2-N4) on N1's command stream, as long as the N1 run."""
    duration = float(n1.t[-1]) + 1e-6
    return Job(_spec(controller, replay_of(n1), settings, line, duration), out_dir,
               truth_line(settings), duration, settings.rrd, settings.csv)


@dataclass(frozen=True)
class DeviationRow:
    controller: str
    max_mm_truth: float
    rms_mm_truth: float
    max_mm_identified: float | None
    rms_mm_identified: float | None
    samples: int
    window_s: tuple[float, float]
    protective_stops: int
    haptic_warnings: int
    bound_active_steps: int  # steps with the energy-flow bound clipping (N4 only can)
    force_peak_N: float = float("nan")  # experiments.run_metrics (detached: inertial only)
    force_rms_N: float = float("nan")
    max_tau_a_over_c: float = float("nan")
    oscillation: float = float("nan")  # [N]
    lie_error_clipped_steps: int = 0


@dataclass(frozen=True, eq=False)
class DeviationSeries:
    """Per-sample deviation (Fig. 9) over the motion window."""

    controller: str
    t: np.ndarray
    truth_mm: np.ndarray
    identified_mm: np.ndarray | None


def analyse(
    runs: list[Trajectory],
    truth: se3.ConstraintLine,
    identified: se3.ConstraintLine | None,
    window: tuple[float, float],
) -> tuple[list[DeviationRow], list[DeviationSeries]]:
    """Deviation of each run's TCP positions in `window` from both paths."""
    rows, series = [], []
    for tr in runs:
        sel = (tr.t >= window[0]) & (tr.t <= window[1])
        if not sel.any():
            sel = np.ones_like(tr.t, dtype=bool)
        sel &= np.arange(len(tr.t)) % METRIC_EVERY == 0
        p = tr.position[sel]
        dt_ = path_deviation(truth, p)
        di = path_deviation(identified, p) if identified is not None else None
        rows.append(DeviationRow(
            tr.controller, dt_.max_mm, dt_.rms_mm,
            None if di is None else di.max_mm, None if di is None else di.rms_mm,
            int(sel.sum()), window, tr.counters.protective_stops, tr.counters.haptic_warnings,
            tr.counters.energy_flow_clipped_steps,
            *_metrics(tr),
        ))
        series.append(DeviationSeries(tr.controller, tr.t[sel], dt_.distances_mm,
                                      None if di is None else di.distances_mm))
    return rows, series


def _metrics(tr: Trajectory) -> tuple[float, float, float, float, int]:
    rm = run_metrics(tr)
    return (rm.force_peak_N, rm.force_rms_N, rm.max_tau_a_over_c, rm.oscillation,
            rm.lie_error_clipped_steps)


def _f(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f}"


def markdown(rows: list[DeviationRow]) -> str:
    head = ("| controller | max dev. truth [mm] | RMS dev. truth [mm] | max dev. identified "
            "[mm] | RMS dev. identified [mm] | stops | bound active [steps] |\n"
            "|---|---|---|---|---|---|---|\n")
    return head + "\n".join(
        f"| {r.controller} | {_f(r.max_mm_truth)} | {_f(r.rms_mm_truth)} "
        f"| {_f(r.max_mm_identified)} | {_f(r.rms_mm_identified)} | {r.protective_stops} "
        f"| {r.bound_active_steps} |"
        for r in rows
    ) + "\n"
