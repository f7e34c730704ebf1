"""The demo's summary: identified vs true screw, contact force C3 vs C4, safety, latency."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from experiments.scenes import GroundTruth
from schemas import ConstraintEstimate
from screwrail.demo.observer import PhaseData

AXIS_TOLERANCE_DEG = 1.0
POINT_TOLERANCE_MM = 5.0


def screw_comparison(est: ConstraintEstimate, truth: GroundTruth, travel: float
                     ) -> dict[str, Any]:
    """Axis angle [deg], axis location [mm] (distance of the estimate's axis point from the
    true axis line), radius and pitch of the estimate against the fixture's realised screw.
    Within tolerance: axis < 1 deg, axis point < 5 mm from the true axis, and the pitch error
    moves the path < 5 mm along the axis over the demonstrated travel [rad]; the kind is
    reported separately (``kind_correct``)."""
    a = np.asarray(est.axis, dtype=float)
    a /= np.linalg.norm(a)
    at = np.asarray(truth.axis, dtype=float)
    angle = math.degrees(math.acos(float(np.clip(a @ at, -1.0, 1.0))))
    out: dict[str, Any] = {
        "kind": est.kind, "kind_true": str(truth.kind),
        "axis": [float(v) for v in a], "axis_true": [float(v) for v in at],
        "axis_error_deg": angle,
        "point": None if est.point is None else [float(v) for v in est.point],
        "point_true": None if truth.point is None else [float(v) for v in truth.point],
        "radius_m": est.radius, "radius_true_m": truth.radius,
        "pitch_m_per_rad": est.pitch, "pitch_true_m_per_rad": truth.pitch_realised,
        "samples_used": est.samples_used, "med": est.med,
        "uncertainty_axis_deg": est.uncertainty.axis_deg,
    }
    if est.point is not None and truth.point is not None:
        d = np.asarray(est.point, dtype=float) - np.asarray(truth.point, dtype=float)
        out["axis_location_error_mm"] = float(np.linalg.norm(d - (d @ at) * at)) * 1e3
    else:
        out["axis_location_error_mm"] = None
    if est.radius is not None and truth.radius is not None:
        out["radius_error_mm"] = abs(est.radius - truth.radius) * 1e3
    loc = out["axis_location_error_mm"]
    # a pitch error moves the path along the axis by |dh| per radian of the demonstration
    dh = abs((est.pitch or 0.0) - (truth.pitch_realised or 0.0))
    out["pitch_axial_error_mm_over_travel"] = dh * travel * 1e3
    out["kind_correct"] = est.kind == str(truth.kind)
    out["within_tolerance"] = bool(
        angle <= AXIS_TOLERANCE_DEG and loc is not None and loc <= POINT_TOLERANCE_MM
        and dh * travel * 1e3 <= POINT_TOLERANCE_MM)
    out["tolerance"] = {"axis_deg": AXIS_TOLERANCE_DEG, "point_mm": POINT_TOLERANCE_MM}
    return out


def _pct(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    v = np.asarray(values)
    return {"n": int(v.size), "p50": float(np.percentile(v, 50)),
            "p99": float(np.percentile(v, 99)), "max": float(v.max())}


def phase_summary(d: PhaseData, wall_s: float, restarts: dict[str, int],
                  gave_up: tuple[str, ...], haptics: int, haptic_stops: int) -> dict[str, Any]:
    sim = d.stats.get("simulator", {})
    rejected = {svc: sum(v for k, v in c.items() if k.startswith("bus.rejected"))
                for svc, c in d.stats.items()}
    span = ((d.last_state_wall - d.first_state_wall)
            if d.first_state_wall is not None and d.last_state_wall is not None else 0.0)
    return {
        "simulated_s": d.last_stamp,
        "steps": d.last_state_seq,
        "wall_s": wall_s,
        "steps_per_s": d.last_state_seq / span if span > 0 else None,
        "force_peak_N": d.force_peak,
        "force_rms_N": math.sqrt(d.force_sq_sum / d.wrench_samples) if d.wrench_samples else 0.0,
        "moment_peak_Nm": d.moment_peak,
        "protective_stops": d.count("protective_stop"),
        "haptic_warnings": d.count("haptic_warning"),
        "watchdog_trips": d.count("watchdog_trip"),
        "faults": d.count("fault"),
        "re_enabled": d.count("re_enabled"),
        "re_enable_requests_supervisor": d.re_enable_requests,
        "re_enable_refused": int(sim.get("re_enable_refused", 0)),
        "simulator_counters": {k: int(sim[k]) for k in (
            "sim.protective_stops", "sim.safe_hold_steps", "watchdog_trips", "lockstep_faults",
            "re_enable_requests", "sim.torque_clipped_steps") if k in sim},
        "operator_haptics_received": haptics,
        "operator_haptic_stops": haptic_stops,
        "door_angle_end_deg": None if d.door_angle is None else math.degrees(d.door_angle),
        "joint_status_counts": dict(d.statuses),
        "latency_state_to_torque_ms": _pct(d.state_to_torque_ms),
        "latency_tick_state_to_torque_ms": _pct(d.tick_state_to_torque_ms),
        "state_period_ms": _pct(d.state_period_ms),
        "bus_rejected": rejected,
        "service_restarts": restarts,
        "services_given_up": list(gave_up),
        "events": [{"kind": e.kind, "source": e.source, "t": e.stamp, "detail": e.detail}
                   for e in d.events],
        "node_stats": d.stats,
    }


def text(summary: dict[str, Any]) -> str:
    """The printed summary."""
    s = summary["screw"]
    lines = [
        f"screwrail demo ({summary['clock']}, seed {summary['seed']}"
        f"{', quick' if summary['quick'] else ''}): {summary['wall_s']:.0f} s wall",
        "identified vs true screw (door r 30 cm, attached):",
        f"  kind {s['kind']} (true {s['kind_true']}); axis error {s['axis_error_deg']:.3f} deg; "
        f"axis location error {_f(s['axis_location_error_mm'], '.2f')} mm; radius "
        f"{_f(s['radius_m'], '.4f')} m (true {_f(s['radius_true_m'], '.4f')}); pitch "
        f"{_f(s['pitch_m_per_rad'], '.5f')} m/rad (true {_f(s['pitch_true_m_per_rad'], '.5f')})"
        f" -> {'within' if s['within_tolerance'] else 'NOT within'} 1 deg / 5 mm"
        f"{'' if s['kind_correct'] else '; WRONG KIND'}",
        "phase      sim[s]  steps/s  |f|peak[N] |f|rms[N] |n|peak[Nm] prot.stops haptic "
        "wd.trips faults re-enabled",
    ]
    for name, p in summary["phases"].items():
        lines.append(
            f"{name:9s} {p['simulated_s']:7.2f} {_f(p['steps_per_s'], '8.0f')} "
            f"{p['force_peak_N']:10.1f} {p['force_rms_N']:9.1f} {p['moment_peak_Nm']:11.2f} "
            f"{p['protective_stops']:10d} {p['haptic_warnings']:6d} {p['watchdog_trips']:8d} "
            f"{p['faults']:6d} {p['re_enabled']:10d}")
    lines.append("latency at the orchestrator, p50/p99/max [ms]: state -> torque (controller) | "
                 "tick state -> torque (bridge, operator, reshaper, controller) | step period")
    for name, p in summary["phases"].items():
        lines.append(f"  {name:9s} " + " | ".join(
            _lat(p[k]) for k in ("latency_state_to_torque_ms", "latency_tick_state_to_torque_ms",
                                 "state_period_ms")))
    c = summary["comparison"]
    lines.append(f"C4 vs C3: peak contact force {c['force_peak_C4_N']:.1f} N vs "
                 f"{c['force_peak_C3_N']:.1f} N; protective stops {c['protective_stops_C4']} vs "
                 f"{c['protective_stops_C3']}")
    lines.append(f"wrote {summary['files']['summary']} and {summary['files']['recording']}")
    return "\n".join(lines)


def _lat(p: dict[str, Any]) -> str:
    return f"{_f(p['p50'], '.2f')}/{_f(p['p99'], '.2f')}/{_f(p['max'], '.1f')}"


def _f(v: float | None, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)
