"""Eq. 7 weights, the weighted SVD line fit (eqs. 8, 9, 13) and screw extraction (eqs. 10-11)."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.identifier.fit import fit_line
from services.identifier.screw_params import screw_stack
from services.identifier.weights import wrench_weights


def paper_eq7(F: np.ndarray) -> np.ndarray:
    """Eq. 7 written out literally (no floor): w_f = |f|/sum|f|, w = (w_f^-1/sum w_f^-1 + ...)/2."""
    nf, nn = np.linalg.norm(F[:, :3], axis=1), np.linalg.norm(F[:, 3:], axis=1)
    wf, wn = nf / nf.sum(), nn / nn.sum()
    return 0.5 * ((1 / wf) / (1 / wf).sum() + (1 / wn) / (1 / wn).sum())


def test_weights_match_eq7_above_the_floor() -> None:
    rng = np.random.default_rng(0)
    F = rng.normal(0, 10, (50, 6)) + 20.0  # all norms well above the floors
    np.testing.assert_allclose(wrench_weights(F, 50, 2.0, 0.2), paper_eq7(F), rtol=1e-12)


def test_zero_and_tiny_wrenches_are_floored() -> None:
    F = np.zeros((4, 6))
    F[1] = [1e-9, 0, 0, 0, 0, 1e-12]  # tiny
    F[2] = [40, 0, 0, 0, 0, 4]  # a push
    w = wrench_weights(F, 4, 2.0, 0.2)
    assert np.all(np.isfinite(w)) and w.sum() == pytest.approx(1.0)
    assert w[0] == pytest.approx(w[1]) == pytest.approx(w[3])  # below the floor: equal
    assert w[2] == pytest.approx(w[0] / 20)  # 40 N vs the 2 N floor, 4 Nm vs 0.2 Nm


def test_no_wrench_gives_uniform_weights() -> None:
    np.testing.assert_allclose(wrench_weights(None, 5, 2.0, 0.2), np.full(5, 0.2))
    with pytest.raises(ValueError, match="shape"):
        wrench_weights(np.zeros((4, 6)), 5, 2.0, 0.2)
    with pytest.raises(ValueError, match="sample 1"):
        wrench_weights(np.array([[0.0] * 6, [np.nan] * 6]), 2, 2.0, 0.2)


def _door_lambdas(n: int = 50, reverse: bool = False) -> tuple[np.ndarray, np.ndarray]:
    l_true = se3.twist_from_screw([0, 0, 1.0], [0.2, 0.1, 0.0], 0.01)
    alpha = np.linspace(0.0, 0.8, n)
    if reverse:
        alpha = alpha[::-1]
    return alpha[:, None] * l_true, l_true


def test_noise_free_line_is_exact_and_oriented_along_the_motion() -> None:
    rho = 0.1
    for reverse in (False, True):
        lam, l_true = _door_lambdas(reverse=reverse)
        fit = fit_line(lam, np.ones(len(lam)), rho)
        l_w = l_true / np.sqrt(l_true @ (se3.metric(rho) * l_true))
        expected = -l_w if reverse else l_w
        np.testing.assert_allclose(fit.line, expected, atol=1e-10)
        np.testing.assert_allclose(fit.lambda_bar, lam.mean(axis=0), atol=1e-12)
        assert fit.med == pytest.approx(0.0, abs=1e-12)
        assert fit.singular_value_ratio < 1e-7  # eigh of Z^T Z: sqrt(eps) floor


def test_med_is_the_weighted_distance_to_the_one_path_function() -> None:
    rng = np.random.default_rng(3)
    lam, _ = _door_lambdas(80)
    lam = lam + rng.normal(0, 1e-3, lam.shape)
    w = rng.uniform(0.5, 2.0, len(lam))
    fit = fit_line(lam, w, 0.1)
    line = se3.ConstraintLine(np.eye(4), fit.line, fit.lambda_bar, 0.1)
    d = lam - line.project(lam)  # eq. 15
    dist = np.sqrt(np.sum(d * d * se3.metric(0.1), axis=1))
    assert fit.med == pytest.approx(float(w @ dist / w.sum()), rel=1e-10)
    # eq. 9: the weighted mean, not the plain one
    np.testing.assert_allclose(fit.lambda_bar, w @ lam / w.sum(), atol=1e-15)


def test_line_covariance_matches_monte_carlo() -> None:
    """The sandwich covariance of l equals the spread over repeated noisy fits (+-10 %)."""
    rng = np.random.default_rng(4)
    _, l_true = _door_lambdas()
    alpha = np.linspace(-0.4, 0.4, 200)
    scale = np.array([0.1, 0.1, 0.1, 1, 1, 1]) * 3e-3
    lines, predicted = [], []
    for _ in range(400):
        lam = alpha[:, None] * l_true + rng.normal(0, 1, (200, 6)) * scale
        fit = fit_line(lam, np.ones(200), 0.1)
        lines.append(fit.line)
        predicted.append(np.sqrt(np.diag(fit.cov[:6, :6])))
    ratio = np.std(lines, axis=0) / np.mean(predicted, axis=0)
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio


def test_screw_stack_agrees_with_se3_screws() -> None:
    T = se3.exp(np.array([0.5, 0.1, 0.3, 0.2, -0.1, 0.4]))
    line = se3.twist_from_screw([0.1, 0.2, 1.0], [0.15, -0.05, 0.0], 0.004)
    params = np.concatenate([line, 0.3 * line])[None]  # lam_bar on the line: perp = 0
    out = screw_stack(params, T, 0.1, prismatic=False)
    ref = se3.screw_to_base(se3.screw_from_line(line), T)
    assert ref.point is not None and ref.pitch is not None
    np.testing.assert_allclose(out.axis[0], ref.axis, atol=1e-12)
    np.testing.assert_allclose(out.point[0], ref.point, atol=1e-12)
    assert out.pitch[0] == pytest.approx(ref.pitch, abs=1e-12)
    assert out.radius[0] == pytest.approx(se3.screw_from_line(line).radius, abs=1e-12)
    pr = screw_stack(np.concatenate([[0.3, 0.4, 0.0, 0, 0, 0], np.zeros(6)])[None], T, 0.1, True)
    np.testing.assert_allclose(pr.axis[0], T[:3, :3] @ np.array([0.6, 0.8, 0.0]), atol=1e-12)


def test_tangent_basis_is_orthonormal_and_normal_to_the_axis() -> None:
    from services.identifier.screw_params import _tangent_basis

    rng = np.random.default_rng(5)
    axes = [np.array([1.0, 0, 0]), np.array([0, 0, -1.0])] + list(rng.normal(size=(20, 3)))
    for a in axes:
        a = a / np.linalg.norm(a)
        E = _tangent_basis(a)
        np.testing.assert_allclose(E.T @ E, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(a @ E, 0.0, atol=1e-12)
        np.testing.assert_allclose(np.cross(E[:, 0], E[:, 1]), a, atol=1e-12)
