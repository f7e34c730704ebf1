"""The whole-task summary (pure): what `screwrail run summary` writes to summary.json.

Same format as `make demo`'s summary (screwrail/demo/summary.py: ``screw`` from
`screw_comparison`, ``estimate``, ``phases`` from `phase_summary`), plus the scenario, the
deviation of the constrained part's TCP path from the identified constraint, the safety
events, and the verdict: the door came out revolute, axis within 1 deg and axis point within
5 mm of the fixture's, and no protective stop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from experiments.scenes import GroundTruth
from schemas import ConstraintEstimate
from schemas.convert import constraint_line
from screwrail.demo.observer import PhaseData
from screwrail.demo.summary import (
    AXIS_TOLERANCE_DEG,
    POINT_TOLERANCE_MM,
    phase_summary,
    screw_comparison,
)
from services.metrics.path import path_deviation

FORMAT = "screwrail.summary"


@dataclass
class Constrained:
    """TCP positions [m] (base frame) and contact-force peak of the constrained part."""

    positions: list[list[float]] = field(default_factory=list)
    force_peak_N: float = 0.0


def deviation(est: ConstraintEstimate | None, part: Constrained) -> dict[str, Any]:
    """Distance [mm] of the constrained part's TCP path from the identified constraint."""
    if est is None or not part.positions:
        return {"n": 0, "median_mm": None, "p99_mm": None, "max_mm": None}
    mm = path_deviation(constraint_line(est), np.asarray(part.positions)).distances_mm
    return {"n": int(mm.size), "median_mm": float(np.median(mm)),
            "p99_mm": float(np.percentile(mm, 99)), "max_mm": float(mm.max())}


def realtime_loop(last: Mapping[str, int], first: Mapping[str, int] | None = None,
                  longest_stall_ms: float | None = None,
                  scheduling: str | None = None) -> dict[str, Any]:
    """The real-time loop's figures from the simulator's NodeStats counters between two of
    them (`first` None: since the start): the keys bench/loop.py reports as
    ``stack.realtime_loop``. On-time: the torque applied within 0.5 ms of the deadline;
    missed: periods applied without a fresh torque (a stall's periods on the wall-clock plant
    included). `longest_stall_ms` default: the whole run's (``rt.longest_stall_us``)."""
    base = first or {}

    def delta(name: str) -> int:
        return int(last.get(name, 0)) - int(base.get(name, 0))

    periods = delta("rt.periods")
    stall = (last.get("rt.longest_stall_us", 0) / 1e3 if longest_stall_ms is None
             else longest_stall_ms)
    return {
        "periods": periods,
        "on_time_fraction": delta("rt.on_time") / periods if periods else float("nan"),
        "missed_cycles": delta("missed_cycles"),
        "missed_fraction": delta("missed_cycles") / periods if periods else 0.0,
        "longest_stall_ms": stall,
        "watchdog_trips": delta("watchdog_trips"),
        "resyncs": delta("resyncs"),
        "catch_up_steps": delta("catch_up_steps"),
        "scheduling": scheduling or ("SCHED_FIFO" if last.get("rt.fifo") else "normal"),
    }


def verdict(screw: dict[str, Any] | None, protective_stops: int) -> dict[str, Any]:
    """Pass/fail of the whole task, with every reason it failed."""
    reasons = []
    if screw is None:
        reasons.append("no constraint was identified")
    else:
        if screw["kind"] != "revolute":
            reasons.append(f"identified kind {screw['kind']}, not revolute")
        if not screw["axis_error_deg"] <= AXIS_TOLERANCE_DEG:
            reasons.append(f"axis error {screw['axis_error_deg']:.3f} deg > "
                           f"{AXIS_TOLERANCE_DEG} deg")
        loc = screw["axis_location_error_mm"]
        if loc is None or not loc <= POINT_TOLERANCE_MM:
            reasons.append(f"axis point error {_f(loc, '.2f')} mm > {POINT_TOLERANCE_MM} mm")
    if protective_stops:
        reasons.append(f"{protective_stops} protective stop(s)")
    return {"passed": not reasons, "reasons": reasons,
            "tolerance": {"axis_deg": AXIS_TOLERANCE_DEG, "point_mm": POINT_TOLERANCE_MM,
                          "protective_stops": 0}}


def build(*, scenario: str, description: str, clock: str, seed: int, wall_s: float,
          data: PhaseData, estimate: ConstraintEstimate | None, truth: GroundTruth,
          travel: float, part: Constrained, scene: str, scene_description: str,
          out: str) -> dict[str, Any]:
    """The summary document (module docstring)."""
    phase = phase_summary(data, wall_s, {}, (), 0, 0)
    screw = None if estimate is None else screw_comparison(estimate, truth, travel)
    return {
        "format": FORMAT, "version": 1,
        "scenario": scenario, "scenario_description": description,
        "clock": clock, "seed": seed, "wall_s": wall_s,
        "scene": scene, "scene_description": scene_description,
        "truth_source": "scene fixture (MuJoCo hinge: exact axis; experiments.scenes."
                        "ground_truth with the simulator's default mismatch)",
        "screw": screw,
        "estimate": None if estimate is None else estimate.model_dump(mode="json"),
        "constraint": None if estimate is None else {
            "kind": estimate.kind, "axis": list(estimate.axis),
            "point": None if estimate.point is None else list(estimate.point),
            "pitch_m_per_rad": estimate.pitch,
            "uncertainty": estimate.uncertainty.model_dump(mode="json"),
        },
        "deviation_from_constraint": deviation(estimate, part),
        "realtime_loop": (realtime_loop(data.stats.get("simulator", {}))
                          if clock == "realtime" else None),
        "force_peak_N": phase["force_peak_N"],
        "force_peak_constrained_N": part.force_peak_N,
        "safety": {"protective_stops": phase["protective_stops"],
                   "watchdog_trips": phase["watchdog_trips"], "faults": phase["faults"],
                   "haptic_warnings": phase["haptic_warnings"],
                   "holds": int(phase["simulator_counters"].get("sim.safe_hold_steps", 0)),
                   "events": phase["events"]},
        "phases": {scenario: phase},
        "verdict": verdict(screw, phase["protective_stops"]),
        "files": {"summary": out},
    }


def text(s: dict[str, Any]) -> str:
    """The printed summary."""
    v = s["verdict"]
    lines = [f"screwrail summary: scenario {s['scenario']} ({s['clock']}, seed {s['seed']}), "
             f"{s['wall_s']:.0f} s wall"]
    sc = s["screw"]
    if sc is None:
        lines.append("  no constraint identified")
    else:
        lines.append(
            f"  identified {sc['kind']} (true {sc['kind_true']}): axis error "
            f"{sc['axis_error_deg']:.3f} deg, axis point error "
            f"{_f(sc['axis_location_error_mm'], '.2f')} mm, radius {_f(sc['radius_m'], '.4f')} m"
            f" (true {_f(sc['radius_true_m'], '.4f')}), pitch {_f(sc['pitch_m_per_rad'], '.5f')}"
            f" m/rad, uncertainty {_f(sc['uncertainty_axis_deg'], '.3f')} deg")
    d = s["deviation_from_constraint"]
    lines.append(f"  constrained part: deviation from the constraint median/p99/max "
                 f"{_f(d['median_mm'], '.2f')}/{_f(d['p99_mm'], '.2f')}/{_f(d['max_mm'], '.2f')}"
                 f" mm ({d['n']} samples), peak contact force "
                 f"{s['force_peak_constrained_N']:.1f} N (whole task {s['force_peak_N']:.1f} N)")
    sa = s["safety"]
    lines.append(f"  safety: {sa['protective_stops']} protective stops, {sa['watchdog_trips']} "
                 f"watchdog trips, {sa['faults']} faults, {sa['haptic_warnings']} haptic "
                 f"warnings, {sa['holds']} safe-hold steps")
    rt = s.get("realtime_loop")
    if rt:
        lines.append(f"  real-time loop ({rt['scheduling']}): {rt['periods']} periods, on time "
                     f"{100 * rt['on_time_fraction']:.1f} %, missed {rt['missed_cycles']} "
                     f"({100 * rt['missed_fraction']:.1f} %), longest stall "
                     f"{rt['longest_stall_ms']:.1f} ms, {rt['watchdog_trips']} watchdog trips, "
                     f"{rt['resyncs']} resyncs")
    lines.append("  verdict: " + ("PASS" if v["passed"] else "FAIL: " + "; ".join(v["reasons"])))
    lines.append(f"  wrote {s['files']['summary']}")
    return "\n".join(lines)


def _f(v: float | None, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)
