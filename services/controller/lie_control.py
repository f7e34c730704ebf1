"""Lie group setpoint control with inverse dynamics on the nominal model (eqs. 17–23).

    λ_cur = log(T0⁻¹ T_cur)                                         (eq. 17)
    λ_des = log(T0⁻¹ T_proj)                                        (eq. 18)
    λ̇_cur = dexp_{−λ_cur}⁻¹ V_cur,  V_cur = J q̇ (body twist)       (eq. 19)
    λ̇_des = 0                                                       (eq. 20)
    λ̈_ref = K_p (λ_des − λ_cur) − K_v λ̇_cur                        (eq. 21)
    V̇_ref = dexp_{−λ_cur} λ̈_ref + (d/dt dexp_{−λ_cur}) λ̇_cur       (eq. 22)
    τ_c   = M q̈_ref + C q̇ + g,   q̈_ref = J⁺ (V̇_ref − J̇ q̇)         (eq. 23)

J is the LOCAL tcp Jacobian, V̇ the body acceleration, J̇q̇ Pinocchio's LOCAL frame
acceleration at q̈ = 0; d/dt dexp_{−λ} = se3.dexp_dot(−λ, −λ̇). J⁺ is the damped inverse of
`singularity.py` (exact away from singularities); while it damps, the joint motion J⁺ cannot
see (the near-null space, e.g. joints 4 and 6 counter-rotating at the wrist singularity) is
damped, q̈_ref −= K_null (I − J⁺J) q̇, so it cannot drift.

Differences from the paper, stated: (1) the error λ_des − λ_cur is clipped to a maximum
norm in the ρ metric, scaling the vector (direction kept), so a jumping command along the
line gives a bounded acceleration that still points along the line (a clipped error of two
points of the line is still along the line); every step in which the clip acts is flagged
(`LawOutput.error_clipped`, the controller's status ``lie_error_clipped``); (2) T_cur is
the NOMINAL robot's tcp pose (the law runs on the nominal robot of the admittance
structure, docs/architecture.md).
Setpoint source: λ_des from the setpoint; if the configuration projects and the setpoint
carries a constraint that is not yet applied, λ_des = P λ_cmd + (I − P) λ̄ (eq. 15) via the
one path function; with no T0 at all, T0 = T_des and λ_des = 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

import se3
from services.controller.lie_maps import body_acceleration, lambda_rate
from services.controller.records import Array, ControlSetpoint, LawOutput, ModelTerms
from services.controller.singularity import DEFAULT_MU_MAX, DEFAULT_W0, damped_solve

DEFAULT_NULL_DAMPING = 10.0  # [1/s] K_null, near-null-space joint damping while damped
DEFAULT_MAX_ERROR = 0.5  # max |λ_des − λ_cur| in the ρ metric (0.05 m at ρ = 0.1 m, or 0.5 rad)


@functools.lru_cache(maxsize=8)
def _metric(rho: float) -> Array:
    return se3.metric(rho)


class LieReference(NamedTuple):
    """The Lie-algebra quantities of one evaluation (exposed for tests and telemetry)."""

    lambda_cur: Array  # (6,) eq. 17
    lambda_des: Array  # (6,) eq. 18 (after projection if any)
    lambda_dot_cur: Array  # (6,) eq. 19
    lambda_ddot_ref: Array  # (6,) eq. 21
    Vdot_ref: Array  # (6,) eq. 22, body frame
    error_clipped: bool = False  # |λ_des − λ_cur|_W > max_error: the error was scaled down


def lie_target(setpoint: ControlSetpoint, project: bool) -> tuple[Array, Array]:
    """(T0, λ_des) for the setpoint (eqs. 15, 18); see the module docstring."""
    c = setpoint.constraint
    if project and c is not None and not setpoint.constrained:
        return c.T0, c.project(c.lambda_of_pose(setpoint.pose_des))
    if setpoint.t0 is not None and setpoint.lambda_des is not None:
        return setpoint.t0, setpoint.lambda_des
    if setpoint.t0 is not None:
        return setpoint.t0, se3.log(se3.inverse(setpoint.t0) @ setpoint.pose_des)
    return setpoint.pose_des, np.zeros(6)


def lie_reference(
    T0_inv: Array,
    lambda_des: Array,
    T_cur: Array,
    V_cur: Array,
    Kp: Array,
    Kv: Array,
    max_error: float = DEFAULT_MAX_ERROR,
    rho: float = se3.DEFAULT_RHO,
) -> LieReference:
    """Reference body acceleration V̇_ref (eqs. 17, 19, 21, 22); ``T0_inv`` = T0⁻¹."""
    lam = np.array(pin.log6(T0_inv.dot(T_cur)).vector)  # eq. 17: se3.log(T0⁻¹ T_cur)
    lam_dot = lambda_rate(lam, V_cur)  # eq. 19: se3.dexp_inv(-lam) @ V_cur
    err = lambda_des - lam
    w = _metric(rho)
    norm = math.sqrt(float(err.dot(w * err)))
    clipped = norm > max_error  # the error clip (module docstring, difference 1)
    if clipped:
        err = err * (max_error / norm)
    lam_ddot = Kp * err - Kv * lam_dot  # eq. 21 (λ̇_des = 0, eq. 20)
    # eq. 22: se3.dexp(-lam) @ lam_ddot + se3.dexp_dot(-lam, -lam_dot) @ lam_dot
    Vdot = body_acceleration(lam, lam_dot, lam_ddot)
    return LieReference(lam, lambda_des, lam_dot, lam_ddot, Vdot, clipped)


@dataclass
class LieSetpointControl:
    """eqs. 17–23 on the nominal model; gains (6,) diagonal (eq. 26)."""

    Kp: Array  # (6,) [1/s²] K_p,se3
    Kv: Array  # (6,) [1/s] K_v,se3
    project: bool = True
    max_error: float = DEFAULT_MAX_ERROR
    w0: float = DEFAULT_W0
    mu_max: float = DEFAULT_MU_MAX
    null_damping: float = DEFAULT_NULL_DAMPING
    _T0_key: bytes | None = field(default=None, init=False, repr=False)
    _T0_inv: Array = field(default_factory=lambda: np.eye(4), init=False, repr=False)
    _target_sp: ControlSetpoint | None = field(default=None, init=False, repr=False)
    _target_key: tuple[bytes, ...] = field(default=(), init=False, repr=False)
    _target: tuple[Array, Array] | None = field(default=None, init=False, repr=False)

    def target(self, setpoint: ControlSetpoint) -> tuple[Array, Array]:
        """`lie_target`, evaluated once per setpoint: a setpoint held over many steps (the
        operator's 50 Hz, a reshaper message) is projected (eq. 15) once, not every ms.
        Keyed by the setpoint object AND the bytes of its arrays (an in-place edit of the
        arrays is seen)."""
        t0, lam = setpoint.t0, setpoint.lambda_des
        key = (setpoint.pose_des.tobytes(), b"" if t0 is None else t0.tobytes(),
               b"" if lam is None else lam.tobytes())
        if setpoint is not self._target_sp or key != self._target_key or self._target is None:
            self._target = lie_target(setpoint, self.project)
            self._target_sp, self._target_key = setpoint, key
        return self._target

    def reference(self, terms: ModelTerms, setpoint: ControlSetpoint) -> LieReference:
        """eqs. 17–22 at the nominal state."""
        T0, lam_des = self.target(setpoint)
        key = T0.tobytes()  # T0⁻¹ cached by value (a new message may repeat the same T0)
        if key != self._T0_key:
            self._T0_key, self._T0_inv = key, se3.inverse(T0)
        rho = setpoint.constraint.rho if setpoint.constraint is not None else se3.DEFAULT_RHO
        return lie_reference(
            self._T0_inv, lam_des, terms.T_base_tcp, terms.twist_tcp, self.Kp, self.Kv,
            self.max_error, rho,
        )

    def torque(self, terms: ModelTerms, setpoint: ControlSetpoint, dt: float) -> LawOutput:
        """τ_c = M J⁺(V̇_ref − J̇q̇) + C q̇ + g (eq. 23)."""
        ref = self.reference(terms, setpoint)
        inv = damped_solve(terms.J_tcp, ref.Vdot_ref - terms.Jdot_dq_tcp, self.w0, self.mu_max)
        qdd = inv.x
        if inv.null_projector is not None:
            qdd = qdd - self.null_damping * (inv.null_projector @ terms.dq)
        tau = terms.M.dot(qdd) + terms.nle
        return LawOutput(tau, inv.damped, inv.manipulability, ref.error_clipped)

    def reset(self) -> None:
        """Forget the cached T0⁻¹ and target."""
        self._T0_key, self._target_sp, self._target = None, None, None
