"""Table I (paper IV-A): identify each of the eight constraints from one demonstration.

Per constraint: the robot attached to the fixture under the modified admittance structure
with the identification gains (eq. 24; configuration IDENT), the careful emulated operator
performing the task (haptic warning at 30 N / 15 Nm: it stops, waits, resumes) and the
online identifier (Algorithm 1) fed while the operator's identify toggle is on. Identified
S, r, h against the fixture's realised values and beside the paper's numbers.

Without a stated stiffness: the same demonstration (the samples the online identifier was
given: every `identifier_every`-th state while the operator's identify level was on) fitted
in one batch with no grasp stiffness, the grasp's compliance regressed from the data
(services/identifier/compliance.py), and, for contrast, with the poses as measured.

The paper's Algorithm 1 as printed (services/identifier/paper.py): the same samples, the
type given, the poses as measured (no grasp correction), N = 100 raw samples per fit, a fit
each 10 cm / 10 deg of travel and the MED acceptance, its screw parameters by eqs. 10-12;
reported beside ours.

Comparing h with the paper: the paper prints h in cm without a unit per angle. The scenes
read it as the lead per revolution (services.simulator.scenes), so the paper's printed
numbers are compared with our lead 2 pi h [cm/rev]; h itself is reported in mm/rad.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.lockstep import IDENTIFIER_EVERY, EmulatedSource, RunSpec, Trajectory
from experiments.pool import Job
from experiments.scenes import TASK_DURATION, as_scene, ground_truth, start_pose, task_for_scene
from experiments.settings import IDENTIFICATION_CONTROLLER, Settings
from screwrail.reference import PAPER_TABLE1_PATH
from services.identifier.compliance import grasp_config
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate, ConstraintKind
from services.identifier.identify import IdentificationError, identify
from services.identifier.paper import algorithm1
from services.simulator.fixtures import FixtureKind

PAPER_TABLE1 = PAPER_TABLE1_PATH
LEAD_IN_AND_TAIL = 3.0  # [s] lead-in, closing press, tail (for the progress estimate)


def _paper_rows() -> dict[int, dict[str, object]]:
    try:
        data = json.loads(PAPER_TABLE1.read_text())
    except OSError:
        return {}
    return {int(r["id"]): r for r in data["rows"]}


PREFIX = "table1_"


def label(scene: str) -> str:
    return PREFIX + scene


def scene_of(run_label: str) -> str:
    return run_label.removeprefix(PREFIX)


def jobs(settings: Settings, out_dir: Path | None) -> list[Job]:
    """One identification run per Table I scene."""
    out: list[Job] = []
    for i, name in enumerate(settings.table1_scenes):
        sc = as_scene(name)
        kind = sc.fixture.kind
        lo, hi = sc.demo_range
        task = task_for_scene(sc, duration=TASK_DURATION[kind] * settings.scale,
                              travel=max(abs(lo), abs(hi)) * settings.scale)
        prof = settings.identification_profile
        spec = RunSpec(
            scene=sc, controller=IDENTIFICATION_CONTROLLER,
            source=EmulatedSource(task, prof, seed=settings.seed + 1 + i),
            duration=settings.max_duration, seed=settings.seed, mismatch=settings.mismatch,
            identify=True, re_enable_after=settings.re_enable_after, name=label(name),
            # the identifier knows the grasp's stated stiffness (services/identifier/compliance.py)
            identifier_config=grasp_config(settings.mismatch.attachment_stiffness),
        )
        truth = ground_truth(sc, settings.mismatch).line(start_pose(sc))
        expected = task.duration * prof.time_scale + LEAD_IN_AND_TAIL
        out.append(Job(spec, out_dir, truth, expected, settings.rrd, settings.csv))
    return out


@dataclass(frozen=True)
class UnstatedStiffness:
    """One constraint identified with no grasp stiffness given (batch fit of the same
    samples): the compliance regressed from the data, and the poses as measured."""

    kind_identified: str
    axis_error_deg: float | None
    r_identified_cm: float | None
    r_error_cm: float | None
    h_identified_mm_per_rad: float | None  # after the type rule (0 for revolute)
    h_fit_mm_per_rad: float | None  # fitted pitch before snapping
    h_error_mm_per_rad: float | None  # |h_identified - h_true|
    pitch_floor_mm_per_rad: float | None  # smallest |h| the rule could call helical
    stiffness_N_per_m: float | None  # regressed from the data (None: not significant)
    stiffness_Nm_per_rad: float | None
    kind_as_measured: str  # the same fit without the compliance (poses as measured)
    h_fit_as_measured_mm_per_rad: float | None
    kind_stated_batch: str  # the same batch fit with the stated stiffness (for comparison)
    axis_error_stated_batch_deg: float | None
    r_error_stated_batch_cm: float | None
    h_error_stated_batch_mm_per_rad: float | None
    samples: int


@dataclass(frozen=True)
class PaperAlgorithmRow:
    """One constraint identified by the paper's Algorithm 1 as printed (the type given)."""

    kind_given: str
    S_identified: list[float]  # base frame, oriented along the demonstrated motion
    axis_error_deg: float
    r_identified_cm: float | None  # |q| (eq. 10)
    r_error_cm: float | None
    h_eq12: float | None  # xi^T eta / (|xi|^2 |eta|), eq. 12 as printed [1/rad]
    h_identified_mm_per_rad: float | None  # xi^T eta / |xi|^2
    h_error_mm_per_rad: float | None  # against the realised pitch (0 for revolute)
    lead_identified_cm_per_rev: float | None  # 2 pi h, compared with the paper's printed h
    med: float  # eq. 13 of the kept line
    fits: int
    accepted_fits: int
    samples: int  # the demonstration's samples (each fit takes 100 of them)


@dataclass(frozen=True)
class Table1Row:
    """One constraint: identified vs realised (ours) and the paper's row beside."""

    id: int
    scene: str
    kind_true: str
    kind_identified: str
    S_identified: list[float] | None  # base frame, oriented along the demonstrated motion
    S_true: list[float]
    axis_error_deg: float | None
    r_identified_cm: float | None
    r_true_cm: float | None
    r_error_cm: float | None
    h_identified_mm_per_rad: float | None
    h_true_mm_per_rad: float | None  # realised (measured on the plant); 0 for revolute
    h_commanded_mm_per_rad: float | None
    h_error_mm_per_rad: float | None
    lead_identified_cm_per_rev: float | None  # 2 pi h, compared with the paper's printed h
    lead_true_cm_per_rev: float | None
    axis_uncertainty_deg: float | None  # 95 % interval half-width of the estimate
    samples: int
    fits: int
    accepted_fits: int
    haptic_warnings: int
    protective_stops: int
    peak_force_N: float
    peak_moment_Nm: float
    travel_reached: float  # fixture coordinate reached [m or rad]
    duration_s: float
    paper_S_id: list[float] | None
    paper_S_gt: list[float] | None
    paper_axis_error_deg: float | None
    paper_r_id_cm: float | None
    paper_r_gt_cm: float | None
    paper_h_id_cm: float | None
    paper_h_gt_cm: float | None
    no_stiffness: UnstatedStiffness | None = None  # the same demonstration, no stiffness given
    paper_algorithm: PaperAlgorithmRow | None = None  # the same samples, Algorithm 1 as printed


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _opt(x: float | None, k: float = 1.0) -> float | None:
    return None if x is None else float(x) * k


def analyse(traj: Trajectory, settings: Settings) -> Table1Row:
    """The Table I row of one identification run."""
    sc = as_scene(traj.scene)
    gt = ground_truth(sc, settings.mismatch)
    est: ConstraintEstimate | None = traj.estimate
    paper = _paper_rows().get(sc.table1_id or -1, {})
    rot = sc.fixture.kind is not FixtureKind.PRISMATIC
    S_id = r_id = h_id = None
    axis_unc = None
    kind_id = "none"
    if est is not None:
        kind_id = str(est.kind)
        S_id = est.base.axis
        r_id = est.base.radius
        h_id = est.base.pitch
        axis_unc = float(est.uncertainty.axis_deg)
    h_true = gt.pitch_realised
    r_err = None if (r_id is None or gt.radius is None) else abs(r_id - gt.radius)
    h_err = None if (h_id is None or h_true is None) else abs(h_id - h_true)
    fq = traj.fixture_q[-1]
    reached = float(fq[0] if sc.fixture.kind is FixtureKind.PRISMATIC else fq[1])
    f = np.linalg.norm(traj.wrench[:, :3], axis=1)
    n = np.linalg.norm(traj.wrench[:, 3:], axis=1)
    p_S_id = paper.get("S_id")
    p_S_gt = paper.get("S_gt")
    p_err = (
        _angle_deg(np.asarray(p_S_id, float), np.asarray(p_S_gt, float))
        if isinstance(p_S_id, list) and isinstance(p_S_gt, list) else None
    )
    return Table1Row(
        id=sc.table1_id or 0,
        scene=sc.name,
        kind_true=str(sc.fixture.kind),
        kind_identified=kind_id,
        S_identified=None if S_id is None else [float(v) for v in S_id],
        S_true=[float(v) for v in gt.axis],
        axis_error_deg=None if S_id is None else _angle_deg(S_id, gt.axis),
        r_identified_cm=_opt(r_id, 100) if rot else None,
        r_true_cm=_opt(gt.radius, 100),
        r_error_cm=_opt(r_err, 100) if rot else None,
        h_identified_mm_per_rad=_opt(h_id, 1000) if rot else None,
        h_true_mm_per_rad=_opt(h_true, 1000),
        h_commanded_mm_per_rad=_opt(gt.pitch_commanded, 1000),
        h_error_mm_per_rad=_opt(h_err, 1000) if rot else None,
        lead_identified_cm_per_rev=_opt(h_id, 200 * math.pi) if rot else None,
        lead_true_cm_per_rev=_opt(h_true, 200 * math.pi),
        axis_uncertainty_deg=axis_unc,
        samples=traj.counters.identifier_samples,
        fits=traj.counters.identifier_fits,
        accepted_fits=traj.counters.identifier_accepted,
        haptic_warnings=traj.counters.haptic_warnings,
        protective_stops=traj.counters.protective_stops,
        peak_force_N=float(f.max()),
        peak_moment_Nm=float(n.max()),
        travel_reached=reached,
        duration_s=float(traj.t[-1]),
        paper_S_id=p_S_id if isinstance(p_S_id, list) else None,
        paper_S_gt=p_S_gt if isinstance(p_S_gt, list) else None,
        paper_axis_error_deg=p_err,
        paper_r_id_cm=_num(paper.get("r_id")),
        paper_r_gt_cm=_num(paper.get("r_gt")),
        paper_h_id_cm=_num(paper.get("h_id")),
        paper_h_gt_cm=_num(paper.get("h_gt")),
        no_stiffness=without_stiffness(traj, sc.fixture.kind, IDENTIFIER_EVERY, gt.axis,
                                       gt.radius, h_true, settings.mismatch.attachment_stiffness),
        paper_algorithm=paper_algorithm(traj, sc.fixture.kind, IDENTIFIER_EVERY, gt.axis,
                                        gt.radius, h_true),
    )


def paper_algorithm(
    traj: Trajectory, sc_kind: FixtureKind, every: int, axis_true: np.ndarray,
    r_true: float | None, h_true: float | None,
) -> PaperAlgorithmRow | None:
    """The demonstration's samples identified by the paper's Algorithm 1, the type given
    (None when the travel never passed the paper's threshold)."""
    poses, wrenches = demonstration_samples(traj, every)
    try:
        est = algorithm1(poses, wrenches, str(sc_kind))
    except ValueError:
        return None
    rot = sc_kind is not FixtureKind.PRISMATIC
    r, h = est.radius, est.pitch
    return PaperAlgorithmRow(
        kind_given=str(sc_kind),
        S_identified=[float(v) for v in est.axis_base],
        axis_error_deg=_angle_deg(est.axis_base, axis_true),
        r_identified_cm=_opt(r, 100),
        r_error_cm=None if r is None or r_true is None else abs(r - r_true) * 100,
        h_eq12=est.h_eq12,
        h_identified_mm_per_rad=_opt(h, 1000),
        h_error_mm_per_rad=(None if not rot or h is None or h_true is None
                            else abs(h - h_true) * 1000),
        lead_identified_cm_per_rev=_opt(h, 200 * math.pi),
        med=est.med,
        fits=len(est.fits),
        accepted_fits=est.accepted,
        samples=len(poses),
    )


def demonstration_samples(traj: Trajectory, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(poses, wrenches) the online identifier was given: state k while the identify level
    of the last tick at or before it was on, every `every`-th state (experiments.lockstep)."""
    m = np.searchsorted(traj.tick_t, traj.t, side="right") - 1
    on = np.zeros(len(traj.t), dtype=bool)
    ok = m >= 0
    on[ok] = traj.identifying[m[ok]]
    k = np.flatnonzero(on & (np.arange(len(traj.t)) % every == 0))
    return traj.pose[k], traj.wrench[k]


def _kind(est: ConstraintEstimate | None) -> str:
    return "none" if est is None else str(est.kind)


def without_stiffness(
    traj: Trajectory, sc_kind: FixtureKind, every: int, axis_true: np.ndarray,
    r_true: float | None, h_true: float | None, stiffness: tuple[float, float] | None,
) -> UnstatedStiffness | None:
    """The demonstration fitted with no grasp stiffness given (see the module docstring),
    beside the same batch fit with the stated `stiffness`."""
    poses, wrenches = demonstration_samples(traj, every)
    try:
        est = identify(poses, wrenches, grasp_config(None))
        raw = identify(poses, wrenches, IdentifierConfig(estimate_compliance=False))
        stated = identify(poses, wrenches, grasp_config(stiffness))
    except IdentificationError:
        return None
    rot = sc_kind is not FixtureKind.PRISMATIC

    def r_err(e: ConstraintEstimate) -> float | None:
        r = e.base.radius
        return None if not rot or r is None or r_true is None else abs(r - r_true) * 100

    def h_err(e: ConstraintEstimate) -> float | None:
        h = e.base.pitch
        return None if not rot or h is None or h_true is None else abs(h - h_true) * 1e3

    ev = est.evidence
    c = ev.grasp_compliance
    r_id = est.base.radius if rot else None
    h_id = est.base.pitch if rot else None
    return UnstatedStiffness(
        kind_identified=_kind(est),
        axis_error_deg=_angle_deg(est.base.axis, axis_true),
        r_identified_cm=_opt(r_id, 100),
        r_error_cm=r_err(est),
        h_identified_mm_per_rad=_opt(h_id, 1000),
        h_fit_mm_per_rad=_opt(ev.pitch_fit, 1000) if rot else None,
        h_error_mm_per_rad=h_err(est),
        pitch_floor_mm_per_rad=_opt(ev.pitch_floor, 1000),
        stiffness_N_per_m=None if c is None or c[0] <= 0 else 1.0 / c[0],
        stiffness_Nm_per_rad=None if c is None or c[1] <= 0 else 1.0 / c[1],
        kind_as_measured=_kind(raw),
        h_fit_as_measured_mm_per_rad=_opt(raw.evidence.pitch_fit, 1000) if rot else None,
        kind_stated_batch=_kind(stated),
        axis_error_stated_batch_deg=_angle_deg(stated.base.axis, axis_true),
        r_error_stated_batch_cm=r_err(stated),
        h_error_stated_batch_mm_per_rad=h_err(stated),
        samples=len(poses),
    )


def _num(x: object) -> float | None:
    return float(x) if isinstance(x, int | float) else None


def usable_line(est: ConstraintEstimate | None) -> bool:
    """An estimate the reshaper may constrain to (a decided type)."""
    return est is not None and est.kind is not ConstraintKind.UNKNOWN


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None else format(x, fmt)


def _vec(v: list[float] | None) -> str:
    return "–" if v is None else "(" + ", ".join(f"{c:+.4f}" for c in v) + ")"


def markdown(rows: list[Table1Row]) -> str:
    """Table I as markdown: ours (identified | realised | error) beside the paper's numbers."""
    head = (
        "| # | constraint | type id | S_id (ours) | S_gt (ours) | axis err [deg] ours / paper "
        "| r_id / r_gt [cm] ours | r_id / r_gt [cm] paper | h_id / h_gt [mm/rad] ours "
        "| lead 2πh id / gt [cm/rev] ours | h_id / h_gt [cm] paper (printed) "
        "| warnings / stops |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        lines.append(
            f"| {r.id} | {r.scene} | {r.kind_identified} | {_vec(r.S_identified)} "
            f"| {_vec(r.S_true)} | {_f(r.axis_error_deg, '.4f')} / {_f(r.paper_axis_error_deg)} "
            f"| {_f(r.r_identified_cm, '.4f')} / {_f(r.r_true_cm, '.4f')} "
            f"| {_f(r.paper_r_id_cm)} / {_f(r.paper_r_gt_cm)} "
            f"| {_f(r.h_identified_mm_per_rad, '.3f')} / {_f(r.h_true_mm_per_rad, '.3f')} "
            f"| {_f(r.lead_identified_cm_per_rev)} / {_f(r.lead_true_cm_per_rev)} "
            f"| {_f(r.paper_h_id_cm)} / {_f(r.paper_h_gt_cm)} "
            f"| {r.haptic_warnings} / {r.protective_stops} |"
        )
    return head + "\n".join(lines) + "\n"


def _mm(cm: float | None) -> float | None:
    return None if cm is None else cm * 10


def markdown_without_stiffness(rows: list[Table1Row]) -> str:
    """Table I with no grasp stiffness given, beside the corrected (stated-stiffness) one."""
    head = (
        "| # | constraint | type: stated k online / stated k batch / no k (compliance from "
        "the data) / no k, as measured | axis err [deg] online / batch / no k "
        "| r err [mm] online / batch / no k | h err [mm/rad] online / batch / no k "
        "| h_id no k (gt) [mm/rad] | fitted h [mm/rad] no k / as measured "
        "| pitch floor no k [mm/rad] | stiffness from the data [N/m, N m/rad] |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        u = r.no_stiffness
        if u is None:
            lines.append(f"| {r.id} | {r.scene} | {r.kind_identified} / – / – / – | – | – | – "
                         "| – | – | – | – |")
            continue
        lines.append(
            f"| {r.id} | {r.scene} | {r.kind_identified} / {u.kind_stated_batch} / "
            f"{u.kind_identified} / {u.kind_as_measured} | {_f(r.axis_error_deg, '.4f')} / "
            f"{_f(u.axis_error_stated_batch_deg, '.4f')} / {_f(u.axis_error_deg, '.4f')} "
            f"| {_f(_mm(r.r_error_cm), '.3f')} / {_f(_mm(u.r_error_stated_batch_cm), '.3f')} / "
            f"{_f(_mm(u.r_error_cm), '.3f')} | {_f(r.h_error_mm_per_rad, '.3f')} / "
            f"{_f(u.h_error_stated_batch_mm_per_rad, '.3f')} / {_f(u.h_error_mm_per_rad, '.3f')}"
            f" | {_f(u.h_identified_mm_per_rad, '.3f')} ({_f(r.h_true_mm_per_rad, '.3f')}) "
            f"| {_f(u.h_fit_mm_per_rad, '.3f')} / {_f(u.h_fit_as_measured_mm_per_rad, '.3f')} "
            f"| {_f(u.pitch_floor_mm_per_rad, '.3f')} "
            f"| {_f(u.stiffness_N_per_m, '.4g')}, {_f(u.stiffness_Nm_per_rad, '.4g')} |"
        )
    return head + "\n".join(lines) + "\n"


def markdown_paper_algorithm(rows: list[Table1Row]) -> str:
    """Table I by the paper's Algorithm 1 as printed, beside ours and the paper's numbers."""
    head = (
        "| # | constraint | type given | S_id (Algorithm 1) | axis err [deg] Algorithm 1 / "
        "ours / paper | r_id [cm] Algorithm 1 / ours / gt | r_id / r_gt [cm] paper "
        "| h [mm/rad] Algorithm 1 / ours / gt | lead 2πh [cm/rev] Algorithm 1 / ours "
        "| h_id / h_gt [cm] paper (printed) | h eq. 12 as printed [1/rad] | MED "
        "| fits / accepted |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        a = r.paper_algorithm
        if a is None:
            lines.append(f"| {r.id} | {r.scene} | {r.kind_true} | no identification "
                         "(the travel never passed the threshold) | – | – | – | – | – | – "
                         "| – | – | – |")
            continue
        lines.append(
            f"| {r.id} | {r.scene} | {a.kind_given} | {_vec(a.S_identified)} "
            f"| {_f(a.axis_error_deg, '.3f')} / {_f(r.axis_error_deg, '.4f')} / "
            f"{_f(r.paper_axis_error_deg)} | {_f(a.r_identified_cm, '.3f')} / "
            f"{_f(r.r_identified_cm, '.3f')} / {_f(r.r_true_cm, '.3f')} "
            f"| {_f(r.paper_r_id_cm)} / {_f(r.paper_r_gt_cm)} "
            f"| {_f(a.h_identified_mm_per_rad, '.3f')} / {_f(r.h_identified_mm_per_rad, '.3f')}"
            f" / {_f(r.h_true_mm_per_rad, '.3f')} | {_f(a.lead_identified_cm_per_rev)} / "
            f"{_f(r.lead_identified_cm_per_rev)} | {_f(r.paper_h_id_cm)} / "
            f"{_f(r.paper_h_gt_cm)} | {_f(a.h_eq12, '.4g')} | {a.med:.3g} "
            f"| {a.fits} / {a.accepted_fits} |"
        )
    return head + "\n".join(lines) + "\n"
