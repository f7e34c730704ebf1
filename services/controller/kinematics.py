"""Nominal-model terms for the control laws, from one Pinocchio model (robots.indy7).

Conventions (ARCHITECTURE.md): J is the LOCAL (body) Jacobian of the frame, rows (v, ω) in the
frame's own axes; J̇q̇ is Pinocchio's LOCAL spatial acceleration with q̈ = 0
(`getFrameAcceleration(..., LOCAL)`), i.e. d/dt(J q̇) at q̈ = 0 — the derivative of the body
twist's components, NOT the classical acceleration. tests/controller checks both against
finite differences.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from services.controller.records import Array, ControllerError, ModelTerms

TCP_FRAME = "tcp"
FT_FRAME = "ft_sensor"
_LOCAL = pin.ReferenceFrame.LOCAL


class ModelEvaluator:
    """Evaluates M, C q̇ + g, g, tcp/ft_sensor Jacobians and J̇q̇ at a joint state.

    Owns one ``pin.Data`` (not thread-safe); every call recomputes everything it returns.
    """

    def __init__(self, model: pin.Model) -> None:
        if model.nq != 6 or model.nv != 6:
            raise ControllerError(f"expected a 6-DoF model, got nq={model.nq}, nv={model.nv}")
        for name in (TCP_FRAME, FT_FRAME):
            if not model.existFrame(name):
                names = [f.name for f in model.frames]
                raise ControllerError(f"frame {name!r} not in model; available: {names}")
        self.model = model
        self.data = model.createData()
        self.tcp_id = int(model.getFrameId(TCP_FRAME))
        self.ft_id = int(model.getFrameId(FT_FRAME))
        self._zero = np.zeros(model.nv)
        self._lower = np.tril_indices(model.nv, -1)  # CRBA fills the upper triangle only

    def terms(self, q: Array, dq: Array) -> ModelTerms:
        """All nominal-model terms at (q, q̇) (eqs. 4, 23)."""
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, dq)
        pin.forwardKinematics(m, d, q, dq, self._zero)  # data.a = J̇q̇ terms (q̈ = 0)
        pin.updateFramePlacements(m, d)
        M = d.M.copy()
        M[self._lower] = M.T[self._lower]
        return ModelTerms(
            q=q,
            dq=dq,
            T_base_tcp=d.oMf[self.tcp_id].homogeneous.copy(),
            J_tcp=pin.getFrameJacobian(m, d, self.tcp_id, _LOCAL),
            Jdot_dq_tcp=pin.getFrameAcceleration(m, d, self.tcp_id, _LOCAL).vector.copy(),
            J_ft=pin.getFrameJacobian(m, d, self.ft_id, _LOCAL),
            M=M,
            nle=d.nle.copy(),
            g=d.g.copy(),
        )

    def tcp_state(self, q: Array, dq: Array) -> tuple[Array, Array]:
        """(T_base_tcp (4, 4), body twist J(q) q̇ (6,)) from the model at a joint state."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, dq)
        T = pin.updateFramePlacement(m, d, self.tcp_id).homogeneous.copy()
        V = pin.getFrameVelocity(m, d, self.tcp_id, _LOCAL).vector.copy()
        return T, V

    def gravity(self, q: Array) -> Array:
        """g(q) (6,) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def forward_dynamics(self, q: Array, dq: Array, tau: Array) -> Array:
        """q̈ = ABA(q, q̇, τ) (6,) [rad/s²] (nominal robot of the admittance structure)."""
        return np.array(pin.aba(self.model, self.data, q, dq, tau))
