"""Task-space PD with gravity on the nominal robot (paper eq. 4; N1, N2, C1, C2, C3).

    τ_c = Jᵀ (K e − D V) + g(q_n)

Pose error (our choice, the paper leaves it open): in the TCP body frame,
    e = (R_nᵀ (p_des − p_n),  log(R_nᵀ R_des))
with J the LOCAL tcp Jacobian and V = J q̇_n the body twist. With K, D isotropic within the
translation and the rotation blocks (eqs. 24, 25) this equals the world-frame error
(p_des − p_n, log(R_des R_nᵀ)) with the world-aligned Jacobian. Position converges along the
straight segment p_n → p_des: the "linear convergence in task space" of section III-D that
makes N1 cut corners of a door's arc. The desired velocity is zero (setpoint control).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from services.controller.records import Array, ControlSetpoint, LawOutput, ModelTerms


def pose_error_body(T_cur: Array, T_des: Array) -> Array:
    """e = (R_curᵀ (p_des − p_cur), log(R_curᵀ R_des)) (6,) in the current body frame (eq. 4)."""
    Rt = T_cur[:3, :3].T
    e = np.empty(6)
    e[:3] = Rt @ (T_des[:3, 3] - T_cur[:3, 3])  # (`@`: .dot sums a 3x3 view in another order)
    e[3:] = pin.log3(Rt.dot(T_des[:3, :3]))  # principal log (= se3.so3_log, 40x faster)
    return e


@dataclass
class TaskSpacePD:
    """eq. 4 with stiffness K and damping D (6,) diagonal, (translation, rotation)."""

    K: Array  # (6,) [N/m ×3, Nm/rad ×3]
    D: Array  # (6,) [Ns/m ×3, Nms/rad ×3]
    gravity: bool = True

    def torque(self, terms: ModelTerms, setpoint: ControlSetpoint, dt: float) -> LawOutput:
        """τ_c = Jᵀ(K e − D ṗ_n) + g (eq. 4)."""
        e = pose_error_body(terms.T_base_tcp, setpoint.pose_des)
        wrench = self.K * e - self.D * terms.twist_tcp
        tau = terms.J_tcp.T.dot(wrench)
        if self.gravity:
            tau = tau + terms.g
        return LawOutput(tau)

    def reset(self) -> None:
        """Stateless."""
