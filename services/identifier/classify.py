"""Type decision: prismatic, revolute, helical or unknown, by stated statistical tests.

Parsimony: the simplest model that the data do not reject, each test at level
`significance` (1e-3) and with a practical floor, in this order:

1. unknown "too short": translation extent < min_translation AND rotation extent < min_rotation.
2. unknown "no motion above noise": F_1 < motion_f_min, F_1 = variance along l over the
   noise variance along l (noise from second differences, see fit.py).
3. unknown "not one-dimensional": sigma2/sigma1 > dimension_ratio_floor AND F_2 > dimension_f_max
   (the second direction carries more variance than the noise explains); with few samples the
   limit is the 1 - significance quantile of F(n - 2, n - 2) when larger (dimension_f_limit).
   The ratio alone cannot decide: vision-grade noise gives sigma2/sigma1 ~ 0.3 on a clean line.
4. rotation present iff xi^T Cov(xi)^-1 xi > T^2_3,nu(1 - significance) (Hotelling; chi2_3 for
   white residuals) AND the rotation along the line over the demonstration >=
   min_line_rotation; otherwise prismatic.
5. rotating: helical iff |h| > t_nu(1 - significance/2) sigma_h AND |h| >= min_pitch AND
   |h| > floor_C; otherwise revolute (h consistent with 0 -> the line is snapped to h = 0: no
   spurious pitch). A small pitch is kept whenever the data resolve it: the test is on
   |h|/sigma_h, not on |h|.
   floor_C (grasp compliance, compliance.py): with a stated grasp stiffness the fit uses the
   object poses T_tcp exp(C w); the correction removed dh = h(raw TCP poses) - h(corrected)
   from the pitch, and a stiffness known to a relative `grasp_stiffness_uncertainty` (eps,
   default 0.5) leaves up to eps |dh| of it. floor_C = eps |dh| is the smallest pitch the data
   can tell from compliance tilt: a tilt that grows with the angle (the moment through the
   grasp changing along a door's arc) looks like a pitch r x tilt rate, and its size is
   measured by the moment trend through dh. Without a stated stiffness, with wrenches, the
   batch fit regresses the compliance from the data (compliance.estimate_compliance) and
   floor_C is the pitch its uncertainty leaves undetermined; with neither, floor_C = 0.
   A true helix with no moment trend has dh ~ 0 and keeps its pitch.
   Sensor prior (`sensor_prior` = (orientation drift d_R [rad/m], axial drift d_A [m/rad]),
   `prior_margin` m = 3): one demonstration cannot measure its sensor's systematic error, so
   it is stated. The richer model must explain more than m times what the prior allows: a
   rotation along the line above m d_R x travel (check 4), a pitch above m d_A (check 5). The
   tracker prior (config.TRACKER_PRIOR, 2 deg per 0.5 m, 1 cm per 60 deg) gives 12 deg per m
   of travel and 28.6 mm/rad. Without a prior (a robot's kinematics) both floors are off.
6. unknown "too noisy": the 95 % axis interval exceeds max_axis_uncertainty (10 deg), or, when
   rotating, the 95 % pitch interval exceeds max_pitch_uncertainty (+-25 mm/rad), or twice the
   sensor prior's pitch floor when larger: revolute and a helix of large pitch cannot be told
   apart.

nu = fit.dof = G - 1, G the blocks of the delete-block jackknife covariance (fit.py): with
correlated residuals the covariance rests on few independent blocks, and the reference
distributions are Student t / Hotelling T^2 instead of normal / chi^2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats

from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintKind
from services.identifier.fit import LineFit
from services.identifier.screw_params import hotelling_critical, t_quantile


class Gate(NamedTuple):
    """Outcome of the pre-checks 1-3 (None when the motion is a usable 1-D line)."""

    reason: str | None


def motion_gate(
    fit: LineFit, extent_translation: float, extent_rotation: float, config: IdentifierConfig
) -> Gate:
    """Checks 1-3: is there a one-dimensional motion above the noise?"""
    if extent_translation < config.min_translation and extent_rotation < config.min_rotation:
        return Gate(
            f"too short: moved {extent_translation * 1e3:.1f} mm and "
            f"{np.rad2deg(extent_rotation):.1f} deg (need {config.min_translation * 1e3:.0f} mm "
            f"or {np.rad2deg(config.min_rotation):.0f} deg)"
        )
    if fit.f_ratios[0] < config.motion_f_min:
        return Gate(
            f"no motion above noise: variance along the line is {fit.f_ratios[0]:.1f}x the "
            f"noise (need {config.motion_f_min:.0f}x)"
        )
    ratio = fit.singular_value_ratio
    f_max = dimension_f_limit(len(fit.alpha), config)
    if ratio > config.dimension_ratio_floor and fit.f_ratios[1] > f_max:
        return Gate(
            f"not one-dimensional: sigma2/sigma1 = {ratio:.2f} and the second direction carries "
            f"{fit.f_ratios[1]:.1f}x the noise variance (limit {f_max:.1f}x)"
        )
    return Gate(None)


def dimension_f_limit(n: int, config: IdentifierConfig) -> float:
    """Check 3's limit on F_2: dimension_f_max, or for few samples the 1 - significance
    quantile of F(n - 2, n - 2) (a ratio of two variance estimates of ~n - 2 dof each) when
    that is larger (19 samples: 4.8; 100 or more: dimension_f_max)."""
    dof = max(n - 2, 1)
    return max(config.dimension_f_max, float(stats.f.ppf(1.0 - config.significance, dof, dof)))


class RotationTest(NamedTuple):
    chi2: float
    critical: float
    line_rotation: float  # [rad]
    present: bool


def prior_rotation_floor(extent_translation: float, config: IdentifierConfig) -> float:
    """[rad] smallest rotation along the line called rotating: max(min_line_rotation, margin x
    the sensor prior's orientation drift over the travel) (check 4)."""
    if config.sensor_prior is None:
        return config.min_line_rotation
    drift = config.prior_margin * config.sensor_prior[0] * extent_translation
    return max(config.min_line_rotation, drift)


def prior_pitch_floor(config: IdentifierConfig) -> float:
    """[m/rad] margin x the sensor prior's axial drift per radian (0 without a prior; check 5)."""
    if config.sensor_prior is None:
        return 0.0
    return config.prior_margin * config.sensor_prior[1]


def rotation_test(
    fit: LineFit, config: IdentifierConfig, extent_translation: float = 0.0
) -> RotationTest:
    """Check 4: H0 xi = 0 (prismatic), Hotelling T^2 (3, fit.dof), plus the practical floor
    and, with a sensor prior, its orientation drift over the travel."""
    xi = fit.line[3:]
    cov = fit.cov[3:6, 3:6]
    ev, vec = np.linalg.eigh(cov)  # pseudo-inverse of the 3x3 covariance
    keep = ev > 1e-12 * max(float(ev[-1]), 1e-300)
    proj = vec[:, keep].T @ xi
    chi2 = float(np.sum(proj**2 / ev[keep]))
    if not np.isfinite(chi2):
        chi2 = float("inf")
    critical = hotelling_critical(config.significance, 3, fit.dof)
    line_rotation = float(np.ptp(fit.alpha) * np.linalg.norm(xi))
    present = chi2 > critical and line_rotation >= prior_rotation_floor(
        extent_translation, config)
    return RotationTest(chi2, critical, line_rotation, present)


class PitchTest(NamedTuple):
    z: float
    critical: float
    floor: float  # [m/rad] max(min_pitch, compliance floor)
    kind: ConstraintKind


def pitch_critical(dof: int, config: IdentifierConfig) -> float:
    """Two-sided critical |h|/sigma_h at level `significance` (t with dof degrees of freedom)."""
    return t_quantile(1.0 - config.significance, dof)


def compliance_floor(pitch_removed: float | None, config: IdentifierConfig) -> float:
    """floor_C = eps |dh| [m/rad] (check 5); 0 without a grasp-compliance correction."""
    if pitch_removed is None or not np.isfinite(pitch_removed):
        return 0.0
    return config.grasp_stiffness_uncertainty * abs(pitch_removed)


def pitch_test(
    pitch: float, sigma: float, dof: int, config: IdentifierConfig, floor_c: float = 0.0
) -> PitchTest:
    """Check 5: helical iff |h| is significantly non-zero and above both floors."""
    critical = pitch_critical(dof, config)
    z = abs(pitch) / sigma if sigma > 0 else float("inf")
    floor_c = max(floor_c, prior_pitch_floor(config))
    floor = max(config.min_pitch, floor_c)
    helical = z > critical and abs(pitch) >= config.min_pitch and abs(pitch) > floor_c
    kind = ConstraintKind.HELICAL if helical else ConstraintKind.REVOLUTE
    return PitchTest(z, critical, floor, kind)
