"""Closed-loop harness for the controller tests: the REAL simulator core + the controller core.

Ground-truth constraint paths and deviations come from services.metrics (defined once):
the fixture's screw through the handle pose T0 at fixture coordinate 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import se3
from services.controller import Controller, ControlSetpoint, RobotSample
from services.metrics import constraint_line_from_screw, track_closest_alphas
from services.simulator.core import SimConfig, Simulator
from services.simulator.fixtures import FixtureKind, FixtureSpec
from services.simulator.mismatch import DEFAULT, ModelMismatch

Array = np.ndarray


def ground_truth_line(fx: FixtureSpec, rho: float = se3.DEFAULT_RHO) -> se3.ConstraintLine:
    """The fixture's ground-truth path as a ConstraintLine (services.metrics)."""
    point = None if fx.kind is FixtureKind.PRISMATIC else fx.point
    return constraint_line_from_screw(fx.T_base_handle0, fx.axis, point, fx.pitch, rho)


@dataclass
class LoopResult:
    """Per-step logs of one closed-loop run."""

    q: Array  # (n, 6)
    dq: Array  # (n, 6)
    tau: Array  # (n, 6)
    p_tcp_true: Array  # (n, 3) MuJoCo ground-truth tcp position
    wrench: Array  # (n, 6)
    flags: Array  # (n, 4) singular, saturated, slowdown, clipped
    protective_stops: int


def run_loop(
    scene: str,
    mode: str,
    command: Callable[[int, float], Array],
    steps: int,
    constraint: se3.ConstraintLine | None,
    mismatch: ModelMismatch = DEFAULT,
    attached: bool | None = None,
    controller: Controller | None = None,
    log_truth: bool = True,
) -> LoopResult:
    """Run ``steps`` ms; ``command(k, t)`` gives the desired tcp pose (4, 4) (held 20 ms:
    the 50 Hz operator device)."""
    from services.controller import make_controller

    sim = Simulator(scene, mismatch, SimConfig(attached=attached))
    ctl = controller or make_controller(mode)
    js = sim.joint_state()
    wr = sim.last_wrench().wrench
    log: dict[str, list[object]] = {k: [] for k in ("q", "dq", "tau", "p", "w", "f")}
    sp: ControlSetpoint | None = None
    for k in range(steps):
        if k % 20 == 0:
            sp = ControlSetpoint(pose_des=command(k, k * 1e-3), constraint=constraint)
        out = ctl.step(RobotSample(js.q, js.dq, wr), sp, mode)
        js, ws = sim.step(out.tau)
        wr = ws.wrench
        log["q"].append(js.q)
        log["dq"].append(js.dq)
        log["tau"].append(out.tau)
        log["w"].append(wr)
        st = out.status
        log["f"].append(
            [st.singular_damping_active, st.torque_saturated, st.joint_limit_slowdown,
             st.energy_flow_clipped]
        )
        if log_truth:
            log["p"].append(sim.ground_truth().T_base_tcp[:3, 3])
    return LoopResult(
        np.array(log["q"]), np.array(log["dq"]), np.array(log["tau"]),
        np.array(log["p"]) if log_truth else np.zeros((0, 3)), np.array(log["w"]),
        np.array(log["f"], dtype=bool), sim.counters.protective_stops,
    )


def path_deviation(line: se3.ConstraintLine, p: Array, every: int = 10) -> Array:
    """Distance [m] of every ``every``-th position (n, 3) to the path (services.metrics)."""
    return track_closest_alphas(line, p[::every])[0]
