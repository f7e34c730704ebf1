"""The physical range of every number on the wire: one table, checked by the codec.

Each `Limit` names a quantity, its unit, the closed interval a value must lie in and the
rejection reason (the counter key a node counts it under: ``rejected.<reason>``). A field's
type carries its limit (``PositionM`` = a float in [-100, 100] m); pydantic checks the
interval in its Rust core on every decode and every construction, so a message holding a
value outside its quantity's range can neither be built nor received.

These are envelopes of what any torque-controlled arm, its sensor and its clocks can mean,
not a robot's limits: a value beyond them is a unit error, an encoding error or an attack.
The robot-specific envelopes (an Indy7's reach, its F/T range) are narrower and are checked
at the node edge by `schemas.robot_limits`. Besides meaning, the table bounds arithmetic:
a square or product of any two bounded values is finite, so no rule computed on a decoded
message can overflow.

Unit vectors (quaternions, screw axes) and unit lines are bounded by their norm rules
(`schemas.base`, `schemas.constraint`); integers (sequence numbers, counters) by
[0, 2**63 - 1]; strings by their length and pattern.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, Field


@dataclass(frozen=True)
class Limit:
    """The closed range [low, high] of one physical quantity on the wire."""

    quantity: str
    unit: str
    low: float
    high: float
    why: str

    @property
    def reason(self) -> str:
        """Rejection reason of a value outside the range (a counter key)."""
        return f"{self.quantity}_out_of_range"

    def describe(self, value: Any) -> str:
        """What is wrong with `value`, with the numbers."""
        return f"{self.quantity} {value!r} outside [{self.low:g}, {self.high:g}] ({self.unit})"


STAMP = Limit("stamp", "s", 0.0, 1e10,
              "any sender clock: epoch seconds until the year 2286, monotonic or simulated")
POSITION = Limit("position", "m", -100.0, 100.0,
                 "each component of a pose's position: far beyond any arm's reach")
JOINT_POSITION = Limit("joint_position", "rad", -1e3, 1e3,
                       "a joint angle: 160 turns of a continuous joint")
JOINT_VELOCITY = Limit("joint_velocity", "rad/s", -1e3, 1e3,
                       "a joint speed: 50x an industrial arm's fastest joint")
JOINT_TORQUE = Limit("joint_torque", "N m", -1e6, 1e6,
                     "a measured or commanded joint torque: the largest arms' joints reach "
                     "1e4 N m")
FORCE = Limit("force", "N", -1e5, 1e5, "each component of a wrench's force: 10 t-force")
MOMENT = Limit("moment", "N m", -1e4, 1e4, "each component of a wrench's moment")
TWIST = Limit("twist", "m/s or rad/s", -1e3, 1e3,
              "each component of a body twist (v, w)")
EXP_COORDINATE = Limit("exp_coordinate", "m or rad", -1e4, 1e4,
                       "each component of exponential coordinates (v, w): many turns")
LINE = Limit("line", "m or 1", -1e3, 1e3,
             "each component of a line direction (η, ξ), unit in W: ‖η‖ ≤ ρ, "
             "‖ξ‖ ≤ 1")
RHO = Limit("rho", "m", 1e-6, 1e3, "the length scale of the se(3) metric")
PATH_PARAMETER = Limit("path_parameter", "m or rad", -1e6, 1e6,
                       "the path parameter alpha of a setpoint on its line")
AXIS_POINT = Limit("axis_point", "m", -1e6, 1e6,
                   "each component of a point on a screw axis: a barely rotating motion has "
                   "a far axis")
RADIUS = Limit("radius", "m", 0.0, 1e6, "a screw radius and its half-width")
PITCH = Limit("pitch", "m/rad", -1e6, 1e6, "a screw pitch, fitted or realised")
PITCH_BOUND = Limit("pitch_bound", "m/rad", 0.0, 1e6, "the half-width of a pitch's interval")
ANGLE_BOUND = Limit("angle_bound", "deg", 0.0, 1e6,
                    "the half-width of an axis' 95 % interval (a statistic: may exceed 180 "
                    "when the axis is undetermined)")
FIT_ERROR = Limit("fit_error", "1", 0.0, 1e6, "the mean error distance of a fit (weighted)")
RATIO = Limit("ratio", "1", 0.0, 1.0, "sigma2/sigma1 of a fit's data matrix")
FIXTURE_JOINT = Limit("fixture_joint", "m or rad", -1e3, 1e3,
                      "a simulated fixture joint: slide [m] or hinge [rad]")
EVENT_VALUE = Limit("event_value", "SI", -1e15, 1e15,
                    "a named value behind a safety event (SI units or a count)")
HAPTIC_STRENGTH = Limit("haptic_strength", "1", 0.0, 1.0, "vibration strength, 1 = maximum")
HAPTIC_DURATION = Limit("haptic_duration", "s", 0.0, 10.0, "vibration duration")

LIMITS: tuple[Limit, ...] = (
    STAMP, POSITION, JOINT_POSITION, JOINT_VELOCITY, JOINT_TORQUE, FORCE, MOMENT, TWIST,
    EXP_COORDINATE, LINE, RHO, PATH_PARAMETER, AXIS_POINT, RADIUS, PITCH, PITCH_BOUND,
    ANGLE_BOUND, FIT_ERROR, RATIO, FIXTURE_JOINT, EVENT_VALUE, HAPTIC_STRENGTH,
    HAPTIC_DURATION,
)
"""Every limit, in the order of the table in docs/messages.md."""

REASONS: frozenset[str] = frozenset(lim.reason for lim in LIMITS)

COUNT_MAX = 2**63 - 1
"""Largest sequence number, counter or sample count (a signed 64-bit integer)."""


def _bounded(limit: Limit) -> Any:
    return Field(ge=limit.low, le=limit.high)


# Typed floats, one per quantity: the Field gives the interval (checked by pydantic and shown
# in the JSON Schemas as minimum/maximum); the Limit names it for the codec's reason.
StampS = Annotated[float, _bounded(STAMP), STAMP]
PositionM = Annotated[float, _bounded(POSITION), POSITION]
JointRad = Annotated[float, _bounded(JOINT_POSITION), JOINT_POSITION]
JointRadPerS = Annotated[float, _bounded(JOINT_VELOCITY), JOINT_VELOCITY]
JointNm = Annotated[float, _bounded(JOINT_TORQUE), JOINT_TORQUE]
ForceN = Annotated[float, _bounded(FORCE), FORCE]
MomentNm = Annotated[float, _bounded(MOMENT), MOMENT]
TwistComponent = Annotated[float, _bounded(TWIST), TWIST]
ExpCoordinate = Annotated[float, _bounded(EXP_COORDINATE), EXP_COORDINATE]
LineComponent = Annotated[float, _bounded(LINE), LINE]
RhoM = Annotated[float, _bounded(RHO), RHO]
PathParameter = Annotated[float, _bounded(PATH_PARAMETER), PATH_PARAMETER]
AxisPointM = Annotated[float, _bounded(AXIS_POINT), AXIS_POINT]
RadiusM = Annotated[float, _bounded(RADIUS), RADIUS]
PitchMPerRad = Annotated[float, _bounded(PITCH), PITCH]
PitchBoundMPerRad = Annotated[float, _bounded(PITCH_BOUND), PITCH_BOUND]
AngleBoundDeg = Annotated[float, _bounded(ANGLE_BOUND), ANGLE_BOUND]
FitError = Annotated[float, _bounded(FIT_ERROR), FIT_ERROR]
Ratio = Annotated[float, _bounded(RATIO), RATIO]
FixtureJoint = Annotated[float, _bounded(FIXTURE_JOINT), FIXTURE_JOINT]
EventValue = Annotated[float, _bounded(EVENT_VALUE), EVENT_VALUE]
HapticStrength = Annotated[float, _bounded(HAPTIC_STRENGTH), HAPTIC_STRENGTH]
HapticDurationS = Annotated[float, _bounded(HAPTIC_DURATION), HAPTIC_DURATION]


def _strip(annotation: Any) -> tuple[Any, tuple[Any, ...]]:
    """(bare type, Annotated metadata); an Optional is reduced to its one non-None type."""
    meta: tuple[Any, ...] = ()
    while True:
        origin = get_origin(annotation)
        if origin is Annotated:
            args = get_args(annotation)
            annotation, meta = args[0], meta + tuple(args[1:])
        elif origin is Union or type(annotation).__name__ == "UnionType":
            rest = [a for a in get_args(annotation) if a is not type(None)]
            if len(rest) != 1:
                return annotation, meta
            annotation = rest[0]
        else:
            return annotation, meta


def _child(annotation: Any, part: int | str) -> tuple[Any, tuple[Any, ...]] | None:
    bare, _ = _strip(annotation)
    if isinstance(bare, type) and issubclass(bare, BaseModel) and isinstance(part, str):
        info = bare.model_fields.get(part)
        if info is None:
            return None
        inner, meta = _strip(info.annotation)
        return inner, tuple(info.metadata) + meta
    origin, args = get_origin(bare), get_args(bare)
    if origin is tuple and isinstance(part, int) and args:
        elem = args[0] if len(args) == 2 and args[1] is Ellipsis else (
            args[part] if part < len(args) else None)
        return None if elem is None else _strip(elem)
    if origin is dict and len(args) == 2:
        return _strip(args[1])
    return None


def limit_at(model: type[BaseModel], loc: Sequence[int | str]) -> Limit | None:
    """The Limit of the field at pydantic error location `loc` in `model`, if it has one."""
    node: tuple[Any, tuple[Any, ...]] | None = (model, ())
    for part in loc:
        if node is None:
            return None
        node = _child(node[0], part)
    if node is None:
        return None
    return next((m for m in node[1] if isinstance(m, Limit)), None)
