"""Interaction (paper IV-C, Fig. 10): drawer, door, valve, robot attached; C4 recorded,
C1-C3 and N3 replayed.

C4 (proposed: projection + Lie control on the modified admittance structure) runs with the
careless operator and the constraint identified in the matching Table I run (or the
fixture's ground truth if unavailable, stated in the report); its operator command stream
is replayed into C1 (conventional admittance), C2 (C1 + virtual fixture toward the same
constraint), C3 (modified admittance) and N3 attached (C4 without the bound: the paper
says it cannot be used for interaction). Metrics: peak / RMS contact force and moment
(the F/T wrench, sensor frame, tool weight compensated), protective stops (every trip
counted; the operator re-enables after `Settings.re_enable_after`), haptic warnings, and
the declared per-run metrics of experiments.run_metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import se3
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
from experiments.settings import Settings
from experiments.teleoperation import TAIL, teleoperation_spec, truth_line
from services.metrics import wrench_stats
from services.simulator.fixtures import FixtureKind


def label(scene: str, controller: str) -> str:
    return f"interaction_{scene}_{controller}"


def _spec(scene: str, controller: str, source: EmulatedSource | ReplaySource,
          settings: Settings, line: se3.ConstraintLine, duration: float) -> RunSpec:
    return teleoperation_spec(scene, controller, source, settings, line, duration,
                              uses_line=controller in ("C2", "C4", "N3"),
                              name=label(scene, controller))


def record_job(
    scene: str, index: int, settings: Settings, line: se3.ConstraintLine, out_dir: Path | None
) -> Job:
    """C4 with the careless operator on `scene` (its commands are replayed into C1-C3, N3)."""
    sc = as_scene(scene)
    lo, hi = sc.demo_range
    task = task_for_scene(sc, duration=TASK_DURATION[sc.fixture.kind] * settings.scale,
                          travel=max(abs(lo), abs(hi)) * settings.scale)
    prof = settings.teleoperation_profile
    src = EmulatedSource(task, prof, seed=settings.seed + 201 + index)
    expected = task.duration * prof.time_scale + prof.lead_in + 2.0 + TAIL
    spec = _spec(scene, "C4", src, settings, line, settings.max_duration)
    return Job(spec, out_dir, truth_line(scene, settings), expected, settings.rrd, settings.csv)


def replay_job(
    c4: Trajectory, controller: str, settings: Settings, line: se3.ConstraintLine,
    out_dir: Path | None,
) -> Job:
    """`controller` (C1-C3, or N3: C4 without the bound, attached) on C4's command stream,
    as long as the C4 run."""
    duration = float(c4.t[-1]) + 1e-6
    return Job(_spec(c4.scene, controller, replay_of(c4), settings, line, duration), out_dir,
               truth_line(c4.scene, settings), duration, settings.rrd, settings.csv)


@dataclass(frozen=True)
class ContactRow:
    scene: str
    controller: str
    force_peak_N: float
    force_rms_N: float
    moment_peak_Nm: float
    moment_rms_Nm: float
    protective_stops: int
    haptic_warnings: int
    energy_flow_clipped_steps: int
    safe_hold_s: float
    travel_reached: float  # fixture coordinate at the end: slide [m] (drawer), hinge [rad]
    bound_active_steps: int = 0  # = energy_flow_clipped_steps (one name in both experiments)
    max_tau_a_over_c: float = float("nan")  # experiments.run_metrics
    oscillation: float = float("nan")  # [N] experiments.run_metrics
    lie_error_clipped_steps: int = 0  # experiments.run_metrics


def analyse(runs: list[Trajectory]) -> list[ContactRow]:
    rows = []
    for tr in runs:
        s = wrench_stats(tr.wrench)
        fq = tr.fixture_q[-1]
        prismatic = as_scene(tr.scene).fixture.kind is FixtureKind.PRISMATIC
        reached = float(fq[0] if prismatic else fq[1])
        rm = run_metrics(tr)
        rows.append(ContactRow(
            tr.scene, tr.controller, s.force_peak_N, s.force_rms_N, s.moment_peak_Nm,
            s.moment_rms_Nm, tr.counters.protective_stops, tr.counters.haptic_warnings,
            tr.counters.energy_flow_clipped_steps, tr.counters.safe_hold_steps * 1e-3, reached,
            rm.bound_active_steps, rm.max_tau_a_over_c, rm.oscillation,
            rm.lie_error_clipped_steps,
        ))
    return rows


def markdown(rows: list[ContactRow]) -> str:
    head = ("| scene | controller | peak \\|f\\| [N] | RMS \\|f\\| [N] | peak \\|n\\| [Nm] "
            "| RMS \\|n\\| [Nm] | protective stops | haptic warnings | bound active [steps] "
            "| max \\|τa\\|/c "
            "| oscillation [N] | Lie error clipped [steps] | travel reached |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    return head + "\n".join(
        f"| {r.scene} | {r.controller} | {r.force_peak_N:.1f} | {r.force_rms_N:.1f} "
        f"| {r.moment_peak_Nm:.2f} | {r.moment_rms_Nm:.2f} | {r.protective_stops} "
        f"| {r.haptic_warnings} | {r.bound_active_steps} | {r.max_tau_a_over_c:.2f} "
        f"| {r.oscillation:.2f} | {r.lie_error_clipped_steps} | {r.travel_reached:+.3f} |"
        for r in rows
    ) + "\n"
