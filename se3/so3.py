"""SO(3): hat, exp, log and the differential of exp (paper eqs. 1-2).

All functions accept a single element or a stack (..., 3) / (..., 3, 3), float64.
Closed forms switch to Taylor series below `SMALL_ANGLE` so that no branch ever
produces NaN, also for unused lanes of a stack.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

SMALL_ANGLE = 0.02  # [rad] below this, Taylor series to t^6 (truncation < 1e-20; avoids
# the cancellation of the closed forms, which loses ~eps/t^4 in the dexp coefficients)


def so3_hat(w: ArrayLike) -> Array:
    """Skew-symmetric matrix [w]x with [w]x v = w x v; (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w)
    out = np.zeros(w.shape[:-1] + (3, 3), dtype=np.result_type(w, np.float64))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def so3_vee(W: ArrayLike) -> Array:
    """Inverse of `so3_hat`: (..., 3, 3) -> (..., 3)."""
    W = np.asarray(W)
    return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)


def _theta2(w: NDArray) -> NDArray:
    # Not the Hermitian norm: keeps the functions analytic for complex-step derivatives.
    return np.sum(w * w, axis=-1)


def _coefficients(t2: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """a = sin t/t, b = (1 - cos t)/t^2, c = (t - sin t)/t^3 as functions of t^2.

    Real or complex t^2 (complex for complex-step differentiation); Taylor below
    SMALL_ANGLE, evaluated on a safe argument elsewhere so no lane makes NaN.
    """
    small = np.real(t2) < SMALL_ANGLE**2
    t2_safe = np.where(small, 1.0, t2)
    t = np.sqrt(t2_safe)
    s, co = np.sin(t), np.cos(t)
    a = np.where(small, 1 - t2 / 6 + t2**2 / 120 - t2**3 / 5040, s / t)
    b = np.where(small, 0.5 - t2 / 24 + t2**2 / 720 - t2**3 / 40320, (1 - co) / t2_safe)
    c = np.where(
        small, 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880, (t - s) / (t2_safe * t)
    )
    return a, b, c


def so3_exp(w: ArrayLike) -> Array:
    """Rodrigues: exp([w]x) = I + a [w]x + b [w]x^2 (eq. 1 inverse)."""
    w = np.asarray(w, dtype=np.result_type(np.asarray(w), np.float64))
    a, b, _ = _coefficients(_theta2(w))
    W = so3_hat(w)
    return np.eye(3) + a[..., None, None] * W + b[..., None, None] * (W @ W)


def matrix_to_quat(R: ArrayLike) -> Array:
    """Rotation matrix -> unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    batch = R.shape[:-2]
    M = R.reshape(-1, 3, 3)
    m00, m11, m22 = M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack([trace, m00, m11, m22], axis=-1)
    choice = np.argmax(candidates, axis=-1)
    largest = np.take_along_axis(candidates, choice[:, None], -1)[:, 0]
    # r = 2 * (the largest quaternion component) >= 1, so the divisions are safe.
    r = np.sqrt(np.maximum(1.0 + 2.0 * largest - trace, 1e-300))
    d21, d02, d10 = M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]
    s01, s02, s12 = M[:, 0, 1] + M[:, 1, 0], M[:, 0, 2] + M[:, 2, 0], M[:, 1, 2] + M[:, 2, 1]
    branches = np.stack(
        [
            np.stack([d21 / r, d02 / r, d10 / r, r], axis=-1),
            np.stack([r, s01 / r, s02 / r, d21 / r], axis=-1),
            np.stack([s01 / r, r, s12 / r, d02 / r], axis=-1),
            np.stack([s02 / r, s12 / r, r, d10 / r], axis=-1),
        ],
        axis=1,
    )
    q = 0.5 * branches[np.arange(len(choice)), choice]
    q = np.where(q[:, 3:4] < 0, -q, q)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(batch + (4,))


def quat_to_matrix(q: ArrayLike) -> Array:
    """Unit quaternion (x, y, z, w) -> rotation matrix (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def so3_log(R: ArrayLike) -> Array:
    """Principal logarithm, rotation angle in [0, pi] (eq. 1): R -> w (..., 3).

    Goes through the quaternion, which stays accurate near both 0 and pi.
    """
    q = matrix_to_quat(R)
    v, w = q[..., :3], q[..., 3]
    s = np.linalg.norm(v, axis=-1)
    theta = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), theta / np.where(small, 1.0, s))
    return v * scale[..., None]


def rotation_angle(R: ArrayLike) -> Array:
    """Rotation angle of R in [0, pi] [rad]."""
    return np.linalg.norm(so3_log(R), axis=-1)


def so3_dexp(w: ArrayLike) -> Array:
    """Left Jacobian of SO(3): dexp_w = I + b [w]x + c [w]x^2 (eq. 2: r = dexp_xi eta)."""
    w = np.asarray(w, dtype=np.result_type(np.asarray(w), np.float64))
    _, b, c = _coefficients(_theta2(w))
    W = so3_hat(w)
    return np.eye(3) + b[..., None, None] * W + c[..., None, None] * (W @ W)


def _dexp_inv_coefficient(t2: NDArray) -> NDArray:
    """e = 1/t^2 - cot(t/2)/(2t), the [w]x^2 coefficient of dexp_w^{-1}; smooth up to t=pi."""
    small = np.real(t2) < SMALL_ANGLE**2
    t2_safe = np.where(small, 1.0, t2)
    t = np.sqrt(t2_safe)
    half = t / 2
    e = 1.0 / t2_safe - np.cos(half) / (2.0 * t * np.sin(half))
    return np.where(small, 1 / 12 + t2 / 720 + t2**2 / 30240 + t2**3 / 1209600, e)


def so3_dexp_inv(w: ArrayLike) -> Array:
    """Inverse left Jacobian: dexp_w^{-1} = I - [w]x/2 + e [w]x^2 (eq. 2: eta = dexp_xi^{-1} r)."""
    w = np.asarray(w, dtype=np.result_type(np.asarray(w), np.float64))
    e = _dexp_inv_coefficient(_theta2(w))
    W = so3_hat(w)
    return np.eye(3) - 0.5 * W + e[..., None, None] * (W @ W)
