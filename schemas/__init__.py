"""Typed messages of screwrail: models, the key table and the wire codec.

    from schemas import JointState, encode, decode, key_for
    key = key_for(JointState, robot="indy7")         # "screwrail/indy7/state/joint"
    msg = decode(key, payload)                        # raises SchemaError subclasses
"""

from schemas.base import MAX_JOINTS, QUATERNION_NORM_TOL, SCHEMA_VERSION, Message, Pose, vec
from schemas.codec import MAX_PAYLOAD_BYTES, decode, decode_as, encode
from schemas.constraint import ConstraintEstimate, Setpoint, Uncertainty
from schemas.errors import (
    DecodeError,
    InvalidFieldError,
    PayloadTooLargeError,
    SchemaError,
    UnknownKeyError,
    UnknownVersionError,
    WrongTypeError,
)
from schemas.keys import (
    KEYS,
    KeySpec,
    ResolvedKey,
    all_keys_for,
    joint_fields,
    key_for,
    message_type_for,
    resolve,
    spec_for,
    subscription_for,
)
from schemas.registry import MESSAGE_TYPES, message_class, type_name
from schemas.robot import JointState, TcpState, TorqueCommand, Wrench
from schemas.sim import SimGroundTruth
from schemas.supervision import ControllerMode, NodeStats, SafetyEvent
from schemas.teleop import Buttons, HapticFeedback, OperatorCommand

__all__ = [
    "KEYS",
    "MAX_JOINTS",
    "MAX_PAYLOAD_BYTES",
    "MESSAGE_TYPES",
    "QUATERNION_NORM_TOL",
    "SCHEMA_VERSION",
    "Buttons",
    "ConstraintEstimate",
    "ControllerMode",
    "DecodeError",
    "HapticFeedback",
    "InvalidFieldError",
    "JointState",
    "KeySpec",
    "Message",
    "NodeStats",
    "OperatorCommand",
    "PayloadTooLargeError",
    "Pose",
    "ResolvedKey",
    "SafetyEvent",
    "SchemaError",
    "Setpoint",
    "SimGroundTruth",
    "TcpState",
    "TorqueCommand",
    "Uncertainty",
    "UnknownKeyError",
    "UnknownVersionError",
    "WrongTypeError",
    "Wrench",
    "all_keys_for",
    "decode",
    "decode_as",
    "encode",
    "joint_fields",
    "key_for",
    "message_class",
    "message_type_for",
    "resolve",
    "spec_for",
    "subscription_for",
    "type_name",
    "vec",
]
