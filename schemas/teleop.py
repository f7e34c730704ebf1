"""Messages between the operator bridge and the rest: operator command, haptic feedback."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import Message, Pose, SeqNo, WireModel
from schemas.limits import HapticDurationS, HapticStrength


class Buttons(WireModel):
    """Button state of one operator command, as levels.

    `enable` and `clutch` are the device's buttons as held; `identify` and `constrained` are
    the modes the operator has requested (the bridge toggles them on each device press).
    """

    enable: bool = Field(
        description="Dead-man / enable switch held; false means the robot must not follow the pose."
    )
    clutch: bool = Field(
        description=(
            "Clutch held: the device moves without moving the robot; on release the bridge "
            "re-anchors at the TCP pose at clutch-in."
        )
    )
    identify: bool = Field(
        description=(
            "Identification requested (toggled by each device press): its rising edge starts "
            "recording a demonstration, its falling edge stops it."
        )
    )
    constrained: bool = Field(
        description=(
            "Constrained mode requested (toggled by each device press): commands are "
            "reshaped onto the identified constraint."
        )
    )


class OperatorCommand(Message):
    """Absolute desired TCP pose from the operator, 50 Hz, from the operator bridge."""

    type: Literal["operator_command"] = "operator_command"
    pose: Pose = Field(description="Desired TCP pose in the robot base frame (absolute).")
    buttons: Buttons
    stale: bool = Field(
        description=(
            "True when the bridge's device input is older than its freshness limit; a stale "
            "command never produces motion."
        )
    )
    device_seq: SeqNo = Field(
        description="Sequence number of the device sample (from the TCP client) this carries."
    )


HapticReason = Literal[
    "wrench_warning",
    "protective_stop",
    "fault",
    "identification_started",
    "identification_done",
    "other",
]


class HapticFeedback(Message):
    """A vibration request for the operator device (forwarded by the bridge to the client)."""

    type: Literal["haptic_feedback"] = "haptic_feedback"
    strength: HapticStrength = Field(description="Vibration strength, 0..1 (1 = maximum).")
    duration_s: HapticDurationS = Field(description="Vibration duration [s].")
    reason: HapticReason = Field(description="Why the operator is being alerted.")
