"""Closed-loop harness for the controller tests: the REAL simulator core + the controller core.

Ground-truth constraint paths are built from the fixture spec with the one path function
(se3.ConstraintLine): the screw S_space = (−S × q + h S, S) (prismatic: (S, 0)) through the
handle pose T0 at fixture coordinate 0 is the line l = Ad_{T0⁻¹} S_space, λ̄ = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import se3
from services.controller import Controller, ControlSetpoint, RobotSample
from services.simulator.core import SimConfig, Simulator
from services.simulator.fixtures import FixtureKind, FixtureSpec
from services.simulator.mismatch import DEFAULT, ModelMismatch

Array = np.ndarray


def ground_truth_line(fx: FixtureSpec, rho: float = se3.DEFAULT_RHO) -> se3.ConstraintLine:
    """The fixture's path {T0 exp(α l)} (module docstring)."""
    S = np.asarray(fx.axis, float)
    if fx.kind is FixtureKind.PRISMATIC:
        screw = np.concatenate([S, np.zeros(3)])
    else:
        q = np.asarray(fx.point, float)
        screw = np.concatenate([-np.cross(S, q) + fx.pitch * S, S])
    T0 = fx.T_base_handle0
    return se3.ConstraintLine(T0, se3.Ad(se3.inverse(T0)) @ screw, np.zeros(6), rho)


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
    """Distance [m] of positions p (n, 3) to the path, bracket tracked along the run."""
    alpha = 0.0
    out = []
    for x in p[::every]:
        d, alpha = line.distance(x, alpha, 0.3)
        out.append(d)
    return np.array(out)
