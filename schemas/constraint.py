"""Constraint messages: the identified constraint line and the reshaped setpoint.

λ = log(T0⁻¹ T) are exponential coordinates (v, ω) [m, rad] in the T0 body frame; T0 is on
the wire with every line, since l and λ̄ mean nothing without it (ARCHITECTURE.md).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Message, Pose, SeqNo, Vec3, Vec6, WireModel

ConstraintKind = Literal["prismatic", "revolute", "helical", "unknown"]


class Setpoint(Message):
    """The reshaped desired pose for the controller (eqs. 14–16), one per operator command."""

    type: Literal["setpoint"] = "setpoint"
    t0: Pose = Field(description="T0: reference pose of the line, robot base frame.")
    lambda_des: Vec6 = Field(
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
    alpha: float = Field(
        description=(
            "Path parameter α of the setpoint on the line λ̄⊥ + α l (units of λ along the "
            "unit line l); 0 when constrained is false."
        )
    )
    line: Vec6 | None = Field(
        default=None,
        description=(
            "The constraint line direction l = (η, ξ) in force, T0 body frame (ρ-metric unit "
            "length); null when constrained is false. The controller's virtual fixture and Lie "
            "group control (eqs. 17–23) need the line with the same T0 as the setpoint, which "
            "the reshaper may have re-anchored."
        ),
    )
    lambda_bar: Vec6 | None = Field(
        default=None, description="λ̄ of the line in force, T0 body frame; null if unconstrained."
    )
    rho: float | None = Field(
        default=None,
        gt=0.0,
        description="Length scale ρ of the se(3) metric [m]; null if unconstrained.",
    )
    answers_command_seq: SeqNo = Field(description="OperatorCommand.seq this setpoint answers.")


class Uncertainty(WireModel):
    """One-sigma-like spread of the screw parameters (how it is computed is the identifier's)."""

    axis_deg: float = Field(ge=0.0, description="Axis direction uncertainty [deg].")
    radius_m: float | None = Field(
        ge=0.0, description="Radius uncertainty [m]; null when there is no radius (prismatic)."
    )
    pitch_m_per_rad: float | None = Field(
        ge=0.0, description="Pitch uncertainty [m/rad]; null when there is no pitch (prismatic)."
    )


class ConstraintEstimate(Message):
    """A constraint identified from a demonstration (eqs. 7–13, Algorithm 1)."""

    type: Literal["constraint_estimate"] = "constraint_estimate"
    t0: Pose = Field(description="T0: start pose of the demonstration, robot base frame.")
    line: Vec6 = Field(
        description=(
            "Line direction l = (η, ξ) in the T0 body frame (first right singular vector, "
            "eq. 8), unit in the weighted metric W = diag(1/ρ² ×3, 1 ×3) (not checked by the "
            "codec), oriented along the demonstrated motion."
        )
    )
    lambda_bar: Vec6 = Field(
        description="Weighted mean λ̄ (eq. 9), (v [m], ω [rad]), T0 body frame."
    )
    rho: float = Field(gt=0.0, description="Length scale ρ [m] of the metric W.")
    kind: ConstraintKind = Field(description="Constraint type decided by the identifier.")
    axis: Vec3 = Field(
        description=(
            "Screw axis direction S, a unit vector (not checked by the codec); the translation "
            "direction when prismatic. Robot base frame."
        )
    )
    point: Vec3 | None = Field(
        description=(
            "Point q on the screw axis nearest T0's origin [m] (eq. 10), robot base frame; "
            "null when prismatic or unknown."
        )
    )
    pitch: float | None = Field(
        description=(
            "Screw pitch h = ξᵀη/‖ξ‖² [m/rad] (standard formula, not the paper's eq. 12); "
            "lead per revolution = 2πh. Null when prismatic or unknown."
        )
    )
    radius: float | None = Field(
        ge=0.0,
        description="Radius r = ‖q − T0 origin‖ [m]; null when prismatic or unknown.",
    )
    uncertainty: Uncertainty
    med: float = Field(
        ge=0.0,
        description="Mean error distance (eq. 13) of the samples from the line, weighted metric.",
    )
    samples_used: int = Field(ge=0, description="Number of samples in the fit (N).")
    singular_value_ratio: float = Field(
        ge=0.0,
        description="σ₂/σ₁ of the weighted data matrix (eq. 8); small = a well-defined line.",
    )
