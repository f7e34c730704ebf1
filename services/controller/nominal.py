"""The nominal robot (proxy) of the admittance structure, integrated every control period.

    M(q_n) q̈_n + C(q_n, q̇_n) q̇_n + g(q_n) = τ_c + J_ft(q_n)ᵀ F_ext + τ_fb

F_ext is the measured wrench the environment exerts on the tool (f, n), at the F/T sensor
origin, in the sensor frame; J_ft is the LOCAL Jacobian of the ``ft_sensor`` frame, so
J_ftᵀ F_ext is its joint torque: a push on the tool makes the nominal robot yield along the
push (tested), which is the admittance. Integration: ABA + semi-implicit Euler,
q̇_n⁺ = q̇_n + dt q̈_n, q_n⁺ = q_n + dt q̇_n⁺; the velocity update that includes τ_fb is the
implicit one of `energy_flow.py`. Seeded from the real robot at start and restart
(q_n = q, q̇_n = q̇; the NRIC integral is reset by its owner).

Wrench dead band (our addition): F_ext enters through a soft dead zone on |f| and |n|
separately, f' = f (1 − δ_f/|f|) for |f| > δ_f, else 0 (continuous). A tared F/T sensor keeps
a residual offset; without the dead band the admittance yields to it: with the default
scenario's 0.54 N residual bias the nominal robot of N3 settles ~2.3 mm off the path
(task inertia × K_p,se3 ≈ 225 N/m). δ_f = 1 N, δ_n = 0.1 Nm, below the 30 N / 15 Nm warning
levels by far.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from services.controller.kinematics import ModelEvaluator
from services.controller.records import Array, ControllerError, ModelTerms
from services.controller.safety import all_finite

WRENCH_DEADBAND = (1.0, 0.1)  # (δ_f [N], δ_n [Nm])


def soft_deadband(x: Array, delta: float) -> Array:
    """x (1 − δ/|x|) for |x| > δ, else 0 (continuous, direction kept)."""
    n = math.sqrt(float(x @ x))
    if n <= delta:
        return np.zeros_like(x)
    return x * (1.0 - delta / n)


@dataclass
class NominalRobot:
    """State (q_n, q̇_n) of the proxy; ``seeded`` is False until the first real sample."""

    evaluator: ModelEvaluator
    q: Array = field(default_factory=lambda: np.zeros(6))  # [rad]
    dq: Array = field(default_factory=lambda: np.zeros(6))  # [rad/s]
    seeded: bool = False
    deadband: tuple[float, float] = WRENCH_DEADBAND

    def seed(self, q: Array, dq: Array) -> None:
        """q_n = q, q̇_n = q̇ (start/restart)."""
        self.q, self.dq, self.seeded = np.array(q, float), np.array(dq, float), True

    def external_torque(self, terms: ModelTerms, wrench: Array) -> Array:
        """J_ft(q_n)ᵀ F_ext (6,) [Nm], F_ext through the dead band."""
        tau = self.external_torque_or_none(terms, wrench)
        return np.zeros(6) if tau is None else tau

    def external_torque_or_none(self, terms: ModelTerms, wrench: Array) -> Array | None:
        """`external_torque`, or None when both |f| and |n| are inside the dead band (the
        torque is exactly zero then): the per-step path, with the dead band in floats."""
        f0, f1, f2, n0, n1, n2 = wrench.tolist()
        nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        df, dn = self.deadband
        if nf <= df and nn <= dn:
            return None
        sf = 1.0 - df / nf if nf > df else 0.0  # soft_deadband's scale, 0 inside
        sn = 1.0 - dn / nn if nn > dn else 0.0
        F = np.array([f0 * sf, f1 * sf, f2 * sf, n0 * sn, n1 * sn, n2 * sn])
        return np.asarray(terms.J_ft.T.dot(F))

    def free_velocity(self, tau: Array, dt: float) -> Array:
        """q̇_n + dt ABA(q_n, q̇_n, τ): the velocity after the step without τ_fb."""
        ev = self.evaluator
        # pin.aba returns a view of the data's q̈, used at once here (no copy)
        return self.dq + dt * pin.aba(ev.model, ev.data, self.q, self.dq, tau)

    def advance(self, dq_next: Array, dt: float) -> None:
        """Semi-implicit Euler position update with the solved velocity."""
        if not all_finite(dq_next):
            raise ControllerError(f"nominal velocity not finite: {dq_next}")
        self.dq = dq_next
        self.q = self.q + dt * dq_next
