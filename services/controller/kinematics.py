"""Nominal-model terms for the control laws, from one Pinocchio model (robots.indy7).

Conventions (docs/architecture.md): J is the LOCAL (body) Jacobian of the frame, rows (v, ω) in the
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
        # CRBA fills the upper triangle only: flat indices of the strict lower triangle and
        # of its mirror, to symmetrise with one fancy-indexed copy
        n = model.nv
        lower = np.tril_indices(n, -1)
        self._lower_flat = np.ravel_multi_index(lower, (n, n))
        self._upper_flat = np.ravel_multi_index((lower[1], lower[0]), (n, n))

    def terms(self, q: Array, dq: Array) -> ModelTerms:
        """All nominal-model terms at (q, q̇) (eqs. 4, 23), from ONE Pinocchio pass.

        ``computeAllTerms`` runs the kinematics with q̈ = 0, so ``data.a`` already holds the
        bias accelerations J̇q̇ needs (identical to ``forwardKinematics(q, q̇, 0)``, checked
        bitwise in tests/controller/test_model_terms.py); the joint Jacobians, M, nle and g
        come from the same pass. Only the tcp placement is updated (the ft_sensor Jacobian
        and the LOCAL accelerations need the joint placements only).
        """
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, dq)
        T = pin.updateFramePlacement(m, d, self.tcp_id).homogeneous  # a new array
        M = d.M.copy()
        flat = M.reshape(-1)
        flat[self._lower_flat] = flat[self._upper_flat]
        J = pin.getFrameJacobian(m, d, self.tcp_id, _LOCAL)  # a new array
        return ModelTerms(  # positional, in field order (cheaper than keywords)
            q,  # q
            dq,  # dq
            T,  # T_base_tcp
            J,  # J_tcp
            pin.getFrameAcceleration(m, d, self.tcp_id, _LOCAL).vector.copy(),  # Jdot_dq_tcp
            pin.getFrameJacobian(m, d, self.ft_id, _LOCAL),  # J_ft
            M,  # M
            d.nle.copy(),  # nle
            d.g.copy(),  # g
            J.dot(dq),  # twist_tcp
        )

    def tcp_state(self, q: Array, dq: Array) -> tuple[Array, Array]:
        """(T_base_tcp (4, 4), body twist J(q) q̇ (6,)) from the model at a joint state."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, dq)
        T = pin.updateFramePlacement(m, d, self.tcp_id).homogeneous  # a new array
        V = pin.getFrameVelocity(m, d, self.tcp_id, _LOCAL).vector.copy()
        return T, V

    def gravity(self, q: Array) -> Array:
        """g(q) (6,) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def forward_dynamics(self, q: Array, dq: Array, tau: Array) -> Array:
        """q̈ = ABA(q, q̇, τ) (6,) [rad/s²] (nominal robot of the admittance structure)."""
        return np.array(pin.aba(self.model, self.data, q, dq, tau))
