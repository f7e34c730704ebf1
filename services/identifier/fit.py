"""Weighted line fit in se(3) (paper eqs. 8, 9, 13) with its sampling covariance.

Coordinates are rho-scaled, lam_w = (eta/rho, xi) (docs/architecture.md, "Metric"), so the SVD
and the MED mix metres and radians at the stated length scale rho. The first right
singular vector is mapped back, l = (rho v_eta, v_xi), which is unit in the metric
W = diag(1/rho^2 x3, 1 x3), and oriented along the demonstrated motion: towards the
sample farthest (along the line) from the first one. For a monotone demonstration this
is the l^T W (lam_last - lam_bar) > 0; it stays stable when the operator
returns towards the start.

Covariance: the infinitesimal delete-block jackknife of the weighted eigenvector problem.
Perturbing sample i's weight changes the weighted scatter C by w_i (z_i z_i^T - C), hence v_1
by  IF_i = sum_{k>1} v_k w_i (z_i.v_k)(z_i.v_1) / (mu_1 - mu_k),  and the mean by
w_i (lam_i - lam_bar). The samples are cut into G contiguous blocks (in time order) and
Cov = G/(G-1) sum_b S_b S_b^T with S_b = sum_{i in b} IF_i (sum_b S_b = 0 exactly): the
cluster-robust sandwich with blocks as clusters, i.e. the linearised delete-one-block
jackknife. Residuals correlated within a block (grasp compliance, controller dynamics, an
operator's slow wobble) are accounted for; with G = n it is the delete-one sandwich.
The block length is L = block_factor * tau, tau the integrated autocorrelation time of the
residuals (Sokal's automatic window), so white residuals keep (almost) one sample per block
and all the power; at most n // min_blocks. Inference with a block covariance estimated from
G blocks uses Student t / Hotelling T^2 with G - 1 degrees of freedom (`LineFit.dof`;
Bester, Conley & Hansen 2011, J. Econometrics 165: fixed G contiguous groups).
Limit: a systematic error that grows with the motion itself (e.g. a tool tilt proportional
to the door angle) is indistinguishable from the model's parameters and no resampling of
the residuals can see it.

Noise level: from second differences of the (time-ordered) samples, which cancel any
motion that is locally linear in time: E[d2 d2^T] = 6 Sigma for white noise Sigma. The
variance along each singular direction divided by the noise variance along it (F_k) tells
motion from noise (F_1) and a second degree of freedom from noise (F_2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_TINY = 1e-300
BLOCK_FACTOR = 3.0  # block length in units of the residuals' integrated autocorrelation time
MIN_BLOCKS = 10  # fewest blocks (G - 1 = 9 dof: t_9(1 - 5e-4) = 4.78)
SOKAL_WINDOW = 5.0  # autocorrelation summed up to the smallest lag M >= SOKAL_WINDOW * tau(M)


@dataclass(frozen=True)
class LineFit:
    """Result of one weighted SVD line fit (all lam in the reference frame's body frame)."""

    lambda_bar: Array  # (6,) weighted mean (eq. 9), (eta [m], xi [rad])
    line: Array  # (6,) direction l = (eta, xi), |l|_W = 1, oriented along the motion (eq. 8)
    rho: float  # [m] length scale of W
    singular_values: Array  # (6,) of the weighted, rho-scaled data matrix Z (eq. 8), Sum w = 1
    med: float  # weighted mean distance of lam_i from the line, in the W metric (eq. 13)
    alpha: Array  # (n,) coordinates l^T W (lam_i - lam_bar) of the samples along the line
    cov: Array  # (12, 12) covariance of (l, lam_bar), unscaled coordinates
    noise_cov: Array  # (6, 6) per-sample noise covariance, rho-scaled coordinates
    f_ratios: Array  # (6,) variance along v_k / noise variance along v_k
    basis: Array  # (6, 6) rows v_k: right singular vectors, rho-scaled coordinates
    correlation_time: float  # [samples] integrated autocorrelation time of the residuals
    blocks: int  # G: contiguous blocks of the delete-block jackknife
    dof: int  # G - 1: degrees of freedom of `cov` (Student t / Hotelling T^2)

    @property
    def singular_value_ratio(self) -> float:
        """sigma_2 / sigma_1 (0 for a perfect line; ~1 without a dominant direction)."""
        return float(self.singular_values[1] / max(self.singular_values[0], _TINY))

    @property
    def direction_sigma(self) -> float:
        """Standard error of the line direction [rad in the W metric]: sqrt(tr Cov(v_1))."""
        scale = np.concatenate([np.full(3, 1.0 / self.rho), np.ones(3)])
        cov_v = self.cov[:6, :6] * np.outer(scale, scale)
        return float(np.sqrt(max(np.trace(cov_v), 0.0)))


def _second_difference_noise(zc: Array, w: Array) -> Array:
    """Per-sample noise covariance from second differences, E[d2 d2^T] = 6 Sigma."""
    if len(zc) < 3:
        return np.zeros((6, 6))
    d2 = zc[2:] - 2.0 * zc[1:-1] + zc[:-2]
    wt = np.minimum(np.minimum(w[2:], w[1:-1]), w[:-2])
    return (d2 * wt[:, None]).T @ d2 / (6.0 * max(float(wt.sum()), _TINY))


def correlation_time(residual: Array) -> float:
    """Integrated autocorrelation time [samples] of a time-ordered (n, d) residual series.

    tau = 1 + 2 sum_{j=1..M} r_j, r_j = sum_i x_i.x_{i+j} / sum_i x_i.x_i, summed up to the
    smallest M >= SOKAL_WINDOW tau(M) (Sokal's automatic window); 1 for white residuals.
    """
    x = np.asarray(residual, dtype=np.float64)
    n = len(x)
    if n < 4:
        return 1.0
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spec = np.fft.rfft(x, size, axis=0)
    acov = np.fft.irfft(np.sum(np.abs(spec) ** 2, axis=1), size)[:n]
    if not acov[0] > _TINY:
        return 1.0
    tau = 1.0 + 2.0 * np.cumsum(acov[1 : n // 2] / acov[0])
    lags = np.arange(1, len(tau) + 1)
    ok = lags >= SOKAL_WINDOW * tau
    t = float(tau[int(np.argmax(ok))]) if np.any(ok) else float(tau[-1])
    return max(t, 1.0)


def block_count(n: int, tau: float, block_factor: float, min_blocks: int) -> int:
    """G = n // L with L = ceil(block_factor tau) samples, but at least min(min_blocks, n)."""
    length = max(1, int(np.ceil(block_factor * tau)))
    return int(min(n, max(min_blocks, n // length)))


def block_covariance(influence: Array, blocks: int) -> Array:
    """G/(G-1) sum_b S_b S_b^T over G contiguous blocks, S_b = sum of the rows of block b."""
    n = len(influence)
    g = min(max(blocks, 2), n)
    edges = np.round(np.linspace(0, n, g + 1)).astype(np.int64)[:-1]
    sums = np.add.reduceat(influence, edges, axis=0)
    return np.asarray(g / (g - 1.0) * sums.T @ sums, dtype=np.float64)


def line_pitch(lambdas: Array, weights: Array, rho: float) -> float:
    """Pitch h = xi.eta/|xi|^2 [m/rad] of the weighted line fit (eqs. 8-9) alone (no covariance).

    For the pitch the grasp-compliance correction removes (classify.py); nan if no rotation.
    """
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    scale = np.concatenate([np.full(3, 1.0 / rho), np.ones(3)])
    zc = (lambdas - w @ lambdas) * scale
    _, v = np.linalg.eigh((zc * w[:, None]).T @ zc)
    line = v[:, -1] / scale
    n2 = float(line[3:] @ line[3:])
    return float(line[3:] @ line[:3] / n2) if n2 > _TINY else float("nan")


def fit_line(
    lambdas: Array,
    weights: Array,
    rho: float,
    block_factor: float = BLOCK_FACTOR,
    min_blocks: int = MIN_BLOCKS,
    with_covariance: bool = True,
) -> LineFit:
    """Weighted mean (eq. 9), weighted SVD (eq. 8) and MED (eq. 13) of lam (n, 6).

    `weights` (n,) are eq. 7's (normalised here to sum 1). The samples must be in time
    order (for the noise estimate and the orientation of l).
    MED is the weighted mean distance sum w_i d_i / sum w_i; the paper's eq. 13 has an
    extra factor 1/N (its weights already sum to 1), which we drop so that MED is a distance.
    Covariance: delete-block jackknife, block length block_factor x the residuals'
    autocorrelation time, at least min_blocks blocks (module docstring).
    with_covariance=False skips the covariance and the noise estimate (cov, noise_cov and
    f_ratios are zero, blocks = dof = 0): for fits whose line and mean are all that is used
    (the refinement fit that moves T0 onto the path).
    """
    lam = np.asarray(lambdas, dtype=np.float64)
    n = len(lam)
    if lam.shape != (n, 6) or n < 3:
        raise ValueError(f"need at least 3 samples of shape (n, 6), got {lam.shape}")
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    scale = np.concatenate([np.full(3, 1.0 / rho), np.ones(3)])
    lambda_bar = w @ lam
    zc = (lam - lambda_bar) * scale
    # Right singular vectors of Z = sqrt(w) zc (eq. 8) = eigenvectors of Z^T Z (6x6): same
    # result, ~10x cheaper than the SVD of an (n, 6) matrix for n = 10,000.
    mu_asc, v_asc = np.linalg.eigh((zc * w[:, None]).T @ zc)
    s = np.sqrt(np.clip(mu_asc[::-1], 0.0, None))
    vt = np.ascontiguousarray(v_asc[:, ::-1].T)
    proj = zc @ vt.T  # (n, 6) coordinates along each v_k
    a = proj[:, 0]
    far = int(np.argmax(np.abs(a - a[0])))
    if a[far] < a[0]:
        vt[0] = -vt[0]
        proj[:, 0] = -proj[:, 0]
        a = proj[:, 0]
    v1 = vt[0]
    line = v1 / scale
    residual = zc - np.outer(a, v1)
    med = float(w @ np.linalg.norm(residual, axis=1))

    mu = s**2
    if not with_covariance:
        zero6 = np.zeros(6)
        return LineFit(lambda_bar, line, rho, s, med, a, np.zeros((12, 12)), np.zeros((6, 6)),
                       zero6, vt, 1.0, 0, 0)
    gap = np.maximum(mu[0] - mu[1:], _TINY)
    # IF of v_1 (scaled coords) and of lam_bar (unscaled), one row per sample.
    coef = (w * a)[:, None] * proj[:, 1:] / gap  # (n, 5)
    if_v = coef @ vt[1:]  # (n, 6)
    if_l = if_v / scale
    if_bar = w[:, None] * (lam - lambda_bar)
    influence = np.concatenate([if_l, if_bar], axis=1)
    tau = correlation_time(residual)
    g = block_count(n, tau, block_factor, min_blocks)
    cov = block_covariance(influence, g)

    noise = _second_difference_noise(zc, w)
    noise_along = np.einsum("ki,ij,kj->k", vt, noise, vt)
    f = mu / np.maximum(noise_along, _TINY)
    return LineFit(lambda_bar, line, rho, s, med, a, cov, noise, f, vt, tau, g, g - 1)
