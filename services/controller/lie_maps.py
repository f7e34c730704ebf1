r"""Fast single-element forms of the two Lie-algebra maps of the Lie law (eqs. 19, 22).

    λ̇ = dexp_{−λ}⁻¹ V                                   (eq. 19)
    V̇ = dexp_{−λ} λ̈ + dexp_dot(−λ, −λ̇) λ̇                (eq. 22)

The same values as ``se3.dexp_inv(-lam) @ V`` and ``se3.dexp(-lam) @ lam_ddot +
se3.dexp_dot(-lam, -lam_dot) @ lam_dot`` up to float rounding (oracle test in
tests/controller/test_lie_maps.py), with se3's branches mirrored exactly: where se3 calls
Pinocchio's Jexp6/Jlog6 (rotation ≥ 0.05 rad; dexp_dot by central differences of Jexp6 at
≥ 0.1 rad) this calls the same Pinocchio functions the same way; below those angles se3
evaluates its closed forms with numpy on 6x6 matrices (a complex step for dexp_dot), about
70 µs per call in numpy overhead. Here those closed forms are applied matrix-free to the
one vector needed, in plain Python scalars: the blocks of dexp_x, x = (v, w), are

    J = I + b W + c W²,   Q = ½V + c₁(WV + VW + WVW) + c₂(W²V + VW² − 3WVW) + c₃(WVW² + W²VW)

(V = [v]×, W = [w]×, b, c, c₁ = c, c₂, c₃ of se3.group/se3.so3, the same Taylor series below
se3.so3.SMALL_ANGLE), so a product is a chain of cross products; dexp_x⁻¹ = [[J⁻¹, −J⁻¹QJ⁻¹],
[0, J⁻¹]], J⁻¹ = I − ½W + e W². dexp_dot is the complex step of the same analytic closed
form (as in se3): Im(dexp_{x + ihẋ} y)/h with h = 1e-30, exact to round-off.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np
import pinocchio as pin

from se3.group import (
    COMPLEX_STEP,
    DEXP_DOT_STEP,
    PIN_DEXP_DOT_MIN_ANGLE,
    PIN_JACOBIAN_MIN_ANGLE,
    PIN_LOG_MAX_ANGLE,
)
from se3.so3 import SMALL_ANGLE
from services.controller.records import Array

_SMALL2 = SMALL_ANGLE**2

def _coefficients(t2: Any) -> tuple[Any, Any, Any, Any]:
    """(b, c, c₂, c₃) of the dexp closed form as functions of t² = w·w (real or complex),
    the same expressions and Taylor branches as se3.so3._coefficients / se3.group._q_block."""
    if t2.real < _SMALL2:
        t4, t6 = t2 * t2, t2 * t2 * t2
        return (
            0.5 - t2 / 24 + t4 / 720 - t6 / 40320,
            1 / 6 - t2 / 120 + t4 / 5040 - t6 / 362880,
            1 / 24 - t2 / 720 + t4 / 40320 - t6 / 3628800,
            1 / 120 - t2 / 2520 + t4 / 120960 - t6 / 9979200,
        )
    m: Any = cmath if isinstance(t2, complex) else math
    t = m.sqrt(t2)
    s, co = m.sin(t), m.cos(t)
    t4 = t2 * t2
    return (
        (1 - co) / t2,
        (t - s) / (t2 * t),
        (t2 + 2 * co - 2) / (2 * t4),
        (2 * t - 3 * s + t * co) / (2 * t4 * t),
    )


def _dexp_inv_coefficient(t2: float) -> float:
    """e = 1/t² − cot(t/2)/(2t), as se3.so3._dexp_inv_coefficient (real)."""
    if t2 < _SMALL2:
        return 1 / 12 + t2 / 720 + t2 * t2 / 30240 + t2 * t2 * t2 / 1209600
    t = math.sqrt(t2)
    half = t / 2
    return 1.0 / t2 - math.cos(half) / (2.0 * t * math.sin(half))


# The products below are written out on scalars (no 3-vector objects, no calls): with
# A = v×y, B = v×(w×y), C = v×(w×(w×y)) the Q block's nine terms regroup as
#     Q y = ½A + c₁B + c₂C + w×(c₁A + (c₁ − 3c₂)B + c₃C) + w×(w×(c₂A + c₃B)),
# and J a + Q y shares the two outer cross products with J a = a + b w×a + c w×(w×a).


def _dexp_closed(x: list[Any], y: list[Any]) -> list[Any]:
    """dexp_x y by the closed form [[J, Q], [0, J]] (real or complex x, y)."""
    v0, v1, v2, w0, w1, w2 = x
    a0, a1, a2, y0, y1, y2 = y
    b, c, c2, c3 = _coefficients(w0 * w0 + w1 * w1 + w2 * w2)
    p0, p1, p2 = w1 * y2 - w2 * y1, w2 * y0 - w0 * y2, w0 * y1 - w1 * y0  # w×y
    r0, r1, r2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0  # w×(w×y)
    A0, A1, A2 = v1 * y2 - v2 * y1, v2 * y0 - v0 * y2, v0 * y1 - v1 * y0
    B0, B1, B2 = v1 * p2 - v2 * p1, v2 * p0 - v0 * p2, v0 * p1 - v1 * p0
    C0, C1, C2 = v1 * r2 - v2 * r1, v2 * r0 - v0 * r2, v0 * r1 - v1 * r0
    k = c - 3 * c2
    P0, P1, P2 = (b * a0 + c * A0 + k * B0 + c3 * C0, b * a1 + c * A1 + k * B1 + c3 * C1,
                  b * a2 + c * A2 + k * B2 + c3 * C2)
    S0, S1, S2 = c * a0 + c2 * A0 + c3 * B0, c * a1 + c2 * A1 + c3 * B1, c * a2 + c2 * A2 + c3 * B2
    X0, X1, X2 = w1 * P2 - w2 * P1, w2 * P0 - w0 * P2, w0 * P1 - w1 * P0  # w×P
    Z0, Z1, Z2 = w1 * S2 - w2 * S1, w2 * S0 - w0 * S2, w0 * S1 - w1 * S0  # w×S
    return [
        a0 + 0.5 * A0 + c * B0 + c2 * C0 + X0 + (w1 * Z2 - w2 * Z1),
        a1 + 0.5 * A1 + c * B1 + c2 * C1 + X1 + (w2 * Z0 - w0 * Z2),
        a2 + 0.5 * A2 + c * B2 + c2 * C2 + X2 + (w0 * Z1 - w1 * Z0),
        y0 + b * p0 + c * r0,
        y1 + b * p1 + c * r1,
        y2 + b * p2 + c * r2,
    ]


def _dexp_inv_closed(x: list[float], y: list[float]) -> list[float]:
    """dexp_x⁻¹ y = (J⁻¹(y_v − Q r), r), r = J⁻¹ y_ω, J⁻¹ = I − ½W + e W² (real)."""
    v0, v1, v2, w0, w1, w2 = x
    z0, z1, z2, y0, y1, y2 = y
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    _, c, c2, c3 = _coefficients(t2)
    e = _dexp_inv_coefficient(t2)
    p0, p1, p2 = w1 * y2 - w2 * y1, w2 * y0 - w0 * y2, w0 * y1 - w1 * y0
    s0, s1, s2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
    r0, r1, r2 = y0 - 0.5 * p0 + e * s0, y1 - 0.5 * p1 + e * s1, y2 - 0.5 * p2 + e * s2
    # Q r
    p0, p1, p2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
    s0, s1, s2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
    A0, A1, A2 = v1 * r2 - v2 * r1, v2 * r0 - v0 * r2, v0 * r1 - v1 * r0
    B0, B1, B2 = v1 * p2 - v2 * p1, v2 * p0 - v0 * p2, v0 * p1 - v1 * p0
    C0, C1, C2 = v1 * s2 - v2 * s1, v2 * s0 - v0 * s2, v0 * s1 - v1 * s0
    k = c - 3 * c2
    P0, P1, P2 = c * A0 + k * B0 + c3 * C0, c * A1 + k * B1 + c3 * C1, c * A2 + k * B2 + c3 * C2
    S0, S1, S2 = c2 * A0 + c3 * B0, c2 * A1 + c3 * B1, c2 * A2 + c3 * B2
    X0, X1, X2 = w1 * P2 - w2 * P1, w2 * P0 - w0 * P2, w0 * P1 - w1 * P0
    Z0, Z1, Z2 = w1 * S2 - w2 * S1, w2 * S0 - w0 * S2, w0 * S1 - w1 * S0
    z0 -= 0.5 * A0 + c * B0 + c2 * C0 + X0 + (w1 * Z2 - w2 * Z1)
    z1 -= 0.5 * A1 + c * B1 + c2 * C1 + X1 + (w2 * Z0 - w0 * Z2)
    z2 -= 0.5 * A2 + c * B2 + c2 * C2 + X2 + (w0 * Z1 - w1 * Z0)
    # J⁻¹ z
    p0, p1, p2 = w1 * z2 - w2 * z1, w2 * z0 - w0 * z2, w0 * z1 - w1 * z0
    s0, s1, s2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
    return [z0 - 0.5 * p0 + e * s0, z1 - 0.5 * p1 + e * s1, z2 - 0.5 * p2 + e * s2, r0, r1, r2]


def _angle(lam: Array) -> float:
    """|ω| of λ (se3 uses np.linalg.norm; equal to rounding, a branch may flip only at a
    threshold exactly, where both branches agree to rounding)."""
    _, _, _, w0, w1, w2 = lam.tolist()
    return math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)


def dexp_apply(x: Array, y: Array) -> Array:
    """dexp_x y (eqs. 19, 22); = se3.dexp(x) @ y up to rounding (Pinocchio's Jexp6 at
    rotations ≥ 0.05 rad as se3, the closed form below)."""
    if _angle(x) >= PIN_JACOBIAN_MIN_ANGLE:
        return pin.Jexp6(-x).dot(y)  # Jexp6(−x) = dexp_x, as se3.dexp
    return np.array(_dexp_closed(x.tolist(), y.tolist()))


def lambda_rate(lam: Array, V: Array) -> Array:
    """λ̇ = dexp_{−λ}⁻¹ V (eq. 19); = se3.dexp_inv(-lam) @ V up to rounding."""
    angle = _angle(lam)
    if PIN_JACOBIAN_MIN_ANGLE <= angle < PIN_LOG_MAX_ANGLE:
        return pin.Jlog6(pin.exp6(lam)).dot(V)  # as se3.dexp_inv
    x = [-a for a in lam.tolist()]
    return np.array(_dexp_inv_closed(x, V.tolist()))


def body_acceleration(lam: Array, lam_dot: Array, lam_ddot: Array) -> Array:
    """V̇ = dexp_{−λ} λ̈ + dexp_dot(−λ, −λ̇) λ̇ (eq. 22); = the se3 expression up to rounding."""
    angle = _angle(lam)
    if angle >= PIN_DEXP_DOT_MIN_ANGLE:  # se3: Pinocchio for both (angle > 0.05 too)
        h = DEXP_DOT_STEP / max(1.0, float(np.linalg.norm(lam_dot)))
        plus = pin.Jexp6(lam + h * lam_dot)
        minus = pin.Jexp6(lam - h * lam_dot)
        return np.asarray(pin.Jexp6(lam).dot(lam_ddot) + ((plus - minus) / (2 * h)).dot(lam_dot))
    x, xd = lam.tolist(), lam_dot.tolist()
    hs = COMPLEX_STEP
    if angle >= PIN_JACOBIAN_MIN_ANGLE:  # se3: dexp by Pinocchio, dexp_dot by complex step
        xc = [complex(-a, -hs * b) for a, b in zip(x, xd, strict=True)]
        dot = _dexp_closed(xc, xd)
        first = pin.Jexp6(lam).dot(lam_ddot)
        return np.asarray(first + np.array([z.imag for z in dot]) / hs)
    # both closed forms: one complex evaluation of t -> dexp_{−λ − tλ̇}(λ̇ + tλ̈) at t = ih,
    # whose imaginary part / h is dexp_dot(−λ, −λ̇) λ̇ + dexp_{−λ} λ̈ (exact to round-off)
    xc = [complex(-a, -hs * b) for a, b in zip(x, xd, strict=True)]
    yc = [complex(a, hs * b) for a, b in zip(xd, lam_ddot.tolist(), strict=True)]
    out = _dexp_closed(xc, yc)
    return np.array([z.imag for z in out]) / hs
