"""The list of wire message types and lookup by their `type` discriminator."""

from __future__ import annotations

from schemas.base import Message
from schemas.constraint import ConstraintEstimate, Setpoint
from schemas.robot import JointState, TcpState, TorqueCommand, Wrench
from schemas.sim import SimGroundTruth
from schemas.supervision import ControllerMode, NodeStats, SafetyEvent
from schemas.teleop import HapticFeedback, OperatorCommand

MESSAGE_TYPES: tuple[type[Message], ...] = (
    JointState,
    Wrench,
    TcpState,
    TorqueCommand,
    OperatorCommand,
    HapticFeedback,
    Setpoint,
    ConstraintEstimate,
    ControllerMode,
    SafetyEvent,
    SimGroundTruth,
    NodeStats,
)


def type_name(cls: type[Message]) -> str:
    """The `type` discriminator of a message class, e.g. ``"joint_state"``."""
    default = cls.model_fields["type"].default
    if not isinstance(default, str):
        raise TypeError(f"{cls.__name__} has no literal `type` default")
    return default


BY_TYPE_NAME: dict[str, type[Message]] = {type_name(c): c for c in MESSAGE_TYPES}


def message_class(name: str) -> type[Message]:
    """The message class whose discriminator is `name`."""
    try:
        return BY_TYPE_NAME[name]
    except KeyError:
        raise KeyError(f"unknown message type {name!r}; known: {sorted(BY_TYPE_NAME)}") from None
