"""The bounded bidirectional energy flow (eq. 6): bound, implicit equation, no chattering,
conditional integration."""

from __future__ import annotations

import numpy as np

from robots import indy7
from services.controller.configs import BOUND_C, NRIC_GAINS
from services.controller.energy_flow import NricEnergyFlow, solve_bounded_step
from services.controller.kinematics import ModelEvaluator
from services.controller.nominal import NominalRobot

DT = 1e-3


def _spd(rng: np.random.Generator) -> np.ndarray:
    A = rng.normal(size=(6, 6))
    return A @ A.T + 0.05 * np.eye(6)


def test_solution_satisfies_the_implicit_equation_and_branches() -> None:
    """(M/dt)(u − v) + dz(Bu + a) = 0, with each joint on a consistent branch."""
    rng = np.random.default_rng(0)
    clipped_cases = 0
    for _ in range(500):
        M, v = _spd(rng), rng.normal(size=6) * 0.5
        B = rng.uniform(1.0, 400.0, 6)
        a = rng.normal(size=6) * 30.0
        c = BOUND_C
        u, tau, _ = solve_bounded_step(M, v, B, a, c, DT)
        np.testing.assert_allclose(tau, B * u + a, atol=1e-9)
        dz = tau - np.clip(tau, -c, c)
        residual = (M / DT) @ (u - v) + dz
        assert np.all(np.isfinite(u))
        assert np.max(np.abs(residual)) < 1e-7 * max(1.0, np.max(np.abs(M / DT @ v)))
        clipped_cases += int(np.any(np.abs(tau) > c))
    assert clipped_cases > 100  # the test exercised the clipped branches


def test_diagonal_inertia_gives_kikuuwe_scalar_closed_form() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        m = rng.uniform(0.05, 3.0, 6)
        v, B, a = rng.normal(size=6), rng.uniform(1, 400, 6), rng.normal(size=6) * 30
        u, tau, _ = solve_bounded_step(np.diag(m), v, B, a, BOUND_C, DT)
        t_star = B * v + a
        g = B * DT / m
        expected = np.where(
            np.abs(t_star) <= BOUND_C, t_star, (t_star + g * BOUND_C * np.sign(t_star)) / (1 + g)
        )
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


def test_blocked_real_robot_bound_respected_no_chatter_no_windup() -> None:
    """Real robot blocked at q0; the nominal robot pushed by a constant torque. The torque
    reaching the real robot never exceeds c, settles without sign flips (no chattering),
    the nominal robot stops (pulled back by τ_fb), and the integral stays bounded."""
    ev = ModelEvaluator(indy7.pinocchio_model())
    nom = NominalRobot(ev)
    q0 = indy7.HOME_Q.copy()
    nom.seed(q0, np.zeros(6))
    flow = NricEnergyFlow(NRIC_GAINS, BOUND_C)
    push = np.array([40.0, -40.0, 30.0, 15.0, -12.0, 8.0])  # beyond c on every joint
    applied = []
    for _ in range(3000):
        terms = ev.terms(nom.q, nom.dq)
        v_free = nom.free_velocity(terms.g + push, DT)  # gravity-compensated + push
        out = flow.step(terms.M, q0, np.zeros(6), nom.q, v_free, DT)
        assert out.residual < 1e-6
        nom.advance(out.dq_nominal_next, DT)
        assert np.all(np.abs(out.tau_a_applied) <= BOUND_C + 1e-12)
        np.testing.assert_allclose(out.tau_fb, out.tau_a_applied - out.tau_a, atol=1e-12)
        applied.append(out.tau_a_applied)
    tail = np.array(applied[-500:])
    assert np.all(np.diff(np.sign(tail), axis=0) == 0)
    np.testing.assert_allclose(np.abs(tail[-1]), BOUND_C, rtol=1e-6)  # saturated, pushing back
    assert np.max(np.abs(nom.dq)) < 1e-6  # the nominal robot stopped
    # equilibrium: the excess push is held by the NRIC spring alone, integral frozen:
    # K_γ (K_p e + K_i s) = push + c sgn(push)  (no windup: s stays where clipping began)
    g = NRIC_GAINS
    held = g.K_gamma * (g.K_p * (nom.q - q0) + g.K_i * flow.integral)
    np.testing.assert_allclose(held, push + BOUND_C * np.sign(push), rtol=1e-4)
    assert np.all(np.isfinite(flow.integral))
    assert np.max(np.abs(flow.integral)) < 1e-3


def test_unbounded_integral_winds_up_when_blocked() -> None:
    """The same scenario with Λ = I (conventional admittance): τ_a grows beyond c."""
    ev = ModelEvaluator(indy7.pinocchio_model())
    nom = NominalRobot(ev)
    q0 = indy7.HOME_Q.copy()
    nom.seed(q0, np.zeros(6))
    flow = NricEnergyFlow(NRIC_GAINS, None)
    push = np.array([40.0, -40.0, 30.0, 15.0, -12.0, 8.0])
    for _ in range(500):
        terms = ev.terms(nom.q, nom.dq)
        out = flow.step(terms.M, q0, np.zeros(6), nom.q, nom.free_velocity(terms.g + push, DT), DT)
        nom.advance(out.dq_nominal_next, DT)
    assert np.all(np.abs(out.tau_a) > BOUND_C)
    np.testing.assert_allclose(out.tau_fb, 0.0)
