"""Screw parameters of a fitted line and their uncertainty (paper eqs. 10-11).

S = xi/|xi|, q = xi x eta / |xi|^2 (eq. 10), h = xi.eta / |xi|^2 (the standard pitch
[m/rad]; the paper's eq. 12 divides once more by |eta|, which is not a pitch), r = |q|;
prismatic: S = eta/|eta| (eq. 11). Base frame: the line's reference pose T0 exp(lam_bar_perp)
maps them (se3.screw_to_base). `screw_stack` evaluates all of this on stacks of
(l, lam_bar) so that the covariance of (l, lam_bar) from the fit is propagated by one
vectorised forward difference (delta method).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import stats

import se3
from services.identifier.estimate import ScrewParameters, Uncertainty
from services.identifier.fit import LineFit

Array = NDArray[np.float64]

RELATIVE_STEP = 1e-6  # central-difference step, relative to each parameter's natural scale


class ScrewStack(NamedTuple):
    """Screw parameters for a stack of (l, lam_bar); base frame except `radius`/`pitch`."""

    axis: Array  # (m, 3) base frame
    point: Array  # (m, 3) base frame (nan when prismatic)
    pitch: Array  # (m,) [m/rad] (nan when prismatic)
    radius: Array  # (m,) [m] (nan when prismatic)


def screw_stack(params: Array, T_ref: Array, rho: float, prismatic: bool) -> ScrewStack:
    """Screw parameters of params (m, 12) = (l, lam_bar) rows, lines anchored at T_ref."""
    l, lam_bar = params[:, :6], params[:, 6:]
    w = se3.metric(rho)
    lw = l * w
    along = np.sum(lw * lam_bar, axis=1) / np.sum(lw * l, axis=1)
    perp = lam_bar - along[:, None] * l  # (I - P) lam_bar
    T = T_ref @ se3.exp(perp)
    R, p = T[:, :3, :3], T[:, :3, 3]
    eta, xi = l[:, :3], l[:, 3:]
    nan = np.full(len(params), np.nan)
    if prismatic:
        S = eta / np.linalg.norm(eta, axis=1, keepdims=True)
        axis_b = np.einsum("mij,mj->mi", R, S)
        return ScrewStack(axis_b, np.full((len(params), 3), np.nan), nan, nan)
    n2 = np.sum(xi * xi, axis=1)
    S = xi / np.sqrt(n2)[:, None]
    q = np.cross(xi, eta) / n2[:, None]
    h = np.sum(xi * eta, axis=1) / n2
    axis = np.einsum("mij,mj->mi", R, S)
    point = p + np.einsum("mij,mj->mi", R, q)
    return ScrewStack(axis, point, h, np.linalg.norm(q, axis=1))


@lru_cache(maxsize=8)
def _norm_quantile_table(confidence: float) -> tuple[Array, Array]:
    nu = np.linspace(1.0, 2.0, 101)
    return nu, np.asarray(stats.chi2.ppf(confidence, nu), dtype=np.float64)


@lru_cache(maxsize=8)
def normal_quantile(confidence: float) -> float:
    """Two-sided z for `confidence` (1.96 at 0.95)."""
    return float(stats.norm.ppf(0.5 * (1.0 + confidence)))


@lru_cache(maxsize=8)
def chi2_critical(significance: float, dof: int) -> float:
    return float(stats.chi2.ppf(1.0 - significance, dof))


@lru_cache(maxsize=256)
def t_quantile(confidence: float, dof: int) -> float:
    """Two-sided Student t quantile for `confidence` with `dof` degrees of freedom (the
    covariance is estimated from dof + 1 blocks); the normal quantile for dof >= 10^6."""
    if dof >= 1_000_000:
        return normal_quantile(confidence)
    return float(stats.t.ppf(0.5 * (1.0 + confidence), max(dof, 1)))


@lru_cache(maxsize=256)
def hotelling_critical(significance: float, dim: int, dof: int) -> float:
    """Critical value of Hotelling's T^2 = x^T S^-1 x for `dim` components, S estimated with
    `dof` degrees of freedom: dof dim / (dof - dim + 1) F(dim, dof - dim + 1); chi^2_dim as
    dof -> inf. Needs dof >= dim (otherwise inf: no test possible)."""
    if dof < dim:
        return float("inf")
    if dof >= 1_000_000:
        return chi2_critical(significance, dim)
    d2 = dof - dim + 1
    return float(dof * dim / d2 * stats.f.ppf(1.0 - significance, dim, d2))


def angle_quantile(cov2: Array, confidence: float) -> float:
    """Quantile of |x| for x ~ N(0, cov2) in 2-D (Welch-Satterthwaite chi^2 match) [same unit]."""
    ev = np.clip(np.linalg.eigvalsh(cov2), 0.0, None)
    top = float(ev.max())
    if top <= 0.0:
        return 0.0
    e = ev / top  # scaled to max 1: the sums below neither underflow to 0 nor overflow
    total, sq = float(e.sum()), float(np.sum(e**2))
    c, nu = top * sq / total, total**2 / sq
    table_nu, table_q = _norm_quantile_table(confidence)
    return float(np.sqrt(c * np.interp(nu, table_nu, table_q)))


def _tangent_basis(axis: Array) -> Array:
    """(3, 2) orthonormal basis of the plane normal to a unit axis."""
    x, y, z = (float(c) for c in axis)
    # axis x e_x or axis x e_y, written out (np.cross costs ~15 us on single vectors)
    e1 = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])
    e1 /= np.sqrt(e1 @ e1)
    e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])
    return np.stack([e1, e2], axis=1)


class ScrewResult(NamedTuple):
    body: ScrewParameters
    base: ScrewParameters
    uncertainty: Uncertainty
    pitch: float | None  # fitted pitch [m/rad]
    pitch_sigma: float | None


def screw_with_uncertainty(
    fit: LineFit, T_ref: Array, prismatic: bool, confidence: float
) -> ScrewResult:
    """Screw parameters (body and base frame) and their `confidence` intervals (delta method)."""
    theta = np.concatenate([fit.line, fit.lambda_bar])
    step = RELATIVE_STEP * np.tile(np.concatenate([np.full(3, fit.rho), np.ones(3)]), 2)
    stacked = np.concatenate([theta[None], theta + np.diag(step)], axis=0)  # (13, 12)
    out = screw_stack(stacked, T_ref, fit.rho, prismatic)
    # Student t with the block covariance's degrees of freedom (fit.py): wider than the
    # normal quantile when the residuals are correlated and few blocks are independent.
    z = t_quantile(confidence, fit.dof)
    inflate = z / normal_quantile(confidence)

    def jac(values: Array) -> Array:
        """Forward differences (error ~ step / scale = 1e-6 relative: ample for a sigma)."""
        return ((values[1:13] - values[0]) / step[:, None]).T

    axis = out.axis[0]
    J_axis = _tangent_basis(axis).T @ jac(out.axis)  # (2, 12)
    axis_deg = inflate * float(
        np.rad2deg(angle_quantile(J_axis @ fit.cov @ J_axis.T, confidence))
    )
    if prismatic:
        eta = fit.line[:3] / np.linalg.norm(fit.line[:3])
        body = ScrewParameters(eta, None, None, None)
        base = ScrewParameters(axis, None, None, None)
        return ScrewResult(body, base, Uncertainty(confidence, axis_deg, None, None, None, None),
                           None, None)
    J_r = jac(out.radius[:, None])
    J_h = jac(out.pitch[:, None])
    sigma_r = float(np.sqrt(max((J_r @ fit.cov @ J_r.T).item(), 0.0)))
    sigma_h = float(np.sqrt(max((J_h @ fit.cov @ J_h.T).item(), 0.0)))
    body_screw = se3.screw_from_line(fit.line, rotation_tolerance=0.0)
    assert body_screw.point is not None and body_screw.pitch is not None
    pitch = float(out.pitch[0])
    body = ScrewParameters(body_screw.axis, body_screw.point, pitch, float(out.radius[0]))
    base = ScrewParameters(axis, out.point[0], pitch, float(out.radius[0]))
    unc = Uncertainty(confidence, axis_deg, z * sigma_r, z * sigma_h, sigma_r, sigma_h)
    return ScrewResult(body, base, unc, pitch, sigma_h)
