"""Oracles for the controller's fast paths: lie_maps against se3 (every branch of se3's
dexp / dexp_inv / dexp_dot, both sides of each threshold), the one-pass model terms against
Pinocchio's separate calls, the damped solve against numpy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import se3
from robots import indy7
from se3.group import PIN_DEXP_DOT_MIN_ANGLE, PIN_JACOBIAN_MIN_ANGLE, PIN_LOG_MAX_ANGLE
from se3.so3 import SMALL_ANGLE
from services.controller.kinematics import ModelEvaluator
from services.controller.lie_maps import body_acceleration, dexp_apply, lambda_rate
from services.controller.singularity import damped_solve

# rotation angles |ω| on both sides of every branch threshold of se3 and of the Taylor series
ANGLES = [0.0, 1e-7, 1e-3]
for _a in (SMALL_ANGLE, PIN_JACOBIAN_MIN_ANGLE, PIN_DEXP_DOT_MIN_ANGLE, PIN_LOG_MAX_ANGLE):
    ANGLES += [_a * (1 - 1e-6), _a * (1 + 1e-6)]
ANGLES += [0.03, 0.07, 0.5, 2.0, np.pi - 1e-4]
RTOL = 1e-13  # relative to the largest component: float rounding only


def _lam(rng: np.random.Generator, angle: float) -> np.ndarray:
    w = rng.normal(size=3)
    w *= angle / np.linalg.norm(w)
    return np.concatenate([rng.normal(size=3) * 0.3, w])


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape == (6,)
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("angle", ANGLES)
def test_lie_maps_equal_se3_to_rounding(angle: float) -> None:
    rng = np.random.default_rng(int(angle * 1e6) + 1)
    for _ in range(40):
        lam = _lam(rng, angle)
        V, lam_dot, lam_ddot = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6) * 30
        _close(lambda_rate(lam, V), se3.dexp_inv(-lam) @ V)  # eq. 19
        _close(  # eq. 22
            body_acceleration(lam, lam_dot, lam_ddot),
            se3.dexp(-lam) @ lam_ddot + se3.dexp_dot(-lam, -lam_dot) @ lam_dot,
        )
        _close(dexp_apply(lam, V), se3.dexp(lam) @ V)


def test_lambda_rate_inverts_the_body_twist_map() -> None:
    """Independent of se3's matrices: dexp_{−λ} (dexp_{−λ}⁻¹ V) = V at small and large λ."""
    rng = np.random.default_rng(5)
    for angle in (0.0, 0.01, 0.04, 1.0, 3.0):
        lam = _lam(rng, angle)
        V = rng.normal(size=6)
        _close(dexp_apply(-lam, lambda_rate(lam, V)), V)


def test_one_pass_terms_equal_pinocchio_separate_calls() -> None:
    """computeAllTerms + one frame placement gives bit-identical J, J̇q̇, T, M, nle, g to
    the full sequence (computeAllTerms, forwardKinematics with q̈ = 0, all frame placements)."""
    model = indy7.pinocchio_model()
    ev = ModelEvaluator(model)
    ref = model.createData()
    rng = np.random.default_rng(6)
    local = pin.ReferenceFrame.LOCAL
    for _ in range(20):
        q, dq = indy7.HOME_Q + rng.uniform(-1.5, 1.5, 6), rng.normal(size=6)
        terms = ev.terms(q, dq)
        pin.computeAllTerms(model, ref, q, dq)
        pin.forwardKinematics(model, ref, q, dq, np.zeros(6))
        pin.updateFramePlacements(model, ref)
        M = np.triu(ref.M) + np.triu(ref.M, 1).T
        assert np.array_equal(terms.M, M)
        assert np.array_equal(terms.T_base_tcp, ref.oMf[ev.tcp_id].homogeneous)
        assert np.array_equal(terms.J_tcp, pin.getFrameJacobian(model, ref, ev.tcp_id, local))
        assert np.array_equal(terms.J_ft, pin.getFrameJacobian(model, ref, ev.ft_id, local))
        assert np.array_equal(
            terms.Jdot_dq_tcp, pin.getFrameAcceleration(model, ref, ev.tcp_id, local).vector
        )
        assert np.array_equal(terms.nle, ref.nle) and np.array_equal(terms.g, ref.g)
        np.testing.assert_allclose(terms.twist_tcp, terms.J_tcp @ dq, rtol=0, atol=1e-15)


def test_damped_solve_matches_numpy_det_and_solve() -> None:
    model = indy7.pinocchio_model()
    ev = ModelEvaluator(model)
    rng = np.random.default_rng(7)
    for _ in range(50):
        J = ev.terms(indy7.HOME_Q + rng.uniform(-2, 2, 6), np.zeros(6)).J_tcp
        b = rng.normal(size=6)
        r = damped_solve(J, b)
        w = abs(np.linalg.det(J))
        assert r.manipulability == pytest.approx(w, rel=1e-12, abs=1e-300)
        if not r.damped:
            np.testing.assert_allclose(r.x, np.linalg.solve(J, b), rtol=1e-12, atol=1e-12)
    q = indy7.HOME_Q.copy()
    q[4] = 0.0  # wrist singularity: damped branch = Jᵀ(JJᵀ + μ²I)⁻¹ b
    J = ev.terms(q, np.zeros(6)).J_tcp
    b = rng.normal(size=6)
    r = damped_solve(J, b)
    assert r.damped
    mu2 = 0.1**2 * (1 - (r.manipulability / 0.005) ** 2)
    J_pinv = J.T @ np.linalg.inv(J @ J.T + mu2 * np.eye(6))
    np.testing.assert_allclose(r.x, J_pinv @ b, rtol=1e-10, atol=1e-12)
    assert r.null_projector is not None
    np.testing.assert_allclose(r.null_projector, np.eye(6) - J_pinv @ J, atol=1e-10)


def test_fixture_path_point_is_the_path_function() -> None:
    """path_point's pose is ConstraintLine.pose_at bit for bit; its tangent is dexp_{−λ} l."""
    from services.controller.virtual_fixture import path_point
    from services.metrics import constraint_line_from_screw

    T0 = se3.pose_from_pq([0.5, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0])
    line = constraint_line_from_screw(T0, [0, 0, -1.0], [0.5, 0.077, 0.3], 0.02)
    for alpha in np.linspace(-3.0, 3.0, 61):
        pt = path_point(line, float(alpha))
        assert np.array_equal(pt.T_base_path, line.pose_at(np.float64(alpha)))
        lam = line.lambda_at(np.float64(alpha))
        _close(pt.tangent_body, se3.dexp(-lam) @ line.line)
