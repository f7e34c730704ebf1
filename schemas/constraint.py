"""Constraint messages: the identified constraint line and the reshaped setpoint.

λ = log(T0⁻¹ T) are exponential coordinates (v, ω) [m, rad] in the T0 body frame; T0 is on
the wire with every line, since l and λ̄ mean nothing without it (docs/architecture.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from pydantic import Field

from schemas.base import (
    ExpCoordinates,
    LineVec,
    Message,
    Pose,
    ScrewPointVec,
    SeqNo,
    Vec3,
    WireModel,
    WireProblem,
)
from schemas.limits import (
    COUNT_MAX,
    AngleBoundDeg,
    FitError,
    PathParameter,
    PitchBoundMPerRad,
    PitchMPerRad,
    RadiusM,
    Ratio,
    RhoM,
)

ConstraintKind = Literal["prismatic", "revolute", "helical", "unknown"]

UNIT_NORM_TOL = 1e-6
"""`axis` (Euclidean) and `line` (metric W = diag(1/ρ² ×3, 1 ×3)) are rejected by the codec when
their norm differs from 1 by more than this (relative). Full-precision JSON floats round-trip
exactly and the identifier node's 12-decimal rounding changes the norm by < 1e-11; values
rounded to 6 decimals may not pass (a line's η is divided by ρ)."""


def axis_problem(name: str, axis: Sequence[float]) -> WireProblem | None:
    """A WireProblem when `axis` is not a unit vector within UNIT_NORM_TOL."""
    norm = math.sqrt(sum(c * c for c in axis))
    if abs(norm - 1.0) > UNIT_NORM_TOL:
        return WireProblem(name, "non_unit_axis",
                           f"axis norm {norm!r} differs from 1 by more than {UNIT_NORM_TOL}")
    return None


def line_problem(name: str, line: Sequence[float], rho: float | None) -> WireProblem | None:
    """A WireProblem when `line` is not unit in the metric W of `rho` within UNIT_NORM_TOL."""
    if rho is None:
        return WireProblem(name, "non_unit_line", "line given without rho: its norm is undefined")
    # Products, not `**`: a float square that overflows is inf (rejected), never an exception.
    eta = [c / rho for c in line[:3]]
    norm = math.sqrt(sum(c * c for c in eta) + sum(c * c for c in line[3:]))
    if abs(norm - 1.0) > UNIT_NORM_TOL:
        return WireProblem(
            name, "non_unit_line",
            f"line norm in the metric W (rho = {rho!r} m) is {norm!r}, differs from 1 by more "
            f"than {UNIT_NORM_TOL}",
        )
    return None


class Setpoint(Message):
    """The reshaped desired pose for the controller (eqs. 14–16), one per operator command."""

    type: Literal["setpoint"] = "setpoint"
    t0: Pose = Field(description="T0: reference pose of the line, robot base frame.")
    lambda_des: ExpCoordinates = Field(
        description=(
            "Desired exponential coordinates λ_des = log(T0⁻¹ T_des), (v [m], ω [rad]), "
            "T0 body frame (eq. 15 when constrained)."
        )
    )
    pose_des: Pose = Field(
        description="Desired TCP pose T_des = T0 exp(λ_des) (eq. 16), robot base frame."
    )
    constrained: bool = Field(
        description="True when the command was projected onto the constraint line."
    )
    alpha: PathParameter = Field(
        description=(
            "Path parameter α of the setpoint on the line λ̄⊥ + α l (units of λ along the "
            "unit line l); 0 when constrained is false."
        )
    )
    line: LineVec | None = Field(
        default=None,
        description=(
            "The constraint line direction l = (η, ξ) in force, T0 body frame, unit in the metric "
            "W = diag(1/ρ² ×3, 1 ×3) within 1e-6 (checked by the codec; needs rho); null when "
            "constrained is false. The controller's virtual fixture and Lie "
            "group control (eqs. 17–23) need the line with the same T0 as the setpoint, which "
            "the reshaper may have re-anchored."
        ),
    )
    lambda_bar: ExpCoordinates | None = Field(
        default=None, description="λ̄ of the line in force, T0 body frame; null if unconstrained."
    )
    rho: RhoM | None = Field(
        default=None,
        description="Length scale ρ of the se(3) metric [m]; null if unconstrained.",
    )
    answers_command_seq: SeqNo = Field(description="OperatorCommand.seq this setpoint answers.")

    def wire_problem(self) -> WireProblem | None:
        """`line`, when given, is unit in the metric of `rho`."""
        return None if self.line is None else line_problem("line", self.line, self.rho)


class Uncertainty(WireModel):
    """Half-widths of 95 % confidence intervals of the screw parameters (not one sigma; how
    they are computed is the identifier's: block-jackknife covariance, Student t)."""

    axis_deg: AngleBoundDeg = Field(
        description="95 % bound on the angle between the estimated and the true axis [deg].",
    )
    radius_m: RadiusM | None = Field(
        description=(
            "Half-width of the 95 % interval of the radius [m]; null when there is no radius "
            "(prismatic)."
        ),
    )
    pitch_m_per_rad: PitchBoundMPerRad | None = Field(
        description=(
            "Half-width of the 95 % interval of the pitch [m/rad]; null when there is no pitch "
            "(prismatic)."
        ),
    )


class ConstraintEstimate(Message):
    """A constraint identified from a demonstration (eqs. 7–13, Algorithm 1)."""

    type: Literal["constraint_estimate"] = "constraint_estimate"
    t0: Pose = Field(description="T0: start pose of the demonstration, robot base frame.")
    line: LineVec = Field(
        description=(
            "Line direction l = (η, ξ) in the T0 body frame (first right singular vector, "
            "eq. 8), unit in the weighted metric W = diag(1/ρ² ×3, 1 ×3) within 1e-6 (checked "
            "by the codec), oriented along the demonstrated motion."
        )
    )
    lambda_bar: ExpCoordinates = Field(
        description="Weighted mean λ̄ (eq. 9), (v [m], ω [rad]), T0 body frame."
    )
    rho: RhoM = Field(description="Length scale ρ [m] of the metric W.")
    kind: ConstraintKind = Field(description="Constraint type decided by the identifier.")
    axis: Vec3 = Field(
        description=(
            "Screw axis direction S, a unit vector within 1e-6 (checked by the codec); the "
            "translation direction when prismatic. Robot base frame."
        )
    )
    point: ScrewPointVec | None = Field(
        description=(
            "Point q on the screw axis nearest T0's origin [m] (eq. 10), robot base frame; "
            "null when prismatic or unknown."
        )
    )
    pitch: PitchMPerRad | None = Field(
        description=(
            "Screw pitch h = ξᵀη/‖ξ‖² [m/rad] (standard formula, not the paper's eq. 12); "
            "lead per revolution = 2πh. Null when prismatic or unknown."
        )
    )
    radius: RadiusM | None = Field(
        description="Radius r = ‖q − T0 origin‖ [m]; null when prismatic or unknown.",
    )
    uncertainty: Uncertainty
    med: FitError = Field(
        description="Mean error distance (eq. 13) of the samples from the line, weighted metric.",
    )
    samples_used: int = Field(ge=0, le=COUNT_MAX, description="Number of samples in the fit (N).")
    singular_value_ratio: Ratio = Field(
        description="σ₂/σ₁ of the weighted data matrix (eq. 8); small = a well-defined line.",
    )

    def wire_problem(self) -> WireProblem | None:
        """`axis` is a unit vector and `line` is unit in the metric of `rho`."""
        return axis_problem("axis", self.axis) or line_problem("line", self.line, self.rho)
