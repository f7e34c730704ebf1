"""Shared building blocks: the message header, vector types and the `Pose` sub-model.

Conventions (docs/architecture.md): SI units; twists (v, ω); wrenches (f, n); quaternions
(x, y, z, w). Every float on the wire is finite (NaN/Inf are rejected by `allow_inf_nan`) and
within its quantity's physical range (`schemas.limits`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Annotated, Any, NamedTuple, SupportsFloat

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict
from pydantic_core import PydanticCustomError

from schemas.limits import (
    COUNT_MAX,
    AxisPointM,
    ExpCoordinate,
    ForceN,
    JointNm,
    JointRad,
    JointRadPerS,
    LineComponent,
    MomentNm,
    PositionM,
    StampS,
    TwistComponent,
)

SCHEMA_VERSION = 1
"""The only wire version this code reads and writes."""

QUATERNION_NORM_TOL = 1e-6
"""A quaternion is rejected when | ‖q‖ − 1 | exceeds this."""

SEQ_MAX = COUNT_MAX
"""Sequence numbers fit a signed 64-bit integer."""

SERVICE_NAME_PATTERN = r"^[a-z][a-z0-9_]{0,31}$"
LABEL_PATTERN = r"^[A-Za-z0-9_.:-]{1,64}$"


def _check_unit_quaternion(q: tuple[float, ...]) -> tuple[float, ...]:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise PydanticCustomError(
            "non_unit_quaternion",
            "quaternion norm {norm} differs from 1 by more than {tol}",
            {"norm": norm, "tol": QUATERNION_NORM_TOL},
        )
    return q


def _check_version(v: int) -> int:
    if v != SCHEMA_VERSION:
        raise PydanticCustomError(
            "unknown_version",
            "schema_version {got} is not supported (this code reads version {want})",
            {"got": v, "want": SCHEMA_VERSION},
        )
    return v


Vec3 = Annotated[tuple[float, ...], Field(min_length=3, max_length=3)]
"""Three finite floats."""

Vec6 = Annotated[tuple[float, ...], Field(min_length=6, max_length=6)]
"""Six finite floats (a twist (v, ω) or a wrench (f, n))."""

MAX_JOINTS = 12
"""The most joints a joint vector on the wire carries. A joint vector has n values, n = the
robot's joint count (1..MAX_JOINTS): the same n in every joint field of a message (checked
on decode), and the n of the robot the receiver serves when it states one (`schemas.codec`)."""

# Vectors of one bounded quantity each (schemas.limits): the range applies per component.
PositionVec = Annotated[tuple[PositionM, ...], Field(min_length=3, max_length=3)]
ForceVec = Annotated[tuple[ForceN, ...], Field(min_length=3, max_length=3)]
MomentVec = Annotated[tuple[MomentNm, ...], Field(min_length=3, max_length=3)]
ScrewPointVec = Annotated[tuple[AxisPointM, ...], Field(min_length=3, max_length=3)]
JointPositions = Annotated[tuple[JointRad, ...], Field(min_length=1, max_length=MAX_JOINTS)]
JointVelocities = Annotated[tuple[JointRadPerS, ...], Field(min_length=1, max_length=MAX_JOINTS)]
JointTorques = Annotated[tuple[JointNm, ...], Field(min_length=1, max_length=MAX_JOINTS)]
TwistVec = Annotated[tuple[TwistComponent, ...], Field(min_length=6, max_length=6)]
ExpCoordinates = Annotated[tuple[ExpCoordinate, ...], Field(min_length=6, max_length=6)]
LineVec = Annotated[tuple[LineComponent, ...], Field(min_length=6, max_length=6)]

QuatXYZW = Annotated[
    tuple[float, ...],
    Field(
        min_length=4,
        max_length=4,
        description=(
            "Unit quaternion (x, y, z, w). Its norm must be 1 within 1e-6 (checked by the "
            "codec; JSON Schema cannot express it)."
        ),
    ),
    AfterValidator(_check_unit_quaternion),
]

SeqNo = Annotated[int, Field(ge=0, le=SEQ_MAX)]
"""A sequence number: an integer 0 ≤ n < 2**63."""

ServiceName = Annotated[str, Field(pattern=SERVICE_NAME_PATTERN)]
"""A service name such as ``controller`` or ``operator_bridge``."""

Label = Annotated[str, Field(pattern=LABEL_PATTERN)]
"""A short identifier used as a mapping key (counter names, value names)."""

CLOSED_MAPPING: dict[str, Any] = {"additionalProperties": False}
"""JSON Schema extra for `dict[Label, ...]` fields: keys must match the Label pattern."""

SchemaVersion = Annotated[
    int,
    Strict(),
    AfterValidator(_check_version),
    Field(
        description=f"Wire schema version; currently {SCHEMA_VERSION}; any other is rejected.",
        json_schema_extra={"const": SCHEMA_VERSION},
    ),
]


def vec(values: Iterable[SupportsFloat]) -> tuple[float, ...]:
    """A numpy array (or any iterable of numbers) as the tuple of floats the models store.

    Models accept arrays at run time too; this keeps call sites typed for mypy.
    """
    return tuple(float(x) for x in values)


class WireProblem(NamedTuple):
    """A rule across fields that JSON Schema cannot express, broken by a decoded message."""

    field: str  # dotted path of the offending field
    reason: str  # stable counter name, e.g. "non_unit_axis"
    detail: str  # what is wrong, with the numbers


class WireModel(BaseModel):
    """Base of every wire model: immutable, no unknown fields, finite floats only."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Pose(WireModel):
    """A rigid-body pose: position and unit quaternion (x, y, z, w)."""

    position: PositionVec = Field(
        description="Position [m], in the frame named by the field using it."
    )
    quaternion_xyzw: QuatXYZW

    @classmethod
    def from_pq(cls, p: Iterable[SupportsFloat], q_xyzw: Iterable[SupportsFloat]) -> Pose:
        """Build from a position [m] and a unit quaternion (x, y, z, w) (e.g. numpy arrays)."""
        return cls(position=vec(p), quaternion_xyzw=vec(q_xyzw))


def _require_header(schema: dict[str, Any]) -> None:
    """JSON Schema hook: `type` and `schema_version` are required on the wire."""
    props = schema.get("properties", {})
    if "type" in props:
        props["type"].setdefault(
            "description", "Message type discriminator; a valid message of another type on "
            "this key is rejected."
        )
    required = schema.setdefault("required", [])
    for name in ("schema_version", "type"):
        if name not in required:
            required.insert(0, name)


class Message(WireModel):
    """Header shared by every message.

    Subclasses narrow `type` to a `Literal` (the discriminator). `type` and `schema_version`
    default to the right values in Python but must be present on the wire.
    """

    model_config = ConfigDict(json_schema_extra=_require_header)

    type: str = Field(description="Message type discriminator; must match the key's type.")
    schema_version: SchemaVersion = SCHEMA_VERSION
    seq: SeqNo = Field(description="Sender's sequence number for this key, counting up from 0.")
    stamp: StampS = Field(
        description=(
            "Send time [s] on the sender's clock (simulated time in lock-step runs). "
            "Informational: freshness is judged by the receiver, by sequence number or by "
            "its own clock, never by comparing two hosts' clocks."
        )
    )

    def wire_problem(self) -> WireProblem | None:
        """Cross-field rules the codec checks on decode (unit vectors...); None when valid."""
        return None
