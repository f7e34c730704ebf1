"""µs per controller step for every mode (p50, p99, max; wall and thread CPU time) in a
closed loop with the simulator core, with same-run baselines (one pin.computeAllTerms call,
one se3.dexp_dot call), as JSON. With ``--runs N`` the whole measurement is repeated N times
(each run with its own baselines) and ``min_over_runs`` gives, per mode, the smallest
thread-CPU p99 and the smallest ratio of that p99 to the same run's computeAllTerms p50 (on a
shared machine the ratio is what compares across loads). With ``--validate-seconds S`` it
also runs every mode for S seconds of random jumping commands (the 60 s-per-mode robustness
check) and reports NaNs, torque, velocity and workspace violations.

Run: .venv/bin/python -m bench.control [--steps 3000] [--runs 3] [--validate-seconds 60]
     [--modes N1 C4] [--setpoint-period 20]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

# This script's own folder would shadow the se3 package: import from the repository root.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import se3  # noqa: E402
from bench.timing import time_call  # noqa: E402
from robots import indy7  # noqa: E402
from services.controller import ControlSetpoint, RobotSample, make_controller  # noqa: E402
from services.metrics import constraint_line_from_screw  # noqa: E402
from services.simulator.core import SimConfig, Simulator  # noqa: E402
from services.simulator.fixtures import FixtureKind  # noqa: E402
from services.simulator.mismatch import DEFAULT  # noqa: E402

MODES = ("N1", "N2", "N3", "N4", "C1", "C2", "C3", "C4", "IDENT", "hold")
SHOULDER = np.array([0.0, 0.0, 0.2995])  # [m] joint-2 axis height, base frame
REACH = 0.9  # [m] workspace sphere about the shoulder


def _scene(mode: str) -> tuple[str, bool]:
    return ("revolute_r30", True) if mode.startswith("C") else ("door_free", False)


def _line(sim: Simulator) -> se3.ConstraintLine:
    fx = sim.scene.fixture
    point = None if fx.kind is FixtureKind.PRISMATIC else fx.point
    return constraint_line_from_screw(fx.T_base_handle0, fx.axis, point, fx.pitch)


def _command(mode: str, T0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if mode.startswith("C"):
        xi = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3)])
        return T0 @ se3.exp(xi)
    T = T0 @ se3.exp(np.concatenate([np.zeros(3), rng.uniform(-0.8, 0.8, 3)]))
    T[:3, 3] = rng.uniform([0.30, -0.30, 0.15], [0.70, 0.30, 0.55])
    return T


def run_mode(
    mode: str, steps: int, seed: int = 0, setpoint_period: int | None = None
) -> dict[str, object]:
    """Closed loop for ``steps`` ms; times every controller step; checks bounds. A new
    setpoint every ``setpoint_period`` steps (e.g. 20: the operator's 50 Hz), or after a
    random 200–1000 steps when None."""
    load = os.getloadavg()[0]  # per mode: the machine is shared, the load moves
    scene, attached = _scene(mode)
    sim = Simulator(scene, DEFAULT, SimConfig(attached=attached, seed=seed))
    line = _line(sim)
    T0 = sim.scene.fixture.T_base_handle0
    ctl = make_controller(mode)
    rng = np.random.default_rng(seed)
    js, wr = sim.joint_state(), sim.last_wrench().wrench
    sp = ControlSetpoint(pose_des=T0, constraint=line)
    samples = np.empty(steps)
    cpu = np.empty(steps)
    next_jump = 0
    nan = tau_viol = vel_viol = ws_viol = 0
    flags = np.zeros(4, dtype=int)
    for k in range(steps):
        if k >= next_jump:
            sp = ControlSetpoint(pose_des=_command(mode, T0, rng), constraint=line)
            next_jump = k + (
                setpoint_period if setpoint_period else int(rng.integers(200, 1000))
            )
        sample = RobotSample(js.q, js.dq, wr)
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        out = ctl.step(sample, sp, mode)
        samples[k] = (time.perf_counter_ns() - t0) / 1e3
        cpu[k] = (time.thread_time_ns() - c0) / 1e3
        st = out.status
        flags += [st.singular_damping_active, st.torque_saturated, st.joint_limit_slowdown,
                  st.energy_flow_clipped]
        js, ws = sim.step(out.tau)
        wr = ws.wrench
        nan += int(not (np.all(np.isfinite(out.tau)) and np.all(np.isfinite(js.q))))
        tau_viol += int(np.any(np.abs(out.tau) > indy7.TORQUE_LIMITS + 1e-9))
        vel_viol += int(np.any(np.abs(js.dq) >= indy7.VELOCITY_LIMITS))
        p = out.T_base_tcp[:3, 3]
        ws_viol += int(np.linalg.norm(p - SHOULDER) >= REACH or p[2] <= 0.0)
    return {
        "scene": scene,
        "attached": attached,
        "steps": steps,
        "load_average_1min": load,
        "step_us": {
            "p50_us": float(np.median(samples)),
            "p99_us": float(np.percentile(samples, 99)),
            "max_us": float(samples.max()),
        },
        "step_cpu_us": {  # this thread's CPU time: less sensitive to a shared, loaded VM
            "p50_us": float(np.median(cpu)),
            "p99_us": float(np.percentile(cpu, 99)),
        },
        "nan_steps": nan,
        "torque_limit_violations": tau_viol,
        "velocity_limit_violations": vel_viol,
        "workspace_violations": ws_viol,
        "steps_flagged": dict(zip(
            ("singular_damping", "torque_saturated", "joint_limit_slowdown",
             "energy_flow_clipped"), (int(f) for f in flags), strict=True)),
        "protective_stops": sim.counters.protective_stops,
        "max_abs_dq_rad_s": float(np.max(np.abs(js.dq))),
    }


AIM_P99_US = 100.0  # thread-CPU p99 per mode, the smallest of 3 runs


def _timed_run(modes: list[str], steps: int, setpoint_period: int | None) -> dict[str, object]:
    """One measurement: the baselines, then every mode's closed loop."""
    model = indy7.pinocchio_model()
    data = model.createData()
    q, v = indy7.HOME_Q.copy(), np.full(6, 0.1)
    cat = time_call(lambda: pin.computeAllTerms(model, data, q, v))
    out: dict[str, object] = {
        "load_average_1min": os.getloadavg()[0],
        "baseline_computeAllTerms": cat,
        "baseline_se3_dexp_dot": time_call(
            lambda: se3.dexp_dot(np.full(6, 0.2), np.full(6, 0.1))
        ),
        "aim_p99_us": AIM_P99_US,
        "setpoint_period": setpoint_period,
    }
    per_mode = {m: run_mode(m, steps, setpoint_period=setpoint_period) for m in modes}
    for r in per_mode.values():
        cpu = r["step_cpu_us"]
        assert isinstance(cpu, dict)
        cpu["p99_over_computeAllTerms_p50"] = cpu["p99_us"] / cat["p50_us"]
    out["modes"] = per_mode
    return out


def _min_over_runs(runs: list[dict[str, object]]) -> dict[str, dict[str, float]]:
    """Per mode: the smallest thread-CPU p99 [µs] and p99 / computeAllTerms p50 of the runs."""
    out: dict[str, dict[str, float]] = {}
    for run in runs:
        modes = run["modes"]
        assert isinstance(modes, dict)
        for m, r in modes.items():
            cpu = r["step_cpu_us"]
            best = out.setdefault(m, {"p99_us": float("inf"),
                                      "p99_over_computeAllTerms_p50": float("inf")})
            best["p99_us"] = min(best["p99_us"], cpu["p99_us"])
            best["p99_over_computeAllTerms_p50"] = min(best["p99_over_computeAllTerms_p50"],
                                                       cpu["p99_over_computeAllTerms_p50"])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000, help="timed steps per mode")
    ap.add_argument("--validate-seconds", type=float, default=0.0,
                    help="also run every mode this long (random commands) and check bounds")
    ap.add_argument("--setpoint-period", type=int, default=None,
                    help="steps between setpoints (20 = 50 Hz; default random 200-1000)")
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES,
                    help="modes to run (default: all)")
    ap.add_argument("--runs", type=int, default=1,
                    help="repeat the timed runs (each with its baselines); min_over_runs")
    args = ap.parse_args()
    runs = [_timed_run(args.modes, args.steps, args.setpoint_period) for _ in range(args.runs)]
    results: dict[str, object] = dict(runs[0])
    if args.runs > 1:
        results["runs"] = runs
        results["min_over_runs"] = _min_over_runs(runs)
    if args.validate_seconds > 0:
        n = int(args.validate_seconds * 1000)
        results["validation"] = {m: run_mode(m, n, seed=1) for m in args.modes}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
