"""Damped least-squares inverse with manipulability-dependent damping (the J⁻¹ of eq. 23).

    J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹,   μ² = μ_max² (1 − (w/w₀)²) for w < w₀, else 0,
    w = |det J|  (Yoshikawa's manipulability for a square Jacobian)

Above w₀ this is the exact inverse; below it the damping grows smoothly to μ_max² at the
singularity, so q̈ = J⁺ V̇ stays bounded (|J⁺| ≤ 1/(2μ)) instead of the operator meeting a
surprise stop. With the tcp LOCAL Jacobian of the Indy7 model: w = 0.072 at HOME, median
0.017 over uniformly random joint configurations; w = 0 at the wrist (q5 = 0) and elbow
(q3 = 0) singularities.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from services.controller.records import Array

_gesv = lapack.dgesv

DEFAULT_W0 = 0.005  # manipulability below which damping starts
DEFAULT_MU_MAX = 0.1  # damping at the singularity [same units as J's singular values]


class DampedInverse(NamedTuple):
    """Result of :func:`damped_solve`."""

    x: Array  # (6,) J⁺ b
    manipulability: float  # w = |det J|
    damped: bool  # True when μ > 0
    null_projector: Array | None  # (6, 6) I − J⁺J when damped (None when exact)


def damped_solve(
    J: Array, b: Array, w0: float = DEFAULT_W0, mu_max: float = DEFAULT_MU_MAX
) -> DampedInverse:
    """x = J⁺ b with the damping above (exact J⁻¹ b when w ≥ w₀).

    One LAPACK ``gesv`` gives both the LU factors (|det J| = |Π diag U|) and J⁻¹ b: one
    factorisation instead of numpy's two (det, solve) and ~1 µs instead of ~6.6 µs.
    """
    lu, _, x, info = _gesv(J, b)
    # info > 0: U has an exact zero pivot, so w = 0 (damped branch, x unused)
    w = abs(math.prod(lu.diagonal().tolist())) if info >= 0 else float("nan")
    if w >= w0:
        return DampedInverse(np.asarray(x, dtype=np.float64), w, False, None)
    mu2 = mu_max**2 * (1.0 - (w / w0) ** 2)
    n = J.shape[0]
    # J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹ = ((J Jᵀ + μ² I)⁻¹ J)ᵀ: a solve, no explicit inverse
    J_pinv = np.linalg.solve(J @ J.T + mu2 * np.eye(n), J).T
    return DampedInverse(J_pinv @ b, w, True, np.eye(n) - J_pinv @ J)
