"""J, J̇q̇ (LOCAL, tcp) and the Lie-algebra maps of eqs. 19 and 22 against finite differences
taken on the manifold."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from robots import indy7
from services.controller.kinematics import ModelEvaluator
from services.controller.lie_control import lie_reference

H = 1e-6


@pytest.fixture(scope="module")
def ev() -> ModelEvaluator:
    return ModelEvaluator(indy7.pinocchio_model())


def _states(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(indy7.HOME_Q + rng.uniform(-0.8, 0.8, 6), rng.normal(size=6)) for _ in range(n)]


def _fk(ev: ModelEvaluator, q: np.ndarray) -> np.ndarray:
    return ev.tcp_state(q, np.zeros(6))[0]


def test_local_jacobian_matches_manifold_fd(ev: ModelEvaluator) -> None:
    for q, dq in _states(10, 0):
        terms = ev.terms(q, dq)
        T = _fk(ev, q)
        J_fd = np.empty((6, 6))
        for i in range(6):
            e = np.zeros(6)
            e[i] = H
            J_fd[:, i] = se3.log(se3.inverse(_fk(ev, q - e)) @ _fk(ev, q + e)) / (2 * H)
        assert np.all(np.isfinite(terms.J_tcp))
        np.testing.assert_allclose(terms.J_tcp, J_fd, atol=1e-7)
        np.testing.assert_allclose(terms.T_base_tcp, T, atol=1e-12)


def test_jdot_qdot_is_derivative_of_body_twist(ev: ModelEvaluator) -> None:
    """J̇q̇ = d/dt (J(q + t q̇) q̇) at t = 0 (LOCAL spatial acceleration at q̈ = 0)."""
    h = 1e-5
    for q, dq in _states(10, 1):
        terms = ev.terms(q, dq)
        Jp = ev.terms(q + h * dq, dq).J_tcp
        Jm = ev.terms(q - h * dq, dq).J_tcp
        fd = (Jp @ dq - Jm @ dq) / (2 * h)
        np.testing.assert_allclose(terms.Jdot_dq_tcp, fd, atol=1e-6)


def test_eq19_lambda_dot_matches_fd(ev: ModelEvaluator) -> None:
    """λ̇ = dexp_{−λ}⁻¹ V (eq. 19) with λ(t) = log(T0⁻¹ T(q + t q̇))."""
    h = 1e-6
    rng = np.random.default_rng(2)
    for q, dq in _states(10, 2):
        T0 = _fk(ev, q) @ se3.exp(rng.normal(size=6) * 0.3)
        terms = ev.terms(q, dq)
        ref = lie_reference(se3.inverse(T0), np.zeros(6), terms.T_base_tcp, terms.twist_tcp,
                            np.zeros(6), np.zeros(6))
        lam_p = se3.log(se3.inverse(T0) @ _fk(ev, q + h * dq))
        lam_m = se3.log(se3.inverse(T0) @ _fk(ev, q - h * dq))
        np.testing.assert_allclose(ref.lambda_dot_cur, (lam_p - lam_m) / (2 * h), atol=1e-6)


def test_eq22_body_acceleration_matches_fd() -> None:
    """V̇ = dexp_{−λ} λ̈ + (d/dt dexp_{−λ}) λ̇ (eq. 22), with V(t) = body twist of
    T(t) = T0 exp(λ(t)) taken by a group finite difference (no dexp involved)."""
    rng = np.random.default_rng(3)
    eps, h = 1e-5, 1e-4
    for _ in range(20):
        T0 = se3.exp(rng.normal(size=6))
        lam0, lam_d, lam_dd = rng.normal(size=6) * 0.7, rng.normal(size=6), rng.normal(size=6)

        def T(t: float) -> np.ndarray:
            return T0 @ se3.exp(lam0 + t * lam_d + 0.5 * t * t * lam_dd)  # noqa: B023

        def V(t: float) -> np.ndarray:
            return se3.log(se3.inverse(T(t - eps)) @ T(t + eps)) / (2 * eps)

        Vdot_fd = (V(h) - V(-h)) / (2 * h)
        Vdot = se3.dexp(-lam0) @ lam_dd + se3.dexp_dot(-lam0, -lam_d) @ lam_d
        np.testing.assert_allclose(Vdot, Vdot_fd, atol=2e-5)
        np.testing.assert_allclose(V(0.0), se3.dexp(-lam0) @ lam_d, atol=1e-8)


def test_lie_reference_pd_is_along_the_line() -> None:
    """With λ_cur and λ_des on a line through the origin and λ̇ along it, λ̈_ref is along it
    (eq. 21), including when the error is clipped."""
    rng = np.random.default_rng(4)
    l = rng.normal(size=6)
    T0 = se3.exp(rng.normal(size=6))
    for a_cur, a_des, a_dot in [(0.1, 0.4, 0.2), (0.0, 3.0, -1.0), (-0.5, -0.45, 0.0)]:
        T_cur = T0 @ se3.exp(a_cur * l)
        V = se3.dexp(-a_cur * l) @ (a_dot * l)
        gains = np.full(6, 45.0)
        ref = lie_reference(se3.inverse(T0), a_des * l, T_cur, V, gains, gains)
        cross = ref.lambda_ddot_ref - l * (ref.lambda_ddot_ref @ l) / (l @ l)
        np.testing.assert_allclose(cross, 0.0, atol=1e-9)
        np.testing.assert_allclose(ref.lambda_dot_cur, a_dot * l, atol=1e-9)
