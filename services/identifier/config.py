"""Every threshold of the identifier, in one frozen record (units in the comments)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import se3
from services.identifier.fit import BLOCK_FACTOR, MIN_BLOCKS

MAX_ANCHOR_ANGLE = 2.5  # [rad] anchors must come well before the principal log's branch cut (pi)


@dataclass(frozen=True)
class IdentifierConfig:
    """Configuration of the batch fit, the online fit (Algorithm 1) and the type rule."""

    # --- metric and wrench weights (eqs. 7-9) ------------------------------------------
    rho: float = se3.DEFAULT_RHO  # [m] length scale of lam_w = (eta/rho, xi); also on the wire
    force_floor: float = 2.0  # [N] |f| below this counts as this (sensor-noise level; eq. 7 guard)
    moment_floor: float = 0.2  # [Nm] |n| below this counts as this
    refine_iterations: int = 1  # re-anchor T0 onto the fitted path and re-fit this many times
    refine_samples: int = 2000  # the refinement fits use at most this many (evenly spaced)

    # --- grasp compliance (compliance.py) ---------------------------------------------------
    grasp_stiffness: tuple[float, float] | None = None  # [N/m, N m/rad] stated, isotropic, at
    #   the TCP; None: rigid or unknown grasp, poses are used as measured
    wrench_origin_in_tcp: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m] F/T sensor origin
    #   in the TCP frame (sensor axes parallel to the TCP's); Indy7: (0, 0, -0.13)
    grasp_stiffness_uncertainty: float = 0.5  # relative uncertainty of the stated stiffness
    estimate_compliance: bool = True  # batch fit without a stated stiffness, with wrenches:
    #   regress the grasp compliance from the data (compliance.estimate_compliance)

    # --- unwrapping beyond 180 degrees ----------------------------------------------------
    anchor_angle: float = np.deg2rad(90.0)  # [rad] new anchor past this rotation from the last
    anchor_window: int = 25  # samples averaged into an anchor pose (noise / 5)

    # --- online fit (Algorithm 1) ---------------------------------------------------------
    refit_translation: float = 0.10  # [m] TCP displacement since the last fit -> re-fit
    refit_rotation: float = np.deg2rad(10.0)  # [rad] rotation since the last fit that triggers one
    travel_window: int = 10  # travel is measured between means of this many recent poses
    samples_per_fit: int = 100  # N: evenly spaced (by index) over all samples since T0
    bin_means: bool = True  # the N points are means of 2^k-sample bins (bins.py), not samples

    # --- type decision --------------------------------------------------------------------
    min_samples: int = 10
    min_translation: float = 0.03  # [m] extent below this ...
    min_rotation: float = np.deg2rad(5.0)  # [rad] ... and rotation extent below this -> too short
    motion_f_min: float = 4.0  # variance along l / noise variance along l below this -> no motion
    dimension_f_max: float = 3.0  # variance along v2 / noise variance along v2 above this ...
    dimension_ratio_floor: float = 0.05  # ... and sigma2/sigma1 above this -> not one-dimensional
    significance: float = 1e-3  # test level of "rotation present" and "pitch present"
    block_factor: float = BLOCK_FACTOR  # jackknife block length / residual autocorrelation time
    min_blocks: int = MIN_BLOCKS  # fewest jackknife blocks (dof = blocks - 1)
    min_line_rotation: float = np.deg2rad(1.0)  # [rad] rotation along the line, practical floor
    min_pitch: float = 1e-4  # [m/rad] |h| below this is never called helical (practical floor)
    max_axis_uncertainty: float = 10.0  # [deg] 95 % axis interval above this -> too noisy
    max_pitch_uncertainty: float = 0.025  # [m/rad] 95 % pitch half-width above this -> too noisy
    confidence: float = 0.95  # level of the reported uncertainty intervals

    # --- tracked data (noise.py, positions.py; all off by default: a robot's kinematics) -----
    noise_metric: bool = False  # batch fit: rho = estimated sigma_position / sigma_orientation
    reject_outliers: bool = False  # batch fit: trimmed M-estimator around the line (noise.py)
    position_geometry: bool = False  # rotating joints: point and radius from a circle fit to
    #   the positions (the tracker's positions are its most accurate part)
    sensor_prior: tuple[float, float] | None = None  # systematic error the sensor may have:
    #   (orientation drift [rad per m of travel], axial drift [m per rad of turn]); None: none
    prior_margin: float = 3.0  # the richer model must exceed this many times the prior

    def __post_init__(self) -> None:
        if not self.rho > 0:
            raise ValueError(f"rho must be positive, got {self.rho}")
        if self.samples_per_fit < self.min_samples:
            raise ValueError(
                f"samples_per_fit={self.samples_per_fit} is below min_samples={self.min_samples}"
            )
        if not 0 < self.anchor_angle <= MAX_ANCHOR_ANGLE:
            raise ValueError(
                f"anchor_angle must be in (0, {MAX_ANCHOR_ANGLE}] rad, got {self.anchor_angle}"
            )
        if self.anchor_window < 1:
            raise ValueError(f"anchor_window must be >= 1, got {self.anchor_window}")
        if not 0 < self.confidence < 1 or not 0 < self.significance < 1:
            raise ValueError("confidence and significance must be in (0, 1)")
        if not self.block_factor > 0 or self.min_blocks < 2:
            raise ValueError(
                f"block_factor must be > 0 and min_blocks >= 2, got {self.block_factor}, "
                f"{self.min_blocks}"
            )
        if self.grasp_stiffness is not None and not (
            len(self.grasp_stiffness) == 2 and min(self.grasp_stiffness) > 0
        ):
            raise ValueError(
                f"grasp_stiffness must be two positive numbers (N/m, N m/rad), got "
                f"{self.grasp_stiffness}"
            )
        if len(self.wrench_origin_in_tcp) != 3:
            raise ValueError(
                f"wrench_origin_in_tcp must have 3 entries, got {self.wrench_origin_in_tcp}"
            )
        if not 0 <= self.grasp_stiffness_uncertainty < 1:
            raise ValueError(
                f"grasp_stiffness_uncertainty must be in [0, 1), got "
                f"{self.grasp_stiffness_uncertainty}"
            )
        if self.sensor_prior is not None and not (
            len(self.sensor_prior) == 2 and min(self.sensor_prior) >= 0
            and all(np.isfinite(self.sensor_prior))
        ):
            raise ValueError(
                f"sensor_prior must be two non-negative numbers (rad/m, m/rad), got "
                f"{self.sensor_prior}"
            )
        if not (np.isfinite(self.prior_margin) and self.prior_margin >= 1.0):
            raise ValueError(f"prior_margin must be >= 1, got {self.prior_margin}")
        if self.force_floor <= 0 or self.moment_floor <= 0:
            raise ValueError("force_floor and moment_floor must be positive (they guard 1/|f|)")


# The sensor prior of a vision / VR tracker: orientation drift <= 2 deg per 0.5 m of travel,
# axial drift <= 1 cm per 60 deg of turn (what camera tracking of a marker leaves as
# systematic error: scale and tilt errors that grow with the distance and the angle).
TRACKER_PRIOR = (float(np.deg2rad(2.0) / 0.5), float(0.01 / np.deg2rad(60.0)))


# Tracker noise is time-correlated (the tracker filters): an AR(1) coefficient phi shrinks
# the second-difference noise estimate by (6 - 8 phi + 2 phi^2) / 6 (0.42 at phi = 0.5), and
# systematic error within the prior adds variance off the line; a planar (2-DoF) motion has
# F_2 in the hundreds.
TRACKED_DIMENSION_F_MAX = 10.0


def tracked_config(
    base: IdentifierConfig | None = None, sensor_prior: tuple[float, float] | None = TRACKER_PRIOR
) -> IdentifierConfig:
    """`base` set up for tracked data: noise-matched metric, outlier rejection, positions for
    a rotating joint's geometry, the sensor prior and the dimension limit for correlated
    noise (the `screwrail identify` default)."""
    from dataclasses import replace

    return replace(base or IdentifierConfig(), noise_metric=True, reject_outliers=True,
                   position_geometry=True, sensor_prior=sensor_prior,
                   dimension_f_max=TRACKED_DIMENSION_F_MAX)
