"""Measurement noise estimated from the demonstration itself, and outlier rejection.

Noise (`estimate_noise`): second differences of the time-ordered samples cancel any motion
that is locally linear in time; for white noise of sigma per axis, d2 = x_{i+1} - 2 x_i +
x_{i-1} has E|d2|^2 = 6 * 3 sigma^2. Orientation: the same on the body-frame increments
log(R_i^T R_{i+1}) (their first difference is a second difference of the rotation). The level
is taken robustly, sigma^2 = median |d2|^2 / (6 * median(chi2_3)), so single-frame flips and
jumps (which spoil 3 neighbouring second differences each) do not inflate it, and anisotropic
noise counts by its mean per-axis variance. Limits: noise that is low-pass filtered by the
tracker (time-correlated) is under-estimated; a jerky motion sampled slowly is over-estimated.

Metric: rho = sigma_position / sigma_orientation (clipped to [RHO_MIN, RHO_MAX]) makes the
rho-scaled coordinates (eta/rho, xi) of equal noise per axis, so that the SVD (a total least
squares fit) weights the noisier part of the pose less. The estimate carries this rho, and the
reshaper projects with the same one.

Outliers (`reject_outliers`): a trimmed M-estimator (hard redescending weights) around the
se(3) line fit: fit, take each sample's distance from the line in the rho-scaled metric,
scale them robustly (median distance^2 / median(chi2_6)), drop the samples beyond the
chi2_6(1 - OUTLIER_LEVEL) quantile of that scale that come in runs of at most MAX_RUN
consecutive samples (a longer run is a systematic excursion, kept), re-fit, until the set no
longer changes (at most OUTLIER_ITERATIONS). It works on top of the wrench weights (or
uniform ones). The robust scale adapts to systematic error: only samples far beyond the
typical residual go.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

import se3

Array = NDArray[np.float64]

RHO_MIN = 0.01  # [m] noise-matched metric length scale, lower clip
RHO_MAX = 1.0  # [m] upper clip
OUTLIER_LEVEL = 1e-4  # per-sample false rejection rate of a clean Gaussian sample
OUTLIER_ITERATIONS = 5
MAX_RUN = 3  # only runs of at most this many consecutive samples are flips or jumps
MAX_REJECTED_FRACTION = 0.3  # never drop more than this share of the samples
_MEDIAN_CHI2_3 = float(stats.chi2.ppf(0.5, 3))
_MEDIAN_CHI2_6 = float(stats.chi2.ppf(0.5, 6))
_CUT_CHI2_6 = float(stats.chi2.ppf(1.0 - OUTLIER_LEVEL, 6))


@dataclass(frozen=True)
class PoseNoise:
    """Per-axis standard deviations of the measurement noise of one demonstration."""

    position: float  # [m]
    orientation: float | None  # [rad]; None for position-only data

    @property
    def rho(self) -> float | None:
        """Noise-matched metric length scale sigma_p / sigma_r [m], clipped; None if unknown."""
        if self.orientation is None or not self.orientation > 0 or not self.position > 0:
            return None
        return float(np.clip(self.position / self.orientation, RHO_MIN, RHO_MAX))


def _robust_sigma(d2: Array) -> float:
    """Per-axis sigma from (m, 3) second differences: median |d2|^2 / (6 median chi2_3)."""
    if len(d2) == 0:
        return 0.0
    return float(np.sqrt(np.median(np.sum(d2 * d2, axis=1)) / (6.0 * _MEDIAN_CHI2_3)))


def estimate_noise(poses: Array, has_orientation: bool = True) -> PoseNoise:
    """Position and orientation noise of time-ordered poses (n, 4, 4) (module docstring)."""
    P = np.asarray(poses, dtype=np.float64)
    p = P[:, :3, 3]
    sigma_p = _robust_sigma(p[2:] - 2.0 * p[1:-1] + p[:-2]) if len(p) >= 3 else 0.0
    if not has_orientation:
        return PoseNoise(sigma_p, None)
    R = P[:, :3, :3]
    if len(R) < 3:
        return PoseNoise(sigma_p, 0.0)
    inc = se3.so3_log(np.einsum("nji,njk->nik", R[:-1], R[1:]))
    return PoseNoise(sigma_p, _robust_sigma(inc[1:] - inc[:-1]))


def line_distances2(lam: Array, line: Array, lambda_bar: Array, rho: float) -> Array:
    """Squared distance of each lam_i from the line lambda_bar + alpha l, rho-scaled metric."""
    scale = np.concatenate([np.full(3, 1.0 / rho), np.ones(3)])
    z = (lam - lambda_bar) * scale
    v = line * scale
    v = v / np.linalg.norm(v)
    r = z - np.outer(z @ v, v)
    return np.asarray(np.sum(r * r, axis=1), dtype=np.float64)


def outlier_mask(d2: Array) -> NDArray[np.bool_]:
    """True for samples whose squared distance is beyond the robust chi2_6 cut."""
    scale = float(np.median(d2)) / _MEDIAN_CHI2_6
    if not scale > 0:
        return np.zeros(len(d2), dtype=bool)
    out = _short_runs(d2 > scale * _CUT_CHI2_6, MAX_RUN)
    cap = int(MAX_REJECTED_FRACTION * len(d2))
    if int(out.sum()) > cap:  # keep the cap's worth of the farthest only
        order = np.argsort(d2)[::-1]
        out = np.zeros(len(d2), dtype=bool)
        out[order[:cap]] = True
    return out


def _short_runs(mask: NDArray[np.bool_], max_run: int) -> NDArray[np.bool_]:
    """`mask` with its runs of more than `max_run` consecutive True set False: a longer run
    off the line is a systematic excursion of the motion, not a single-frame flip or jump."""
    out = mask.copy()
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start > max_run:
            out[start:stop] = False
    return out
