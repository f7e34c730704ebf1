"""The identifier's result records (what the runtime, the CLI and the experiments read)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

import se3

Array = NDArray[np.float64]


class ConstraintKind(StrEnum):
    PRISMATIC = "prismatic"
    REVOLUTE = "revolute"
    HELICAL = "helical"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class ScrewParameters:
    """Screw axis of the constraint in one frame (base frame or the T0 body frame)."""

    axis: Array  # (3,) unit S: rotation axis, or translation direction when prismatic
    point: Array | None  # (3,) q: axis point nearest T0's origin [m] (eq. 10); None if prismatic
    pitch: float | None  # h = xi.eta/|xi|^2 [m/rad] (not eq. 12); 0 if revolute; None if prismatic
    radius: float | None  # r: distance from T0's origin to the axis [m]; None if prismatic

    @property
    def lead(self) -> float | None:
        """Advance per revolution 2 pi h [m/rev]."""
        return None if self.pitch is None else 2.0 * np.pi * self.pitch


@dataclass(frozen=True)
class Uncertainty:
    """Half-widths of `confidence` intervals (95 % by default) and the matching sigmas."""

    confidence: float
    axis_deg: float  # [deg] the axis lies within this angle of the estimate
    radius_m: float | None  # [m] +- half-width; None if prismatic
    pitch_m_per_rad: float | None  # [m/rad] +- half-width; None if prismatic
    radius_sigma: float | None  # [m] standard error
    pitch_sigma: float | None  # [m/rad] standard error (of the fitted pitch, before snapping)


@dataclass(frozen=True)
class TypeEvidence:
    """The statistics the type decision used, and its reason in words."""

    reason: str
    extent_translation: float  # [m] travel of T0's origin along the fitted line, ptp(alpha)|eta|
    extent_rotation: float  # [rad] rotation along the fitted line, ptp(alpha)|xi|
    f_motion: float  # variance along l / noise variance along l
    f_second: float  # variance along v_2 / noise variance along v_2
    singular_value_ratio: float  # sigma_2 / sigma_1 (eq. 8)
    rotation_chi2: float  # xi^T Cov(xi)^-1 xi (H0: no rotation; Hotelling T^2, 3 and fit dof)
    rotation_chi2_critical: float
    line_rotation: float  # [rad] rotation along the fitted line over the demonstration
    pitch_fit: float | None  # [m/rad] fitted pitch before snapping to the decided kind
    pitch_z: float | None  # |h| / sigma_h
    pitch_z_critical: float  # t quantile with the fit's dof (block covariance, fit.py)
    pitch_floor: float | None = None  # [m/rad] smallest |h| called helical (classify.py, 5)
    pitch_removed_by_compliance: float | None = None  # [m/rad] h(raw) - h(corrected poses)
    grasp_compliance: tuple[float, float] | None = None  # (c_t [m/N], c_r [rad/(N m)])
    #   estimated from the data and applied (no stated stiffness; compliance.py); 0: none


@dataclass(frozen=True)
class ConstraintEstimate:
    """A constraint identified from one demonstration (eqs. 7-13, Algorithm 1).

    `line` and `lambda_bar` are in the body frame of `T0`, which is the demonstration's
    start pose moved onto the fitted path (the first sample `T_start` carries noise; the
    refined T0 makes lambda_bar's off-line part vanish, so re-anchoring is exact). `line`
    is snapped to the decided kind (prismatic: xi = 0; revolute: h = 0) and unit in the
    metric of `rho`. When `kind` is UNKNOWN the line is the raw fit: do not constrain.
    """

    kind: ConstraintKind
    T0: Array  # (4, 4) base frame
    T_start: Array  # (4, 4) first sample, base frame
    line: Array  # (6,) (eta, xi), T0 body frame, |l|_W = 1
    line_fit: Array  # (6,) the SVD direction before snapping
    lambda_bar: Array  # (6,) eq. 9, T0 body frame
    rho: float  # [m]
    body: ScrewParameters  # in the T0 body frame
    base: ScrewParameters  # in the robot base frame (Table I)
    uncertainty: Uncertainty
    med: float  # eq. 13, W metric (weighted mean distance)
    samples_used: int
    singular_values: Array  # (6,)
    evidence: TypeEvidence
    t_last: float | None  # [s] time of the newest sample used, when known
    samples_rejected: int = 0  # outliers left out of the fit (noise.py)
    noise_position: float | None = None  # [m] per-axis sigma estimated from the data
    noise_orientation: float | None = None  # [rad] per-axis sigma (None: position-only data)

    @property
    def singular_value_ratio(self) -> float:
        return float(self.singular_values[1] / max(self.singular_values[0], 1e-300))

    def constraint_line(self) -> se3.ConstraintLine:
        """The path {T0 exp(lam_bar_perp + alpha l)} (eqs. 14-16) for the reshaper."""
        return se3.ConstraintLine(self.T0, self.line, self.lambda_bar, self.rho)
