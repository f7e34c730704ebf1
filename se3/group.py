"""SE(3): hat, ad, exp, log, dexp and its inverse and time derivative (paper eqs. 1-2, 16, 19, 22).

Twists are ordered (v, w), linear first: the paper's lambda = (eta, xi) and Pinocchio's
`Motion`. All functions take a single element or a stack (..., 6) / (..., 4, 4).

dexp_x = sum_k ad_x^k / (k+1)!, so that d/dt exp(x) = (dexp_x xdot)^ exp(x) (left
trivialisation). The body twist of T = T0 exp(lam) is V = dexp_{-lam} lam_dot (eq. 19):
dexp_{-x} is the right Jacobian. Pinocchio's `Jexp6(x)` equals dexp_{-x}.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from se3.so3 import (
    SMALL_ANGLE,
    _coefficients,
    _theta2,
    so3_dexp,
    so3_dexp_inv,
    so3_exp,
    so3_hat,
    so3_log,
    so3_vee,
)

Array = NDArray[np.float64]

COMPLEX_STEP = 1e-30  # complex-step size for dexp_dot: exact to round-off, no cancellation
PIN_LOG_MAX_ANGLE = np.pi - 1e-3  # [rad] single-element dexp_inv via Pinocchio's Jlog6 below this
# Pinocchio 4.1's Jexp6/Jlog6 lose accuracy at small angles (measured: 1.8e-6 absolute error
# at |w| = 5e-4 rad, 3e-8 at 1e-3, 8e-11 at 1e-2, against the series oracle); below this
# angle single elements take the numpy closed form, which is accurate to 1e-15 everywhere.
PIN_JACOBIAN_MIN_ANGLE = 0.05  # [rad]
# dexp_dot by central differences of Pinocchio's Jexp6 above this angle (measured error
# <= 1.3e-8 at 0.1 rad, ~2e-10 beyond 0.5 rad); exact complex step below.
PIN_DEXP_DOT_MIN_ANGLE = 0.1  # [rad]
DEXP_DOT_STEP = 1e-5
PIN_LOOP_MAX_STACK = 64  # stacks up to this size: a loop over Pinocchio beats numpy's overhead


def _single_real(x: NDArray, shape: tuple[int, ...]) -> bool:
    """True for one real element: those calls go to Pinocchio's C++ (100x faster than numpy)."""
    return x.shape == shape and x.dtype == np.float64


def hat(xi: ArrayLike) -> Array:
    """Twist (v, w) -> 4x4 matrix in se(3)."""
    xi = np.asarray(xi)
    out = np.zeros(xi.shape[:-1] + (4, 4), dtype=np.result_type(xi, np.float64))
    out[..., :3, :3] = so3_hat(xi[..., 3:])
    out[..., :3, 3] = xi[..., :3]
    return out


def vee(X: ArrayLike) -> Array:
    """4x4 matrix in se(3) -> twist (v, w)."""
    X = np.asarray(X)
    return np.concatenate([X[..., :3, 3], so3_vee(X[..., :3, :3])], axis=-1)


def ad(xi: ArrayLike) -> Array:
    """Adjoint of the Lie algebra, ad_xi y = [xi, y]: [[w^, v^], [0, w^]] for (v, w) order."""
    xi = np.asarray(xi)
    out = np.zeros(xi.shape[:-1] + (6, 6), dtype=np.result_type(xi, np.float64))
    W = so3_hat(xi[..., 3:])
    out[..., :3, :3] = W
    out[..., 3:, 3:] = W
    out[..., :3, 3:] = so3_hat(xi[..., :3])
    return out


def Ad(T: ArrayLike) -> Array:
    """Adjoint of the group: Ad_T xi = (T xi^ T^-1)v, 6x6 for (v, w) order."""
    T = np.asarray(T, dtype=np.float64)
    R, p = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., :3, 3:] = so3_hat(p) @ R
    return out


def exp(xi: ArrayLike) -> Array:
    """exp: se(3) -> SE(3); R = exp(w), p = dexp_w v (eq. 16 with eq. 2)."""
    xi = np.asarray(xi, dtype=np.float64)
    if _single_real(xi, (6,)):
        return pin.exp6(xi).homogeneous
    if xi.ndim == 2 and xi.shape[0] <= PIN_LOOP_MAX_STACK and xi.shape[1] == 6:
        return np.array([pin.exp6(x).homogeneous for x in xi]).reshape(-1, 4, 4)
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = so3_exp(xi[..., 3:])
    T[..., :3, 3] = np.einsum("...ij,...j->...i", so3_dexp(xi[..., 3:]), xi[..., :3])
    T[..., 3, 3] = 1.0
    return T


def log(T: ArrayLike) -> Array:
    """Principal log: SE(3) -> se(3), (v, w) with |w| <= pi (eqs. 1-2)."""
    T = np.asarray(T, dtype=np.float64)
    if _single_real(T, (4, 4)):
        return np.array(pin.log6(T).vector)
    w = so3_log(T[..., :3, :3])
    v = np.einsum("...ij,...j->...i", so3_dexp_inv(w), T[..., :3, 3])
    return np.concatenate([v, w], axis=-1)


def inverse(T: ArrayLike) -> Array:
    """Inverse of a rigid transform (..., 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _q_block(xi: NDArray) -> NDArray:
    """Upper-right block of dexp_xi (Barfoot's Q(v, w)); analytic in xi for complex steps."""
    v, w = xi[..., :3], xi[..., 3:]
    V, W = so3_hat(v), so3_hat(w)
    t2 = _theta2(w)
    small = np.real(t2) < SMALL_ANGLE**2
    t2_safe = np.where(small, 1.0, t2)
    t = np.sqrt(t2_safe)
    s, co = np.sin(t), np.cos(t)
    _, _, c1 = _coefficients(t2)  # (t - sin t)/t^3
    c2 = np.where(
        small,
        1 / 24 - t2 / 720 + t2**2 / 40320 - t2**3 / 3628800,
        (t2_safe + 2 * co - 2) / (2 * t2_safe**2),
    )
    c3 = np.where(
        small,
        1 / 120 - t2 / 2520 + t2**2 / 120960 - t2**3 / 9979200,
        (2 * t - 3 * s + t * co) / (2 * t2_safe**2 * t),
    )
    WV, VW = W @ V, V @ W
    WVW = WV @ W
    WW = W @ W
    c1, c2, c3 = c1[..., None, None], c2[..., None, None], c3[..., None, None]
    return (
        0.5 * V
        + c1 * (WV + VW + WVW)
        + c2 * (WW @ V + V @ WW - 3 * WVW)
        + c3 * (WVW @ W + W @ WVW)
    )


def dexp(xi: ArrayLike) -> Array:
    """dexp_xi = sum_k ad_xi^k/(k+1)! (6x6), closed form [[J, Q], [0, J]] (eqs. 19, 22)."""
    xi = np.asarray(xi)
    xi = xi.astype(np.result_type(xi, np.float64))
    if _single_real(xi, (6,)) and np.linalg.norm(xi[3:]) >= PIN_JACOBIAN_MIN_ANGLE:
        return pin.Jexp6(-xi)  # Jexp6(x) = dexp_{-x}
    J = so3_dexp(xi[..., 3:])
    out = np.zeros(xi.shape[:-1] + (6, 6), dtype=J.dtype)
    out[..., :3, :3] = J
    out[..., 3:, 3:] = J
    out[..., :3, 3:] = _q_block(xi)
    return out


def dexp_inv(xi: ArrayLike) -> Array:
    """dexp_xi^{-1} = [[J^-1, -J^-1 Q J^-1], [0, J^-1]] (eq. 19)."""
    xi = np.asarray(xi, dtype=np.float64)
    angle = float(np.linalg.norm(xi[3:])) if xi.shape == (6,) else 0.0
    if _single_real(xi, (6,)) and PIN_JACOBIAN_MIN_ANGLE <= angle < PIN_LOG_MAX_ANGLE:
        return pin.Jlog6(pin.exp6(-xi))  # Jlog6(exp x) = dexp_{-x}^-1
    Jinv = so3_dexp_inv(xi[..., 3:])
    out = np.zeros(xi.shape[:-1] + (6, 6))
    out[..., :3, :3] = Jinv
    out[..., 3:, 3:] = Jinv
    out[..., :3, 3:] = -Jinv @ _q_block(xi) @ Jinv
    return out


def dexp_dot(xi: ArrayLike, xi_dot: ArrayLike) -> Array:
    """d/dt dexp_{xi(t)} for xi moving at xi_dot (eq. 22 uses dexp_dot(-lam, -lam_dot)).

    Complex-step differentiation of the closed-form `dexp`, which is analytic in xi: exact
    to round-off. A single element whose rotation exceeds PIN_DEXP_DOT_MIN_ANGLE takes a
    central difference of Pinocchio's Jexp6 instead (10x faster, error <= 1.3e-8).
    """
    xi = np.asarray(xi, dtype=np.float64)
    xi_dot = np.asarray(xi_dot, dtype=np.float64)
    if xi.shape == (6,) and np.linalg.norm(xi[3:]) >= PIN_DEXP_DOT_MIN_ANGLE:
        h = DEXP_DOT_STEP / max(1.0, float(np.linalg.norm(xi_dot)))
        plus = pin.Jexp6(-(xi + h * xi_dot))
        minus = pin.Jexp6(-(xi - h * xi_dot))
        return np.asarray((plus - minus) / (2 * h))
    return np.imag(dexp(xi + 1j * COMPLEX_STEP * xi_dot)) / COMPLEX_STEP


__all__ = ["Ad", "ad", "dexp", "dexp_dot", "dexp_inv", "exp", "hat", "inverse", "log", "vee"]
