"""The constraint path: a line in se(3) anchored at T0 (paper eqs. 13-16).

This is the one path function of the project. The path is

    { T0 exp(lam_perp + alpha l) : alpha in R },   lam_perp = (I - P) lam_bar,

with l and lam_bar in T0's body frame. Projections use the metric
W = diag(1/rho^2, 1/rho^2, 1/rho^2, 1, 1, 1): lam_w = (eta/rho, xi), so that metres and
radians mix at a stated length scale rho. `line` is stored normalised to |l|_W = 1 and
oriented by the owner (the identifier orients it along the demonstrated motion); alpha is
then a rho-scaled length along the path in se(3).

Closest-point searches are bracketed near a guess: a helix of small pitch has one local
minimum per turn, and a door's path passes near itself beyond 180 degrees of rotation.
The principal branch of log limits every lambda to |rotation| <= pi: owners that turn
further re-anchor T0 along the line (`reanchored`) before the rotation nears pi.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from se3.group import exp, inverse, log

Array = NDArray[np.float64]

DEFAULT_RHO = 0.1  # [m] length scale of the se(3) metric
CLOSEST_POINT_GRID = 17  # samples over the bracket before Newton refinement
CLOSEST_POINT_NEWTON_STEPS = 6
CLOSEST_POINT_TOLERANCE = 1e-10  # [alpha units] Newton stops below this step


def metric(rho: float) -> Array:
    """Diagonal of W = diag(1/rho^2 x3, 1 x3) [1/m^2, 1/rad^2]."""
    return np.array([1 / rho**2] * 3 + [1.0] * 3)


@dataclass(frozen=True)
class ConstraintLine:
    """A 1-DoF constraint as a line in se(3) (paper Section III-B/C)."""

    T0: Array  # (4, 4) start pose in the base frame
    line: Array  # (6,) direction l = (eta, xi) in T0's body frame
    lambda_bar: Array  # (6,) a point of the line, T0 body frame (eq. 9)
    rho: float = DEFAULT_RHO  # [m]
    _w: Array = field(init=False, repr=False, compare=False)
    _lambda_perp: Array = field(init=False, repr=False, compare=False)
    _T0_inv: Array = field(init=False, repr=False, compare=False)  # inverse(T0), once

    def __post_init__(self) -> None:
        T0 = np.array(self.T0, dtype=np.float64)
        line = np.array(self.line, dtype=np.float64).reshape(6)
        lambda_bar = np.array(self.lambda_bar, dtype=np.float64).reshape(6)
        if T0.shape != (4, 4) or not np.all(np.isfinite(T0)):
            raise ValueError(f"T0 must be a finite 4x4 transform, got shape {T0.shape}")
        if not (np.all(np.isfinite(line)) and np.all(np.isfinite(lambda_bar))):
            raise ValueError("line and lambda_bar must be finite")
        if not self.rho > 0:
            raise ValueError(f"rho must be positive, got {self.rho}")
        w = metric(self.rho)
        norm_w = float(np.sqrt(line @ (w * line)))
        if norm_w < 1e-12:
            raise ValueError("line direction is zero")
        object.__setattr__(self, "T0", T0)
        object.__setattr__(self, "line", line / norm_w)
        object.__setattr__(self, "lambda_bar", lambda_bar)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_T0_inv", inverse(T0))
        unit = line / norm_w
        object.__setattr__(self, "_lambda_perp", lambda_bar - unit * float(unit @ (w * lambda_bar)))

    # --- Lie algebra side -------------------------------------------------------------
    def projector(self) -> Array:
        """P = l l^T W / (l^T W l) (eq. 14, with the metric W; l^T W l = 1 here)."""
        return np.outer(self.line, self._w * self.line)

    @property
    def lambda_perp(self) -> Array:
        """(I - P) lam_bar: the line's offset from the origin of se(3)."""
        return self._lambda_perp

    def alpha_of(self, lam: ArrayLike) -> Array:
        """Coordinate of the projection of lam on the line: l^T W lam (stacks allowed)."""
        return np.asarray(lam, dtype=np.float64) @ (self._w * self.line)

    def lambda_at(self, alpha: ArrayLike) -> Array:
        """lam_perp + alpha l: points of the line (stacks allowed)."""
        alpha = np.asarray(alpha, dtype=np.float64)
        return self._lambda_perp + alpha[..., None] * self.line

    def project(self, lam: ArrayLike) -> Array:
        """lam_proj = P lam + (I - P) lam_bar (eq. 15)."""
        return self.lambda_at(self.alpha_of(lam))

    def lambda_of_pose(self, T: ArrayLike) -> Array:
        """lam = log(T0^-1 T) (eqs. 1-2, 17-18), principal branch."""
        return log(self._T0_inv @ np.asarray(T, dtype=np.float64))

    # --- group side -------------------------------------------------------------------
    def pose_at(self, alpha: ArrayLike) -> Array:
        """T0 exp(lam_perp + alpha l) (eq. 16), base frame; stacks allowed."""
        return self.T0 @ exp(self.lambda_at(alpha))

    def project_pose(self, T: ArrayLike) -> Array:
        """T_proj = T0 exp(P log(T0^-1 T) + (I - P) lam_bar) (eqs. 14-16)."""
        return self.T0 @ exp(self.project(self.lambda_of_pose(T)))

    def rotation_at(self, alpha: ArrayLike) -> Array:
        """Rotation angle |xi| of the path point at alpha relative to T0 [rad]."""
        return np.linalg.norm(self.lambda_at(alpha)[..., 3:], axis=-1)

    def _positions(self, alphas: Array) -> Array:
        """Positions (n, 3) of the path points at the 1-D alphas: the translation of
        pose_at(alphas) without building the 4x4 products (closest-point searches)."""
        t = np.array([pin.exp6(x).translation for x in self.lambda_at(alphas)])
        R0 = self.T0[:3, :3]
        return np.asarray(t @ R0.T + self.T0[:3, 3], dtype=np.float64)

    def _squared_distance_derivatives(self, alpha: float, p: Array) -> tuple[float, float, float]:
        """f = |p(alpha) - p|^2 / 2 and its first two alpha-derivatives.

        The path's position derivatives come from central differences (step 1e-4 in alpha:
        truncation ~1e-8 relative, far below the tolerances of every caller).
        """
        h = 1e-4
        positions = self._positions(np.array([alpha - h, alpha, alpha + h]))
        e = positions[1] - p
        d1 = (positions[2] - positions[0]) / (2 * h)
        d2 = (positions[2] - 2 * positions[1] + positions[0]) / h**2
        return 0.5 * float(e @ e), float(e @ d1), float(d1 @ d1 + e @ d2)

    def closest_alpha(
        self, p_world: ArrayLike, alpha_guess: float = 0.0, half_width: float = 2.0
    ) -> float:
        """alpha of the path point whose position is nearest p_world, in
        [alpha_guess - half_width, alpha_guess + half_width] (bracketed search).

        A grid over the bracket picks the basin (a helix has one local minimum per turn),
        then safeguarded Newton steps refine it to CLOSEST_POINT_TOLERANCE.
        """
        p = np.asarray(p_world, dtype=np.float64)
        lo, hi = alpha_guess - half_width, alpha_guess + half_width
        grid = np.linspace(lo, hi, CLOSEST_POINT_GRID)
        d2 = np.sum((self._positions(grid) - p) ** 2, axis=-1)
        k = int(np.argmin(d2))
        spacing = float(grid[1] - grid[0])
        basin_lo, basin_hi = max(lo, grid[k] - spacing), min(hi, grid[k] + spacing)
        best = float(grid[k])
        best_f, f1, f2 = self._squared_distance_derivatives(best, p)
        for _ in range(CLOSEST_POINT_NEWTON_STEPS):
            step = -f1 / f2 if f2 > 0 else -np.sign(f1) * 0.5 * spacing
            candidate = float(np.clip(best + step, basin_lo, basin_hi))
            f, g1, g2 = self._squared_distance_derivatives(candidate, p)
            if f > best_f:  # Newton overshot: halve towards the current best
                candidate = 0.5 * (best + candidate)
                f, g1, g2 = self._squared_distance_derivatives(candidate, p)
                if f > best_f:
                    break
            moved = abs(candidate - best)
            best, best_f, f1, f2 = candidate, f, g1, g2
            if moved < CLOSEST_POINT_TOLERANCE:
                break
        return best

    def distance(
        self, p_world: ArrayLike, alpha_guess: float = 0.0, half_width: float = 2.0
    ) -> tuple[float, float]:
        """(position distance to the path [m], alpha of the closest point)."""
        alpha = self.closest_alpha(p_world, alpha_guess, half_width)
        p = np.asarray(p_world, dtype=np.float64)
        return float(np.linalg.norm(self.pose_at(alpha)[:3, 3] - p)), alpha

    def reanchored(self, alpha: float) -> ConstraintLine:
        """The same path with T0 moved to the path point at alpha, lam_bar = 0.

        Exact when lam_perp = 0; otherwise the re-anchored path differs from the old one
        by terms of order |lam_perp| |alpha l| (BCH), negligible for identified lines.
        """
        return ConstraintLine(self.pose_at(alpha), self.line, np.zeros(6), self.rho)
