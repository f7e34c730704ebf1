"""Typed records of the controller core: inputs, model terms, outputs (SI units).

Twists (v, ω) and wrenches (f, n) are linear first; poses are 4x4 homogeneous transforms.

The records made every control step are immutable ``NamedTuple``s: one is built in a
fraction of a microsecond, where a frozen dataclass of ten fields costs several (it sets
each field through ``object.__setattr__``), and a step makes about six of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from se3 import ConstraintLine

Array = NDArray[np.float64]


class ControllerError(ValueError):
    """Root exception of the controller core (bad input, unknown mode, bad configuration)."""


class RobotSample(NamedTuple):
    """One 1 kHz sample of the REAL robot."""

    q: Array  # (6,) [rad] joint positions
    dq: Array  # (6,) [rad/s] joint velocities
    wrench: Array  # (6,) (f [N], n [Nm]) the environment exerts on the tool, F/T sensor frame


@dataclass(frozen=True)
class ControlSetpoint:
    """What the motion laws track (a reshaper setpoint or a raw operator command).

    ``pose_des`` is T_des in the base frame. ``t0``/``lambda_des`` are the Lie-algebra form
    λ_des = log(T0⁻¹ T_des) (eq. 18) when the reshaper supplies it. ``constraint`` is the
    constraint line the virtual fixture (N2, C2) pulls toward and the configurations with
    projection (N3, N4, C4) project onto when ``constrained`` is False (eq. 15).
    """

    pose_des: Array  # (4, 4) T_base_des
    t0: Array | None = None  # (4, 4) T_base_0, reference of lambda_des
    lambda_des: Array | None = None  # (6,) (v [m], ω [rad]) in T0's body frame
    constraint: ConstraintLine | None = None
    constrained: bool = False  # True when lambda_des is already projected (eq. 15)


class ModelTerms(NamedTuple):
    """Nominal-model quantities at one joint state (q, dq), computed once per step."""

    q: Array  # (6,) [rad]
    dq: Array  # (6,) [rad/s]
    T_base_tcp: Array  # (4, 4)
    J_tcp: Array  # (6, 6) LOCAL (body) Jacobian of the tcp frame, rows (v, ω)
    Jdot_dq_tcp: Array  # (6,) J̇ q̇ of the tcp frame: LOCAL spatial acceleration at q̈ = 0
    J_ft: Array  # (6, 6) LOCAL Jacobian of the ft_sensor frame
    M: Array  # (6, 6) [kg m²] joint-space inertia, armature included
    nle: Array  # (6,) [Nm] C(q, q̇) q̇ + g(q)
    g: Array  # (6,) [Nm] gravity torque g(q)
    twist_tcp: Array  # (6,) [m/s, rad/s] body twist V = J_tcp q̇ of the TCP (computed once)


class LawOutput(NamedTuple):
    """A law's joint torque and what it had to do to stay bounded."""

    tau: Array  # (6,) [Nm]
    singular_damping_active: bool = False
    manipulability: float = float("nan")  # |det J| of the tcp LOCAL Jacobian, when computed
    error_clipped: bool = False  # the Lie law's error clip acted (lie_control.py)


class EnergyFlowOutput(NamedTuple):
    """NRIC auxiliary torque (eq. 5) and its bounded split (eq. 6) for one step."""

    tau_a: Array  # (6,) [Nm] auxiliary torque τ_a (eq. 5), at the implicit solution
    tau_a_applied: Array  # (6,) [Nm] Λτ_a, to the real robot (eq. 6)
    tau_fb: Array  # (6,) [Nm] −(τ_a − Λτ_a), to the nominal robot
    dq_nominal_next: Array  # (6,) [rad/s] nominal velocity after the step
    clipped: NDArray[np.bool_]  # (6,) joints whose τ_a is beyond the bound
    residual: float  # [Nm] max |implicit equation residual| of the solution
    iterations: int  # active-set iterations used (0 when nothing is clipped)
    any_clipped: bool = False  # clipped.any()


class ControllerStatus(NamedTuple):
    """Published with every torque command: what the controller is doing and why."""

    mode: str
    singular_damping_active: bool
    torque_saturated: bool
    joint_limit_slowdown: bool
    energy_flow_clipped: bool  # some joint's τ_a beyond the bound c (bounded modes only)
    mode_blending: bool  # a mode switch is being rate-limited
    manipulability: float  # |det J_tcp| on the nominal state (nan when not computed)
    haptic_warning: bool
    # the Lie law's error |λ_des − λ_cur|_W was clipped to its maximum (eq. 21; not in the
    # paper: a deviation, flagged on every step it acts)
    lie_error_clipped: bool = False


class ControllerOutput(NamedTuple):
    """One control step's result."""

    tau: Array  # (6,) [Nm] full joint torque command, gravity included
    status: ControllerStatus
    T_base_tcp: Array  # (4, 4) TCP pose from the nominal MODEL at the REAL joint state
    twist_tcp: Array  # (6,) body twist J(q) q̇ at the REAL joint state [m/s, rad/s]
    haptic_warning: bool  # |f| > 30 N or |n| > 15 Nm in the measured wrench
    tau_c: Array  # (6,) [Nm] motion law on the nominal state (incl. VF and joint guard)
    tau_a: Array  # (6,) [Nm] NRIC auxiliary torque (eq. 5)
    tau_fb: Array  # (6,) [Nm] feedback to the nominal robot (eq. 6 split)
    q_nominal: Array  # (6,) [rad] nominal robot after the step
    dq_nominal: Array  # (6,) [rad/s]
