"""Constraint paths from ground-truth screws, and deviation of a TCP trajectory from a path.

Both the fixture's ground truth and an identified estimate are `se3.ConstraintLine`s, so the
one path function and its bracketed closest-point search serve both (docs/architecture.md,
"One path function").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3

Array = NDArray[np.float64]

DEFAULT_HALF_WIDTH = 1.0  # [alpha units] bracket half width around the tracked alpha
MAX_RECENTRES = 8  # bracket moves per sample when the closest point sits on its edge
EDGE_FRACTION = 0.999  # |alpha - guess| beyond this share of the half width = on the edge


def constraint_line_from_screw(
    T0: ArrayLike,
    axis_base: ArrayLike,
    point_base: ArrayLike | None,
    pitch: float,
    rho: float = se3.DEFAULT_RHO,
) -> se3.ConstraintLine:
    """The path {exp(theta S_base) T0} of a ground-truth screw joint as a ConstraintLine.

    axis_base: axis direction S (base frame, any length); point_base: a point on the axis
    [m] (base frame), None for a prismatic joint (then pitch is ignored); pitch h [m/rad]
    (0 = revolute). The spatial screw twist (eq. 3) is xi_s = (-S x q + h S, S) (or (S, 0));
    in T0's body frame l = Ad_{T0^-1} xi_s, lam_bar = 0, so T0 exp(theta l) = exp(theta xi_s)
    T0 exactly. l is oriented along +S (positive joint motion).
    """
    T0 = np.asarray(T0, dtype=np.float64)
    if not se3.is_rigid_transform(T0):
        raise ValueError(f"T0 must be a rigid 4x4 transform, got {T0.tolist()}")
    axis = np.asarray(axis_base, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 0):
        raise ValueError(f"axis_base must be a finite non-zero 3-vector, got {axis.tolist()}")
    if point_base is None:
        twist = se3.twist_from_screw(axis)
    else:
        point = np.asarray(point_base, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(point)) and np.isfinite(pitch)):
            raise ValueError(f"point_base {point.tolist()} and pitch {pitch} must be finite")
        twist = se3.twist_from_screw(axis, point, float(pitch))
    line = se3.Ad(se3.inverse(T0)) @ twist
    return se3.ConstraintLine(T0, line, np.zeros(6), rho)


@dataclass(frozen=True, eq=False)
class Deviation:
    """Position deviation of a trajectory from a constraint path."""

    max_mm: float  # [mm] largest distance
    rms_mm: float  # [mm] root mean square distance
    distances_mm: Array  # (N,) [mm] per sample
    alphas: Array  # (N,) path parameter of each sample's closest point (tracked)


@dataclass(frozen=True, eq=False)
class DeviationReport:
    """Deviation against the fixture's ground truth (the honest number) and the identified
    line (what the controller knows), same trajectory."""

    ground_truth: Deviation
    identified: Deviation | None


def track_closest_alphas(
    line: se3.ConstraintLine,
    positions: ArrayLike,
    alpha_start: float = 0.0,
    half_width: float = DEFAULT_HALF_WIDTH,
) -> tuple[Array, Array]:
    """(distances [m], alphas) of each position to the path, closest point tracked sample to
    sample: the bracket is centred on the previous sample's alpha (starting at alpha_start),
    and moved on when the minimum lands on its edge, so a helix's other turns (other local
    minima) are never picked and a path of any length is followed continuously.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions contain NaN or Inf")
    if not half_width > 0:
        raise ValueError(f"half_width must be positive, got {half_width}")
    n = p.shape[0]
    distances, alphas = np.empty(n), np.empty(n)
    guess = float(alpha_start)
    for k in range(n):
        dist, alpha = line.distance(p[k], guess, half_width)
        for _ in range(MAX_RECENTRES):
            if abs(alpha - guess) < EDGE_FRACTION * half_width:
                break
            guess = alpha
            dist, alpha = line.distance(p[k], guess, half_width)
        distances[k], alphas[k] = dist, alpha
        guess = alpha
    return distances, alphas


def path_deviation(
    line: se3.ConstraintLine,
    positions: ArrayLike,
    alpha_start: float = 0.0,
    half_width: float = DEFAULT_HALF_WIDTH,
) -> Deviation:
    """Max and RMS distance [mm] of TCP positions (N, 3) [m, base frame] from the path."""
    distances, alphas = track_closest_alphas(line, positions, alpha_start, half_width)
    if distances.size == 0:
        raise ValueError("positions is empty")
    mm = 1e3 * distances
    return Deviation(float(mm.max()), float(np.sqrt(np.mean(mm**2))), mm, alphas)


def deviation_report(
    positions: ArrayLike,
    ground_truth: se3.ConstraintLine,
    identified: se3.ConstraintLine | None = None,
    alpha_start_truth: float = 0.0,
    alpha_start_identified: float = 0.0,
    half_width: float = DEFAULT_HALF_WIDTH,
) -> DeviationReport:
    """Deviation of one trajectory from the ground-truth path and from the identified line."""
    truth = path_deviation(ground_truth, positions, alpha_start_truth, half_width)
    ident = (
        None
        if identified is None
        else path_deviation(identified, positions, alpha_start_identified, half_width)
    )
    return DeviationReport(truth, ident)
