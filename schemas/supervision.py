"""Supervision messages: controller mode, safety events, per-node statistics."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from schemas.base import CLOSED_MAPPING, Label, Message, ServiceName
from schemas.limits import COUNT_MAX, EventValue

ModeName = Literal["N1", "N2", "N3", "N4", "C1", "C2", "C3", "C4", "IDENT", "hold"]

SafetyEventKind = Literal[
    "haptic_warning",
    "protective_stop",
    "watchdog_trip",
    "fault",
    "recovered",
    "re_enabled",
]

NonNegInt = Annotated[int, Field(ge=0, le=COUNT_MAX)]


class ControllerMode(Message):
    """Which control law runs (paper section IV: N1–N4 free motion, C1–C4 interaction)."""

    type: Literal["controller_mode"] = "controller_mode"
    mode: ModeName = Field(
        description=(
            "N1 task PD, N2 + virtual fixture, N3 Lie control + projection, N4 = N3 + bounded "
            "energy flow; C1 admittance, C2 + VF, C3 modified admittance, C4 proposed; "
            "IDENT = C3 with the identification gains of eq. 24; hold = safe hold."
        )
    )
    enabled: bool = Field(description="True when the robot may move (re-enable after a trip).")
    requested_by: Label = Field(
        description="Who asked for this mode (a service name or an operator/user id)."
    )


class SafetyEvent(Message):
    """A safety-relevant event; every trip is reported, never hidden."""

    type: Literal["safety_event"] = "safety_event"
    kind: SafetyEventKind
    source: ServiceName = Field(description="Service that raised the event.")
    detail: str = Field(max_length=1024, description="Human-readable explanation.")
    values: dict[Label, EventValue] = Field(
        max_length=32,
        json_schema_extra=CLOSED_MAPPING,
        description=(
            "Named values behind the event in SI units, e.g. {'force_norm_N': 31.2, "
            "'moment_norm_Nm': 4.0, 'steps_without_command': 20}."
        ),
    )


class NodeStats(Message):
    """Counters a node publishes periodically (rejected payloads by reason, late commands)."""

    type: Literal["node_stats"] = "node_stats"
    service: ServiceName = Field(description="The publishing service; equals the key's {service}.")
    counters: dict[Label, NonNegInt] = Field(
        max_length=256,
        json_schema_extra=CLOSED_MAPPING,
        description=(
            "Monotonic counters since the node started, e.g. 'rejected.wrong_type', "
            "'late_commands', 'missing_commands'."
        ),
    )
