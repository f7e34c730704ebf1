"""SE(3)/SO(3) against independent oracles: scipy expm/logm, Pinocchio, finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sl

import se3

RNG_SEED = 7
CORNER_ANGLES = [0.0, 1e-12, 1e-8, 1e-4, 5e-4, 1e-3, 0.019, 0.021, 0.049, 0.051, 0.099, 0.101,
                 1.0, np.pi - 1e-6]


def random_twists(n: int, seed: int = RNG_SEED, max_angle: float = 3.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xi = rng.normal(size=(n, 6))
    axis = xi[:, 3:] / np.linalg.norm(xi[:, 3:], axis=1, keepdims=True)
    xi[:, 3:] = axis * rng.uniform(0, max_angle, size=(n, 1))
    return xi


def corner_twists() -> np.ndarray:
    rng = np.random.default_rng(RNG_SEED + 1)
    out = []
    for angle in CORNER_ANGLES:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out.append(np.concatenate([rng.normal(size=3), angle * axis]))
    return np.array(out)


ALL_TWISTS = np.vstack([random_twists(40), corner_twists()])


def both_paths(fn, x: np.ndarray) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """fn on one element (Pinocchio-backed) and as a stack of one (numpy closed form)."""
    return [fn(x), fn(x[None])[0]]


def series_dexp(xi: np.ndarray) -> np.ndarray:
    """Oracle: sum_k ad^k/(k+1)! as the top-right block of expm([[ad, I], [0, 0]])."""
    aug = np.zeros((12, 12))
    aug[:6, :6] = se3.ad(xi)
    aug[:6, 6:] = np.eye(6)
    return sl.expm(aug)[:6, 6:]


@pytest.mark.parametrize("xi", ALL_TWISTS)
def test_exp_matches_expm_and_pinocchio(xi: np.ndarray) -> None:
    for T in both_paths(se3.exp, xi):
        assert np.all(np.isfinite(T))
        np.testing.assert_allclose(T, sl.expm(se3.hat(xi)), atol=1e-12)
        np.testing.assert_allclose(T, pin.exp6(pin.Motion(xi)).homogeneous, atol=1e-12)


@pytest.mark.parametrize("xi", ALL_TWISTS)
def test_log_round_trips_and_matches_pinocchio_and_logm(xi: np.ndarray) -> None:
    T = se3.exp(xi)
    for lam in both_paths(se3.log, T):
        assert np.all(np.isfinite(lam))
        np.testing.assert_allclose(se3.exp(lam), T, atol=1e-12)
        # Pinocchio's log6 returns (v, w), the same order as ours.
        np.testing.assert_allclose(lam, pin.log6(T).vector, atol=1e-8)
        if np.linalg.norm(xi[3:]) < np.pi - 1e-3:
            np.testing.assert_allclose(lam, xi, atol=1e-9)
            np.testing.assert_allclose(se3.hat(lam), np.real(sl.logm(T)), atol=1e-8)


def test_log_near_pi_is_principal_and_finite() -> None:
    axis = np.array([0.0, 0.6, 0.8])
    for angle in [np.pi - 1e-6, np.pi, np.pi + 1e-6]:
        xi = np.concatenate([[0.1, -0.2, 0.3], angle * axis])
        for lam in both_paths(se3.log, se3.exp(xi)):
            assert np.all(np.isfinite(lam))
            assert np.linalg.norm(lam[3:]) <= np.pi + 1e-12
            np.testing.assert_allclose(se3.exp(lam), se3.exp(xi), atol=1e-9)


def test_stacks_equal_single_calls() -> None:
    xs = ALL_TWISTS
    Ts = se3.exp(xs)
    np.testing.assert_allclose(se3.log(Ts), np.array([se3.log(T) for T in Ts]), atol=1e-9)
    np.testing.assert_allclose(se3.dexp(xs), np.array([se3.dexp(x) for x in xs]), atol=1e-12)
    np.testing.assert_allclose(se3.dexp_inv(xs)[3], se3.dexp_inv(xs[3]), atol=1e-12)
    grid = xs.reshape(3, -1, 6)  # arbitrary leading shape
    np.testing.assert_allclose(se3.exp(grid).reshape(-1, 4, 4), se3.exp(xs), atol=0)


@pytest.mark.parametrize("xi", ALL_TWISTS)
def test_dexp_equals_series_and_pinocchio(xi: np.ndarray) -> None:
    for D in both_paths(se3.dexp, xi):
        assert np.all(np.isfinite(D))
        np.testing.assert_allclose(D, series_dexp(xi), atol=1e-12)
    # docs/architecture.md: pin.Jexp6(x) = dexp_{-x}, pin.Jlog6(exp x) = dexp_{-x}^{-1}; Pinocchio
    # 4.1 loses accuracy below ~0.05 rad (see se3.group.PIN_JACOBIAN_MIN_ANGLE).
    angle = np.linalg.norm(xi[3:])
    if angle >= 0.05:
        np.testing.assert_allclose(pin.Jexp6(pin.Motion(-xi)), series_dexp(xi), atol=1e-12)
    if 0.05 <= angle < np.pi - 1e-3:
        for Dinv in both_paths(se3.dexp_inv, xi):
            np.testing.assert_allclose(pin.Jlog6(pin.SE3(se3.exp(-xi))), Dinv, atol=1e-8)
    for Dinv in both_paths(se3.dexp_inv, xi):
        np.testing.assert_allclose(Dinv, np.linalg.inv(series_dexp(xi)), atol=1e-10)


def test_pinocchio_jacobians_are_inaccurate_at_small_angles() -> None:
    """Why se3 does not hand small angles to Pinocchio: Jexp6 errs by > 1e-7 at 5e-4 rad."""
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(20):
        xi = rng.normal(size=6)
        xi[3:] *= 5e-4 / np.linalg.norm(xi[3:])
        worst = max(worst, float(np.abs(pin.Jexp6(pin.Motion(-xi)) - series_dexp(xi)).max()))
        np.testing.assert_allclose(se3.dexp(xi), series_dexp(xi), atol=1e-14)
    assert worst > 1e-7


@pytest.mark.parametrize("xi", ALL_TWISTS)
def test_dexp_inv_is_inverse(xi: np.ndarray) -> None:
    for Dinv in both_paths(se3.dexp_inv, xi):
        assert np.all(np.isfinite(Dinv))
        np.testing.assert_allclose(Dinv @ series_dexp(xi), np.eye(6), atol=1e-10)


@pytest.mark.parametrize("xi", ALL_TWISTS)
def test_dexp_dot_matches_central_differences(xi: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    xi_dot = rng.normal(size=6)
    h = 1e-6
    # Differences of the numpy closed form (a stack of two): Pinocchio's own small-angle
    # branches are accurate but not smooth to 1e-7 under differencing.
    pair = se3.dexp(np.stack([xi + h * xi_dot, xi - h * xi_dot]))
    numeric = (pair[0] - pair[1]) / (2 * h)
    analytic = se3.dexp_dot(xi, xi_dot)
    assert np.all(np.isfinite(analytic))
    np.testing.assert_allclose(analytic, numeric, atol=1e-7)
    # the single-element fast path agrees with the exact complex step of the stack path
    exact = se3.dexp_dot(xi[None], xi_dot[None])[0]
    np.testing.assert_allclose(analytic, exact, atol=5e-8)


def test_left_trivialised_derivative_of_exp() -> None:
    """d/dt exp(x) = (dexp_x xdot)^ exp(x), checked by finite differences."""
    for xi in random_twists(10, seed=11):
        xi_dot = np.random.default_rng(5).normal(size=6)
        h = 1e-6
        dT = (se3.exp(xi + h * xi_dot) - se3.exp(xi - h * xi_dot)) / (2 * h)
        np.testing.assert_allclose(dT, se3.hat(se3.dexp(xi) @ xi_dot) @ se3.exp(xi), atol=1e-7)


def test_body_twist_relation_eq19() -> None:
    """For T(t) = T0 exp(lam(t)): body twist V = (T^-1 dT/dt)v = dexp_{-lam} lam_dot (eq. 19)."""
    T0 = se3.exp(np.array([0.3, -0.1, 0.5, 0.2, 0.1, -0.4]))
    for lam in random_twists(10, seed=13):
        lam_dot = np.random.default_rng(17).normal(size=6)
        h = 1e-6
        dT = (T0 @ se3.exp(lam + h * lam_dot) - T0 @ se3.exp(lam - h * lam_dot)) / (2 * h)
        V = se3.vee(se3.inverse(T0 @ se3.exp(lam)) @ dT)
        np.testing.assert_allclose(V, se3.dexp(-lam) @ lam_dot, atol=1e-7)


def test_so3_against_scipy() -> None:
    for w in corner_twists()[:, 3:]:
        R = se3.so3_exp(w)
        np.testing.assert_allclose(R, sl.expm(se3.so3_hat(w)), atol=1e-12)
        np.testing.assert_allclose(se3.so3_dexp_inv(w) @ se3.so3_dexp(w), np.eye(3), atol=1e-10)
        assert np.all(np.isfinite(se3.so3_log(R)))


def test_quaternion_round_trip_and_order() -> None:
    # 90 degrees about z: (x, y, z, w) = (0, 0, sin 45, cos 45).
    q = np.array([0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(se3.quat_to_matrix(q), se3.so3_exp([0, 0, np.pi / 2]), atol=1e-15)
    for xi in ALL_TWISTS:
        T = se3.exp(xi)
        p, q = se3.pq_from_pose(T)
        assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(se3.pose_from_pq(p, q), T, atol=1e-12)
