"""Identification accuracy on the paper's Table I rows and re-fit timing (JSON).

Run: .venv/bin/python bench/identify.py [--seeds 10]

Noise model (services.identifier.synthetic.BENCH_NOISE): position sigma 0.5 mm (base frame),
orientation sigma 0.2 deg per axis (tool frame), wrench noise 1 N / 0.1 Nm per axis, 10 % of
samples in 8-sample bursts pushed up to 15 mm / 2 deg off the path (radially outward) with the
environment's reaction wrench (2000 N/m, 300 Nm/rad). 600 samples over 6 s, minimum-jerk travel:
prismatic 0.20 m, revolute 40 deg, helical 90 deg. Start pose in front of an Indy7-class arm.

The paper prints h in cm without a unit of angle. Both readings are run: "per_rev" (h_gt is the
lead per revolution; pitch = lead / 2 pi) and "per_rad". Errors are in mm/rad; the paper's
bounds are converted with the same reading (per_rev: 6.1 mm/rev = 0.97 mm/rad).
Revolute rows report the spurious pitch |h_fit| before snapping (the reported pitch is 0).
Each row: median and max over seeds. The paper's numbers are one trial per row.

Tracked data (config.tracked_config, the `screwrail identify` default):
- `real`: the articulation door and drawer logs (tests/data/articulation), full poses and cut
  to positions: type, radius, noise, rejected samples, and the plain circle fit of the
  positions about the estimated axis with its delete-one-block jackknife sigma.
- `noisy`: synthetic.tracked_truths / tracked_demonstration (open-and-close with a pause,
  AR(1) noise, 2 % flips of 16-45 deg, systematic error at half the tracker prior) at three
  noise levels: type accuracy per class, axis, radius and pitch errors.
- `agreement`: doors of the same generator at the same levels: the estimate's radius and
  axis against a plain circle fit on the positions (the position-only fit of the same
  demonstration), and each, and the se(3) line's own geometry, against the truth.
- `cli`: wall time of `python -m services.identifier.cli identify door.txt --json` and of
  `screwrail identify` against `python -c "import numpy, scipy, pinocchio"`, alternating in
  the same run (min of --cli-repeats), and the heavy modules each one imports.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import se3  # noqa: E402
from bench.timing import time_call as _time_call  # noqa: E402
from services.identifier import ConstraintEstimate, OnlineIdentifier, identify  # noqa: E402
from services.identifier.synthetic import (  # noqa: E402
    BENCH_NOISE,
    GroundTruth,
    make_truth,
    synthesize,
    table1_truths,
)

PAPER = {"axis_deg": 0.50, "radius_mm": 1.8, "pitch_mm": 6.1, "spurious_pitch_mm": 12.1}
AIM_FACTOR = 5.0
# batch: identify() on all 600 samples. online: OnlineIdentifier fed sample by sample, the
# estimate kept after the last 10 cm / 10 deg trigger (N = 100 bin means, bins.py).
# online_final_refit: the same plus one refit() when the demonstration ends (as the
# experiments and the identifier node do).
MODES = ("batch", "online", "online_final_refit")


def time_call(fn: Callable[[], object], repeat: int, warmup: int) -> dict[str, float]:
    """bench.timing.time_call plus the minimum (the least disturbed run on a shared machine)."""
    stats = _time_call(fn, repeat=repeat, warmup=warmup)
    samples = []
    for _ in range(max(5, repeat // 10)):
        t0 = time.perf_counter_ns()
        fn()
        samples.append((time.perf_counter_ns() - t0) / 1e3)
    stats["min_us"] = float(min(samples))
    return stats


def errors(e: ConstraintEstimate, truth: GroundTruth) -> dict[str, float | bool]:
    out: dict[str, float | bool] = {
        "type_correct": e.kind.value == truth.kind,
        "axis_deg": float(np.rad2deg(np.arccos(np.clip(e.base.axis @ truth.axis, -1, 1)))),
    }
    if truth.radius is not None and truth.pitch is not None and e.base.radius is not None:
        h = e.evidence.pitch_fit
        assert h is not None
        out["radius_mm"] = abs(e.base.radius - truth.radius) * 1e3
        out["pitch_mm_per_rad"] = abs(h - truth.pitch) * 1e3
    return out


def online(demo) -> tuple[ConstraintEstimate, ConstraintEstimate]:  # type: ignore[no-untyped-def]
    """(estimate after the last Algorithm 1 trigger, estimate after a final refit())."""
    ident = OnlineIdentifier()
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        ident.push(float(t), T, F)
    assert ident.estimate is not None
    at_last_trigger = ident.estimate
    ident.refit()
    assert ident.estimate is not None
    return at_last_trigger, ident.estimate


def row_stats(runs: list[dict[str, float | bool]]) -> dict[str, object]:
    stats: dict[str, object] = {"type_correct": f"{sum(bool(r['type_correct']) for r in runs)}/"
                                                f"{len(runs)}"}
    for key in ("axis_deg", "radius_mm", "pitch_mm_per_rad"):
        vals = [float(r[key]) for r in runs if key in r]
        if vals:
            stats[key] = {"median": float(np.median(vals)), "max": float(np.max(vals))}
    return stats


def accuracy(seeds: int) -> dict[str, object]:
    result: dict[str, object] = {}
    for unit in ("per_rev", "per_rad"):
        per_angle = 1.0 if unit == "per_rad" else 2 * np.pi
        rows = []
        worst: dict[str, dict[str, float]] = {m: {} for m in MODES}
        for rid, truth in table1_truths(unit):
            runs: dict[str, list[dict[str, float | bool]]] = {m: [] for m in MODES}
            for seed in range(seeds):
                demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(1000 * rid + seed))
                runs["batch"].append(errors(identify(demo.poses, demo.wrenches), truth))
                last, final = online(demo)
                runs["online"].append(errors(last, truth))
                runs["online_final_refit"].append(errors(final, truth))
            entry: dict[str, object] = {
                "row": rid,
                "type": truth.kind,
                "radius_m": truth.radius,
                "pitch_m_per_rad": truth.pitch,
                "travel": f"{truth.travel:.2f} m" if truth.kind == "prismatic"
                else f"{np.rad2deg(truth.travel):.0f} deg",
            }
            for mode, r in runs.items():
                stats = row_stats(r)
                entry[mode] = stats
                w = worst[mode]
                for key, val in stats.items():
                    if isinstance(val, dict):
                        name = key
                        if key == "pitch_mm_per_rad" and truth.kind == "revolute":
                            name = "spurious_pitch_mm_per_rad"
                        w[name] = max(w.get(name, 0.0), val["median"])
                        w[name + "_max"] = max(w.get(name + "_max", 0.0), val["max"])
                w["types_wrong"] = w.get("types_wrong", 0.0) + sum(
                    not bool(x["type_correct"]) for x in r
                )
            rows.append(entry)
        paper = {
            "axis_deg": PAPER["axis_deg"],
            "radius_mm": PAPER["radius_mm"],
            "pitch_mm_per_rad": PAPER["pitch_mm"] / per_angle,
            "spurious_pitch_mm_per_rad": PAPER["spurious_pitch_mm"] / per_angle,
        }
        result[unit] = {
            "rows": rows,
            "summary_worst_row_median": worst,
            "paper_bound": paper,
            "aim_5x": {k: v / AIM_FACTOR for k, v in paper.items()},
        }
    return result


def timing() -> dict[str, object]:
    truth = make_truth("helical", [0, 0, -1.0], 0.077, 4.8e-3, np.deg2rad(90))
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(0), n=2000)
    ident = OnlineIdentifier()
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        ident.push(float(t), T, F)
    Z = np.random.default_rng(1).normal(size=(100, 6))
    refit = time_call(ident.refit, repeat=300, warmup=10)

    def refit_with_estimate() -> None:
        """A re-fit whose candidate's estimate (screw, uncertainty, type) is also computed: the
        cost of an accepted re-fit (a rejected one skips it: online.Candidate)."""
        ident.refit()
        assert ident.last_candidate is not None
        ident.last_candidate.estimate  # noqa: B018 - computed on first access

    refit_full = time_call(refit_with_estimate, repeat=300, warmup=10)
    svd100 = time_call(lambda: np.linalg.svd(Z, full_matrices=False), repeat=300, warmup=10)
    ident2 = OnlineIdentifier()
    samples = []
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        t0 = time.perf_counter_ns()
        ident2.push(float(t), T, F)
        samples.append((time.perf_counter_ns() - t0) / 1e3)
    arr = np.array(samples)
    push = {"p50_us": float(np.median(arr)), "p99_us": float(np.percentile(arr, 99)),
            "max_us_including_refits": float(arr.max())}

    big = synthesize(truth, BENCH_NOISE, np.random.default_rng(2), n=10_000, duration=60.0)
    Zbig = np.random.default_rng(3).normal(size=(10_000, 6))
    T0inv = se3.inverse(big.poses[0])
    reps = 15
    batch = time_call(lambda: identify(big.poses, big.wrenches), repeat=reps, warmup=2)
    svd_big = time_call(lambda: np.linalg.svd(Zbig, full_matrices=False), repeat=reps, warmup=2)
    log_big = time_call(lambda: se3.log(T0inv[None] @ big.poses), repeat=reps, warmup=2)
    return {
        "online_refit_N100_us": refit,
        "online_refit_with_estimate_N100_us": refit_full,
        "baseline_numpy_svd_100x6_us": svd100,
        "online_push_us": push,
        "batch_10000_us": batch,
        "baseline_numpy_svd_10000x6_us": svd_big,
        "baseline_se3_log_stack_10000_us": log_big,
        "aims": {"online_refit_ms": 1.0, "batch_10000_ms": 50.0},
        "load_average_1min": os.getloadavg()[0],
    }


DATA = _HERE.parent / "tests" / "data" / "articulation"
NOISE_LEVELS = ((0.001, 2.0), (0.005, 4.0), (0.015, 6.0))  # [m], [deg]
FORBIDDEN = ("mujoco", "zenoh", "screwrail.runtime", "experiments", "rerun")


def real() -> dict[str, object]:
    from services.identifier.config import tracked_config
    from services.identifier.demonstration import read_demonstration
    from services.identifier.positions import circle_about_axis

    out: dict[str, object] = {}
    for name in ("door", "drawer"):
        demo = read_demonstration(DATA / f"{name}.txt")
        for label, has_rot in ((name, True), (f"{name}_positions_only", False)):
            e = identify(demo.poses, None, tracked_config(), has_orientation=has_rot)
            entry: dict[str, object] = {
                "type": e.kind.value,
                "samples": len(demo.poses),
                "samples_rejected": e.samples_rejected,
                "noise_position_mm": None if e.noise_position is None
                else e.noise_position * 1e3,
                "noise_orientation_deg": None if e.noise_orientation is None
                else float(np.rad2deg(e.noise_orientation)),
                "radius_mm": None if e.base.radius is None else e.base.radius * 1e3,
                "radius_95_mm": None if e.uncertainty.radius_m is None
                else e.uncertainty.radius_m * 1e3,
                "axis_95_deg": e.uncertainty.axis_deg,
            }
            if e.base.radius is not None:
                p = demo.poses[:, :3, 3]
                c = circle_about_axis(p, e.base.axis)
                parts = np.array_split(np.arange(len(p)), 10)
                jk = [circle_about_axis(np.delete(p, part, axis=0), e.base.axis).radius
                      for part in parts]
                entry["plain_circle_radius_mm"] = c.radius * 1e3
                entry["plain_circle_sigma_mm"] = float(
                    np.sqrt(0.9 * np.sum((np.array(jk) - np.mean(jk)) ** 2)) * 1e3)
                entry["plain_circle_rms_mm"] = c.rms * 1e3
            out[label] = entry
    return out


def noisy(seeds: int) -> dict[str, object]:
    from services.identifier.config import tracked_config
    from services.identifier.synthetic import (
        TrackerNoise,
        tracked_demonstration,
        tracked_truths,
    )

    out: dict[str, object] = {}
    for sigma_p, sigma_deg in NOISE_LEVELS:
        noise = TrackerNoise(position=sigma_p, orientation=float(np.deg2rad(sigma_deg)))
        per: dict[str, dict[str, list[float]]] = {}
        counts: dict[str, dict[str, int]] = {}
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            for truth in tracked_truths(rng):
                demo = tracked_demonstration(truth, noise, rng)
                e = identify(demo.poses, None, tracked_config())
                c = counts.setdefault(truth.kind, {})
                c[e.kind.value] = c.get(e.kind.value, 0) + 1
                if e.kind.value != truth.kind:
                    continue
                m = per.setdefault(truth.kind, {"axis_deg": [], "radius_mm": [], "pitch_mm": []})
                m["axis_deg"].append(float(np.rad2deg(np.arccos(min(1.0, abs(float(
                    e.base.axis @ truth.axis)))))))
                if truth.radius is not None and e.base.radius is not None:
                    m["radius_mm"].append(abs(e.base.radius - truth.radius) * 1e3)
                if truth.kind == "helical" and e.base.pitch is not None and truth.pitch:
                    m["pitch_mm"].append(abs(e.base.pitch - truth.pitch) * 1e3)
        level: dict[str, object] = {}
        for kind, c in counts.items():
            total = sum(c.values())
            stats: dict[str, object] = {"outcomes": c,
                                        "false_rate": 1.0 - c.get(kind, 0) / total}
            for key, vals in per.get(kind, {}).items():
                if vals:
                    stats[key] = {"median": float(np.median(vals)),
                                  "p95": float(np.percentile(vals, 95))}
            level[kind] = stats
        out[f"{sigma_p * 1e3:.0f}mm_{sigma_deg:.0f}deg"] = level
    return out


def _wall(cmd: list[str]) -> float:
    import subprocess

    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=_HERE.parent)
    return time.perf_counter() - t0


def _imports(cmd: list[str]) -> list[str]:
    import subprocess

    done = subprocess.run(cmd[:1] + ["-X", "importtime"] + cmd[1:], capture_output=True,
                          text=True, cwd=_HERE.parent)
    mods = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines()
            if line.startswith("import time:")}
    return sorted(m for m in mods if any(m == f or m.startswith(f + ".") for f in FORBIDDEN))


def cli(repeats: int) -> dict[str, object]:
    py = sys.executable
    door = str(DATA / "door.txt")
    module = [py, "-m", "services.identifier.cli", "identify", door, "--json"]
    script = [str(Path(py).parent / "screwrail"), "identify", door, "--json"]
    base = [py, "-c", "import numpy, scipy, scipy.stats, pinocchio"]
    times: dict[str, list[float]] = {"module": [], "console_script": [], "imports": []}
    for _ in range(repeats):
        times["imports"].append(_wall(base))
        times["module"].append(_wall(module))
        if Path(script[0]).exists():
            times["console_script"].append(_wall(script))
    best = {k: min(v) for k, v in times.items() if v}
    out: dict[str, object] = {f"{k}_s": v for k, v in best.items()}
    out["ratio_module"] = best["module"] / best["imports"]
    if "console_script" in best:
        out["ratio_console_script"] = best["console_script"] / best["imports"]
    out["heavy_imports_module"] = _imports(module)
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def _axis_gap(point_a: np.ndarray, axis_a: np.ndarray, point_b: np.ndarray,
              axis_b: np.ndarray, at: np.ndarray) -> float:
    """[m] distance between two axis lines where the arc is: the distance, at the foot of
    `at` (the positions' mean) on line a, from line a to line b."""
    foot = point_a + ((at - point_a) @ axis_a) * axis_a
    rel = foot - point_b
    return float(np.linalg.norm(rel - (rel @ axis_b) * axis_b))


def agreement(seeds: int) -> dict[str, object]:
    """Doors of the tracked generator (synthetic.tracked_truths, tracked_demonstration) at
    the tracker noise levels: the estimate's radius and axis (full poses, tracked_config)
    against a plain circle fit on the positions (the position-only fit of the same file),
    and each of them, and the se(3) line's own geometry (position_geometry off), against the
    truth. Per level: median / p95 / max [mm] and the share within 10 mm."""
    from dataclasses import replace as _replace

    from services.identifier.config import tracked_config
    from services.identifier.synthetic import (
        TrackerNoise,
        tracked_demonstration,
        tracked_truths,
    )

    cfg = tracked_config()
    line_cfg = _replace(cfg, position_geometry=False)
    out: dict[str, object] = {}
    for sigma_p, sigma_deg in NOISE_LEVELS:
        noise = TrackerNoise(position=sigma_p, orientation=float(np.deg2rad(sigma_deg)))
        vals: dict[str, list[float]] = {}
        sources: dict[str, int] = {}
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            truth = tracked_truths(rng)[1]  # the door (revolute, r 0.3-0.8 m, 60-90 deg)
            demo = tracked_demonstration(truth, noise, rng)
            e = identify(demo.poses, None, cfg)
            c = identify(demo.poses, None, cfg, has_orientation=False)
            g = identify(demo.poses, None, line_cfg)
            if any(x.base.radius is None or x.base.point is None for x in (e, c, g)):
                vals.setdefault("not_rotating", []).append(1.0)
                continue
            assert truth.point is not None and truth.radius is not None
            at = demo.true_poses[:, :3, 3].mean(axis=0)
            src = next((k for k in ("positions on angles", "positions (the angles disagree)")
                        if f"from the {k}" in e.evidence.reason), "positions")
            sources[src] = sources.get(src, 0) + 1
            for name, x in (("estimate", e), ("circle_of_positions", c), ("se3_line", g)):
                assert x.base.radius is not None and x.base.point is not None
                vals.setdefault(f"{name}_vs_truth_radius_mm", []).append(
                    abs(x.base.radius - truth.radius) * 1e3)
                vals.setdefault(f"{name}_vs_truth_axis_mm", []).append(_axis_gap(
                    x.base.point, x.base.axis, truth.point, truth.axis, at) * 1e3)
            assert e.base.radius is not None and c.base.radius is not None
            assert e.base.point is not None and c.base.point is not None
            vals.setdefault("estimate_vs_circle_radius_mm", []).append(
                abs(e.base.radius - c.base.radius) * 1e3)
            vals.setdefault("estimate_vs_circle_axis_mm", []).append(_axis_gap(
                e.base.point, e.base.axis, c.base.point, c.base.axis, at) * 1e3)
        level: dict[str, object] = {"doors": seeds, "geometry_source": sources}
        for key, v in vals.items():
            a = np.asarray(v)
            level[key] = len(a) if key == "not_rotating" else {
                "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
                "max": float(a.max()), "within_10mm": f"{int(np.sum(a <= 10.0))}/{len(a)}"}
        out[f"{sigma_p * 1e3:.0f}mm_{sigma_deg:.0f}deg"] = level
    return out


SECTIONS = ("accuracy", "timing", "real", "noisy", "agreement", "cli")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=10, help="trials per Table I row")
    parser.add_argument("--noisy-seeds", type=int, default=40,
                        help="trials per class and noise level (tracked data)")
    parser.add_argument("--cli-repeats", type=int, default=5)
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated subset of {','.join(SECTIONS)}")
    args = parser.parse_args()
    sections = set(args.sections.split(","))
    unknown = sections - set(SECTIONS)
    if unknown:
        parser.error(f"unknown sections: {','.join(sorted(unknown))}")
    out: dict[str, object] = {
        "noise_model": {
            "position_sigma_m": BENCH_NOISE.position,
            "orientation_sigma_deg": float(np.rad2deg(BENCH_NOISE.orientation)),
            "force_sigma_n": BENCH_NOISE.force,
            "moment_sigma_nm": BENCH_NOISE.moment,
            "excursion_fraction": BENCH_NOISE.excursion_fraction,
            "excursion_peak_m": BENCH_NOISE.excursion_position,
            "excursion_peak_deg": float(np.rad2deg(BENCH_NOISE.excursion_orientation)),
            "samples": 600,
            "rate_hz": 100,
        },
        "seeds_per_row": args.seeds,
    }
    if "accuracy" in sections:
        out["accuracy"] = accuracy(args.seeds)
    if "timing" in sections:
        out["timing"] = timing()
    if "real" in sections:
        out["real"] = real()
    if "noisy" in sections:
        out["noisy"] = noisy(args.noisy_seeds)
    if "agreement" in sections:
        out["agreement"] = agreement(args.noisy_seeds)
    if "cli" in sections:
        out["cli"] = cli(args.cli_repeats)
    sys.stdout.write(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
