"""Write a suite's outputs: one JSON of metrics per experiment, the figures, report.md.

Every number is put beside the paper's finding; each finding is checked and the report says
"agrees" or "differs" with the numbers behind it. Explanations of differences are stated
from what the run shows (e.g. whether the energy-flow bound was ever active), not tuned away.
"""

from __future__ import annotations

import math
from dataclasses import asdict, fields
from pathlib import Path
from typing import TYPE_CHECKING

from experiments import free_motion, interaction, sensitivity, table1
from experiments.jsonio import write_json
from experiments.plots import fig8_paths, fig9_deviation, fig10_contact
from experiments.run_metrics import OSCILLATION_THRESHOLD_N
from experiments.settings import (
    DOOR_IDENTIFICATION_SCENE,
    FREE_MOTION_SCENE,
    INTERACTION_REPORTED,
    Settings,
)
from services.operator_bridge.emulated_operator import OperatorProfile

if TYPE_CHECKING:
    from experiments.suite import SuiteResult

PAPER_FREE = ("N1 deviates significantly; N2 adheres better but does not fully restrict the "
              "motion; N3 and N4 deviate far less than N1 and N2; N4 slightly more than N3.")
PAPER_INTERACTION = ("C1 unstable (severe force oscillation) and protective stops in all "
                     "constraints; C2, C3 less oscillatory but still large contact forces; C4 "
                     "the lowest contact force, no stop; C4 below C3.")


def _profile(p: OperatorProfile) -> str:
    d = asdict(p)
    return ", ".join(f"{k} = {v}" for k, v in d.items() if k != "name")


def setup_markdown(settings: Settings) -> str:
    """The set-up, stated before any result (same for every controller)."""
    return "\n".join([
        "## Set-up (chosen before the results; the same for every controller)",
        "",
        f"- Plant / model mismatch: {settings.mismatch.description()}",
        f"- Identification operator (Table I): profile `{settings.identification_profile.name}`:"
        f" {_profile(settings.identification_profile)}.",
        f"- Teleoperation operator (free motion, interaction; recorded under N1 / C4, replayed"
        f" into the others): profile `{settings.teleoperation_profile.name}`: "
        f"{_profile(settings.teleoperation_profile)}.",
        "- Haptic warning at |f| > 30 N or |n| > 15 Nm (controller); the emulated operator "
        "stops after its reaction delay, waits, resumes. A replayed stream cannot react.",
        "- Protective stop (simulator) at 100 N / 30 Nm: safe hold; the controller goes to "
        f"`hold`; {settings.re_enable_after:g} s later the stop is released (operator "
        "re-enable), the controller re-seeds its nominal robot from the real one, the reshaper "
        "restarts from the current pose. Every stop is counted.",
        "- Gains: eq. 24 (identification, configuration IDENT = modified admittance), eq. 25 "
        "(N1, N2, C1-C3, virtual fixture), eq. 26 (N3, N4, C4), bound c = (10, 10, 8, 6, 5, 3)"
        " Nm (N4, C3, C4, IDENT); NRIC gains as in services/controller/configs.py.",
        "- Clock: one process, lock-step on simulated time (1 kHz plant and controller, 50 Hz"
        " operator and reshaper, identifier at 100 Hz); seed "
        f"{settings.seed}; task scale {settings.scale:g}.",
        "- Pitch unit: the paper prints h in cm without a per-angle unit; the scenes read it "
        "as the lead per revolution (3 cm/rev = 4.77 mm/rad). We report h in mm/rad and "
        "compare the paper's printed numbers with our lead 2πh in cm/rev.",
        "",
    ])


def _agree(ok: bool) -> str:
    return "**agrees**" if ok else "**differs**"


def table1_findings(rows: list[table1.Table1Row]) -> str:
    rot = [r for r in rows if r.kind_true != "prismatic"]
    hel = [r for r in rows if r.kind_true == "helical"]
    rev = [r for r in rows if r.kind_true == "revolute"]
    out = []
    ax = [r.axis_error_deg for r in rows if r.axis_error_deg is not None]
    pax = [r.paper_axis_error_deg for r in rows if r.paper_axis_error_deg is not None]
    missing = [r.scene for r in rows if r.S_identified is None]
    if missing:
        out.append(f"- No estimate for {', '.join(missing)}.")
    if ax:
        out.append(f"- Axis error: ours max {max(ax):.4f} deg, paper max {max(pax):.2f} deg."
                   if pax else f"- Axis error: ours max {max(ax):.4f} deg.")
    re = [r.r_error_cm for r in rot if r.r_error_cm is not None]
    if re:
        out.append(f"- Radius error: ours max {max(re) * 10:.3f} mm, paper max 1.8 mm "
                   "(|25.09 - 25|, |30.18 - 30|, ...).")
    he = [abs((r.lead_identified_cm_per_rev or 0) - (r.lead_true_cm_per_rev or 0))
          for r in hel if r.lead_identified_cm_per_rev is not None]
    if he:
        out.append(f"- Helical pitch as lead: ours max error {max(he) * 10:.3f} mm/rev against "
                   "the realised lead; paper max 0.61 cm (printed units).")
    sp = [abs(r.lead_identified_cm_per_rev) for r in rev
          if r.lead_identified_cm_per_rev is not None]
    if sp:
        out.append(f"- Revolute joints: spurious pitch, ours |lead| max {max(sp):.2f} cm/rev "
                   f"({max(sp) / (0.2 * math.pi):.2f} mm/rad; a joint typed revolute has its "
                   "pitch set to 0 by the type rule, the fitted pitch is in the reason of its "
                   "estimate); the paper's printed spurious h is 0.95-1.21 cm.")
    wrong = [f"{r.scene} -> {r.kind_identified}" for r in rows
             if r.kind_identified not in ("none", r.kind_true)]
    if wrong:
        out.append("- Type decided by our identifier differs from the fixture for: "
                   + ", ".join(wrong) + ". The paper is told the type (\"prismatic case\"); "
                   "ours decides it from the data (services/identifier/classify.py), and a "
                   "revolute demonstration whose fitted pitch is significantly non-zero is "
                   "called helical. The screw parameters are reported as fitted.")
    return "\n".join(out) + "\n"


def free_findings(rows: list[free_motion.DeviationRow]) -> str:
    by = {r.controller: r for r in rows}
    if not all(c in by for c in ("N1", "N2", "N3", "N4")):
        return ""
    n1, n2, n3, n4 = (by[c] for c in ("N1", "N2", "N3", "N4"))
    worst_lie = max(n3.max_mm_truth, n4.max_mm_truth)
    best_pd = min(n1.max_mm_truth, n2.max_mm_truth)
    out = [
        f"- N3/N4 vs N1/N2 (max deviation, ground truth): {n3.max_mm_truth:.1f} / "
        f"{n4.max_mm_truth:.1f} mm vs {n1.max_mm_truth:.1f} / {n2.max_mm_truth:.1f} mm "
        f"(ratio {worst_lie / max(best_pd, 1e-9):.2f}): "
        f"{_agree(worst_lie < 0.5 * best_pd)} with \"far less\".",
        f"- N2 vs N1: {n2.max_mm_truth:.1f} vs {n1.max_mm_truth:.1f} mm max, "
        f"{n2.rms_mm_truth:.1f} vs {n1.rms_mm_truth:.1f} mm RMS: "
        f"{_agree(n2.rms_mm_truth < n1.rms_mm_truth)} with \"better adherence\".",
        f"- N4 vs N3: {n4.rms_mm_truth:.3f} vs {n3.rms_mm_truth:.3f} mm RMS, "
        f"{n4.max_mm_truth:.3f} vs {n3.max_mm_truth:.3f} mm max: "
        f"{_agree(n4.rms_mm_truth > n3.rms_mm_truth)} with \"N4 slightly higher\""
        + (f" (N4's bound was active in {n4.bound_active_steps} steps"
           + ("; below the bound N4 = N3" if n4.bound_active_steps == 0 else "") + ")") + ".",
    ]
    return "\n".join(out) + "\n"


def interaction_findings(rows: list[interaction.ContactRow]) -> str:
    scenes = list(dict.fromkeys(r.scene for r in rows))
    by = {(r.scene, r.controller): r for r in rows}
    out = []
    c1_stops = [by[(s, "C1")].protective_stops for s in scenes]
    out.append(f"- C1 protective stops per scene {dict(zip(scenes, c1_stops, strict=True))}: "
               f"{_agree(all(n > 0 for n in c1_stops))} with \"stops in all constraints\".")
    for s in scenes:
        r = {c: by[(s, c)] for c in ("C1", "C2", "C3", "C4")}
        lowest = min(r.values(), key=lambda x: x.force_peak_N).controller
        c4 = r["C4"]
        out.append(
            f"- {s}: peak |f| C1 {r['C1'].force_peak_N:.1f}, C2 {r['C2'].force_peak_N:.1f}, "
            f"C3 {r['C3'].force_peak_N:.1f}, C4 {c4.force_peak_N:.1f} N; lowest: {lowest}; C4 "
            f"stops {c4.protective_stops}: {_agree(lowest == 'C4' and c4.protective_stops == 0)}"
            f" with \"C4 lowest, no stop\"; C4 < C3: "
            f"{_agree(c4.force_peak_N < r['C3'].force_peak_N)}."
        )
        if r["C3"].energy_flow_clipped_steps == 0:
            out.append(
                f"  - {s}: the NRIC torque never reached the bound c in C3 (0 clipped steps),"
                " so C3 behaves exactly like C1 here: the bounded energy flow only acts when"
                " the nominal and real robots separate by more than ~2 mrad per joint.")
    stopless = [s for s, n in zip(scenes, c1_stops, strict=True) if n == 0]
    if stopless:
        out.append(
            "- Why C1 does not become unstable here (our reading of the numbers above): in"
            " our admittance structure the nominal robot is driven by the measured wrench"
            " (J_ftᵀF), so when the fixture blocks the real robot the proxy is pushed back as"
            " well and the NRIC error stays small: C3's bound was never reached (0 clipped"
            " steps), i.e. |τ_a| < c throughout. The plant's only sensor/proxy"
            " non-collocation is the stated F/T low-pass (100 Hz), 2 ms delay and the 30 kN/m"
            " grasp, which at the eq. 25 gains leave the loop stable. The paper's C1"
            " instability presumably comes from dynamics of its real robot that this mismatch"
            " model does not contain (joint elasticity, a stiffer rigid attachment, larger"
            " sensor delay); we did not change the mismatch, the gains or the limits to"
            " produce it.")
    return "\n".join(out) + "\n"


QUESTIONS: tuple[tuple[str, str, str, bool], ...] = (
    # (question of experiments.sensitivity, as asked, the paper's finding, reproduced when
    #  every answer is yes (True) / when some answer is yes (False))
    (sensitivity.Q_C1, "Does C1 oscillate and stop on each fixture?",
     "C1 oscillates severely and hits protective stops on all three constraints", True),
    (sensitivity.Q_C3, "Does C3 differ from C1?",
     "C2 and C3 oscillate less than C1 but still reach large contact forces", True),
    (sensitivity.Q_C4, "Is C4's peak force at most 1/3 of C3's, with 0 protective stops?",
     "C4 keeps the contact force low, with no stop (the 1/3 is our aim, not the paper's "
     "figure)", True),
    (sensitivity.Q_N3_ATTACHED, "Can N3 (C4 without the bound) be used for interaction?",
     "N3 cannot be used for interaction", False),
    (sensitivity.Q_N4, "Does N4 deviate more than N3 in free motion (a mean difference "
     "larger than the spread over the three seeds)?",
     "in free motion N4 deviates slightly more than N3", True),
)


def _scene_name(scene: str) -> str:
    return sensitivity.SHORT_SCENES.get(scene, scene)


def questions_markdown(answers: list[sensitivity.Answer],
                       only: tuple[str, ...] | None = None) -> list[str]:
    """Each declared question: a plain overall answer, the paper's finding, whether it
    reproduces, and the per-fixture answers with their numbers."""
    lines: list[str] = []
    for q, ask, paper, every in QUESTIONS:
        if only is not None and q not in only:
            continue
        got = [a for a in answers if a.question == q]
        if not got:
            continue
        yes = [_scene_name(a.scene) for a in got if a.yes]
        unresolved = [a for a in got if a.yes is None]
        if q == sensitivity.Q_N3_ATTACHED:
            overall = (f"**no**: N3 attached stops or oscillates on {', '.join(yes)}"
                       if yes else "**yes** here: N3 attached neither stops nor oscillates "
                       "on any fixture")
            holds = bool(yes)
        elif unresolved:
            overall = "**not resolved**"
            holds = False
        else:
            n = len(got)
            overall = ("**yes**" if len(yes) == n else "**no**" if not yes
                       else f"**on {len(yes)} of {n}** ({', '.join(yes)})")
            holds = len(yes) == n if every else bool(yes)
        lines.append(f"- {ask} {overall}. Paper: {paper}: "
                     + ("**reproduces**." if holds else "**does not reproduce**."))
        lines += [f"  - {_scene_name(a.scene)}: {a.text}" for a in got]
    return lines


def headline_markdown(res: SuiteResult) -> list[str]:
    """report.md's headline section: the headline regime's runs and the declared questions."""
    h = res.headline
    assert h is not None
    c = h.cell
    return [
        "## Headline regime: the plant most like the paper's set-up", "",
        "The regime declared before any run (docs/experiments.md, \"The headline regime\"): "
        f"NRIC bandwidth ω = {c.omega:g} rad/s, a bolted attachment of {c.k:.0e} N/m and "
        f"{c.rotational_stiffness:.0f} N m/rad, an RFT80-class F/T sensor (`{c.ft}`), joint "
        f"friction ×{c.friction:g} with Stribeck and joint-to-joint spread, 1 ms actuator "
        f"delay, joint elasticity {'on' if c.elastic else 'off'}. It is the sensitivity "
        "grid's headline cell, run by the same code (`screwrail experiment sensitivity --cell "
        "headline` gives the same numbers for seed 0).", "",
        f"Plant: {h.mismatch}", "",
        "Constraint given to C2, C4 and N3 (attached) and to N3, N4 (free door): the "
        "fixture's ground truth, not re-identified (the Table I runs are in the default "
        "plant). Interaction: C4 records the careless operator on each fixture (seed "
        f"{c.seeds[0]}); C1-C3 and N3 attached replay its stream. Free motion: N1 records "
        f"on the detached door with seeds {', '.join(map(str, c.seeds))}; N3 and N4 replay "
        "it. These runs write no per-run files.", "",
        *sensitivity.cell_table(h.runs), "",
        "### The declared questions, answered for the headline regime", "",
        f"Oscillation: RMS of |f| after a 5 Hz high-pass, above "
        f"{OSCILLATION_THRESHOLD_N:g} N; C3 differs from C1 when its peak differs by more "
        "than 5 % or its bound acts. Nothing was tuned to these answers.", "",
        *questions_markdown(h.answers), "",
    ]


def _headline_json(h: sensitivity.CellResult, free: bool) -> dict[str, object]:
    """The headline regime's free-motion (``free``) or interaction runs and answers."""
    c = h.cell

    def mine(key: str) -> bool:
        return key.startswith(f"{FREE_MOTION_SCENE}/") == free

    return {"cell": c.name, "omega_rad_s": c.omega, "k_N_m": c.k,
            "k_rot_Nm_rad": c.rotational_stiffness, "ft": c.ft, "friction": c.friction,
            "elasticity": c.elastic, "seeds": list(c.seeds), "constraint": "ground truth",
            "mismatch": h.mismatch, "runs": {k: m for k, m in h.runs.items() if mine(k)},
            "verdicts": {a.key: a.text for a in h.answers
                         if (a.question == sensitivity.Q_N4) == free}}


def write_outputs(res: SuiteResult, which: set[str]) -> list[Path]:
    """JSON per experiment, PNG figures and report.md in res.out_dir."""
    out = res.out_dir
    files: list[Path] = []
    s = res.settings
    md = ["# screwrail: paper section IV reproduced in simulation", "",
          "Regenerate: `screwrail experiment all --out DIR --seed "
          f"{s.seed}` (or `python -m experiments.cli all --out DIR`).", "",
          setup_markdown(s)]
    if res.headline is not None:
        md += headline_markdown(res)
        if res.headline_scenes:
            cell = res.headline.cell
            hf = fig10_contact(
                {sc: [res.runs[sensitivity.run_label(cell, None, interaction.label(sc, c))]
                      for c in ("C1", "C2", "C3", "C4", "N3")]
                 for sc in res.headline_scenes},
                out / "headline_fig10_interaction_contact.png")
            files.append(hf)
            md += [f"![Headline regime, Fig. 10]({hf.name})", ""]
    if res.table1_complete:
        files.append(write_json({
            "experiment": "table1", "settings": _settings_json(s),
            "pitch_comparison": "paper h printed in cm read as lead per revolution; our lead"
                                " 2*pi*h [cm/rev] is compared with it, h itself in mm/rad",
            "rows": res.table1_rows,
            "runs": {r.scene: _run_json(res, table1.label(r.scene)) for r in res.table1_rows},
        }, out / "table1.json"))
        md += ["## Table I: identification (paper IV-A)", "",
               "Ours: identified (online, Algorithm 1) vs the fixture's realised values; S in"
               " the base frame, oriented along the demonstrated motion (the paper orients"
               " the revolute S_gt as +z; our door opens toward the robot, so ours is -z:"
               " the axis error is the angle between the oriented axes). h_gt ours = the"
               " realised pitch measured on the plant (commanded 4.77 / 23.87 mm/rad).", "",
               table1.markdown(res.table1_rows), "", table1_findings(res.table1_rows), "",
               "### Table I with no grasp stiffness given", "",
               "The same demonstrations fitted in one batch without the grasp's stiffness:"
               " its compliance regressed from the data (deviation from the fitted motion on"
               " the wrench), and the poses as measured; beside the corrected (stated"
               " stiffness, online) result.", "",
               table1.markdown_without_stiffness(res.table1_rows), "",
               "### Table I by the paper's Algorithm 1 as printed", "",
               "The same samples identified by the paper's Algorithm 1 as an identifier mode"
               " (services/identifier/paper.py): the type given, the poses as measured (no"
               " grasp correction), N = 100 raw samples per fit, a fit each time the travel"
               " from T0 passes another 10 cm (prismatic) / 10° (revolute, helical), a line"
               " kept only when its MED (eq. 13) is smaller, S, q and h by eqs. 10-12 in raw"
               " λ coordinates. Beside it ours (online, stated stiffness) and the paper's"
               " printed numbers. h in mm/rad is ξᵀη/|ξ|²; eq. 12 as printed divides it by"
               " |η| as well, which is no length (its column).", "",
               table1.markdown_paper_algorithm(res.table1_rows), ""]
    if res.free_rows and res.free_constraint is not None:
        fm = [res.runs[free_motion.label(c)] for c in ("N1", "N2", "N3", "N4")]
        f8 = fig8_paths(fm, free_motion.truth_line(s), res.free_constraint.identified,
                        out / "fig8_free_motion_paths.png")
        f9 = fig9_deviation(res.free_series, out / "fig9_free_motion_deviation.png")
        files += [f8, f9]
        files.append(write_json({
            "experiment": "free-motion", "settings": _settings_json(s),
            "constraint": res.free_constraint.source,
            "window_s": res.free_rows[0].window_s, "rows": res.free_rows,
            "runs": {c: _run_json(res, free_motion.label(c)) for c in ("N1", "N2", "N3", "N4")},
            **({"headline": _headline_json(res.headline, True)}
               if res.headline is not None else {}),
        }, out / "free_motion.json"))
        md += ["## Free motion in the default plant: door, detached (paper IV-B, Figs. 8-9)",
               "",
               f"Constraint used by N2-N4: {res.free_constraint.source}. Deviation of the TCP"
               " position from the constraint path during teleoperation (the N1 run's"
               f" operator motion window {res.free_rows[0].window_s[0]:.2f}-"
               f"{res.free_rows[0].window_s[1]:.2f} s), against the fixture's ground-truth"
               " path and against the identified line.", "",
               free_motion.markdown(res.free_rows), "", f"Paper: {PAPER_FREE}", "",
               free_findings(res.free_rows), "",
               f"![Fig. 8]({f8.name})", "", f"![Fig. 9]({f9.name})", ""]
    if res.interaction_rows:
        by_scene = {
            sc: [res.runs[interaction.label(sc, c)] for c in ("C1", "C2", "C3", "C4")]
            for sc in res.interaction_constraints
        }
        f10 = fig10_contact(by_scene, out / "fig10_interaction_contact.png")
        files.append(f10)
        files.append(write_json({
            "experiment": "interaction", "settings": _settings_json(s),
            "constraints": {k: v.source for k, v in res.interaction_constraints.items()},
            "rows": res.interaction_rows,
            "runs": {lab: _run_json(res, lab) for lab in
                     (interaction.label(sc, c) for sc in by_scene
                      for c in INTERACTION_REPORTED)},
            **({"headline": _headline_json(res.headline, False)}
               if res.headline is not None and res.headline_scenes else {}),
        }, out / "interaction.json"))
        attached = {f"{r.scene}/{r.controller}": asdict(r) for r in res.interaction_rows}
        md += ["## Interaction in the default plant: attached (paper IV-C, Fig. 10)", "",
               "Constraints used by C4 (projection) and C2 (virtual fixture): "
               + "; ".join(f"{k}: {v.source}" for k, v in res.interaction_constraints.items())
               + ".", "", interaction.markdown(res.interaction_rows), "",
               f"Paper: {PAPER_INTERACTION}", "", interaction_findings(res.interaction_rows),
               *questions_markdown(sensitivity.answers(attached, tuple(by_scene), {}),
                                   only=(sensitivity.Q_N3_ATTACHED,)),
               "", f"![Fig. 10]({f10.name})", ""]
    md += ["## Runs", "", "Each run: `runs/<label>.csv` (t,x,y,z,qx,qy,qz,qw,fx,fy,fz,mx,my,"
           "mz: TCP pose from the nominal model on the real joint state, measured wrench) and"
           " `runs/<label>.rrd` (Rerun, written by services/telemetry's core).", "",
           "| run | sim time [s] | wall [s] | haptic warnings | protective stops |",
           "|---|---|---|---|---|"]
    for lab, tr in res.runs.items():
        md.append(f"| {lab} | {tr.t[-1]:.2f} | {tr.wall_time_s:.1f} | "
                  f"{tr.counters.haptic_warnings} | {tr.counters.protective_stops} |")
    md += ["", f"Wall time of the suite: {res.wall_time_s:.0f} s ("
           + ", ".join(f"{k} {v:.0f} s" for k, v in res.phase_wall_s.items())
           + f"; {s.jobs} worker process(es)).", ""]
    if res.free_constraint is None and "free-motion" in which:
        md.append("Free motion: not run.")
    report = out / "report.md"
    report.write_text("\n".join(md))
    files.append(report)
    return files


def _settings_json(s: Settings) -> dict[str, object]:
    return {
        "seed": s.seed, "scale": s.scale, "mismatch": s.mismatch.description(),
        "identification_profile": asdict(s.identification_profile),
        "teleoperation_profile": asdict(s.teleoperation_profile),
        "re_enable_after_s": s.re_enable_after, "max_duration_s": s.max_duration,
        "door_identification_scene": DOOR_IDENTIFICATION_SCENE,
    }


def _run_json(res: SuiteResult, lab: str) -> dict[str, object]:
    tr = res.runs[lab]
    return {
        "label": lab, "scene": tr.scene, "controller": tr.controller,
        "sim_time_s": float(tr.t[-1]), "wall_time_s": tr.wall_time_s,
        "counters": {f.name: getattr(tr.counters, f.name) for f in fields(tr.counters)},
        "events": [{"t": e.t, "kind": e.kind, "detail": e.detail} for e in tr.events],
        "motion_window_s": tr.motion_window,
    }
