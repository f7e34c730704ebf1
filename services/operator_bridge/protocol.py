"""Operator wire protocol: newline-delimited JSON over TCP (see docs/operator-protocol.md).

This module holds the protocol constants, the typed records of every message and their
encoders. Decoding and validation of device frames lives in `validation.py`; this module
only decodes the (trusted-shape) messages the bridge sends, for clients.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Final

PROTOCOL_VERSION: Final = 1
"""Version carried in every message's `version` field."""

MAX_LINE_BYTES: Final = 1024
"""Longest accepted line, in bytes, newline excluded (a frame is ~220 bytes)."""

NOMINAL_RATE_HZ: Final = 50.0
"""Rate a streamer is expected to send frames at [Hz]."""

FRAME_TYPE: Final = "frame"
HELLO_TYPE: Final = "hello"
REFUSAL_TYPE: Final = "refusal"
HAPTIC_TYPE: Final = "haptic"
REJECT_TYPE: Final = "reject"

SERVER_NAME: Final = "screwrail-operator-bridge"

MAX_HAPTIC_DURATION: Final = 10.0
"""Longest vibration a haptic frame may request [s]."""

MAX_REASON_CHARS: Final = 64
"""Longest reason string in haptic / reject / refusal messages."""


@dataclass(frozen=True, slots=True)
class Buttons:
    """Button levels of one device frame (True = pressed / held).

    enable: dead-man switch; motion passes only while held.
    clutch: held = device decoupled (reposition the hand); release re-anchors.
    identify: each press (rising edge) toggles identification start / stop.
    constrain: each press (rising edge) toggles constrained / unconstrained mode.
    """

    enable: bool = False
    clutch: bool = False
    identify: bool = False
    constrain: bool = False


BUTTON_NAMES: Final = ("enable", "clutch", "identify", "constrain")


@dataclass(frozen=True, slots=True)
class DeviceFrame:
    """One validated controller sample, device (tracking-space) frame.

    seq: sender's sequence number (strictly increasing per connection).
    t_device: device timestamp [s] (sender's clock; strictly increasing per connection).
    position: (3,) controller position in the device frame [m].
    quat_xyzw: (4,) unit quaternion, orientation of the controller in the device frame.
    buttons: button levels.
    """

    seq: int
    t_device: float
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    buttons: Buttons


@dataclass(frozen=True, slots=True)
class HapticFrame:
    """Vibration request sent by the bridge to the client.

    strength: 0..1 (fraction of the device's maximum amplitude).
    duration: [s], 0..MAX_HAPTIC_DURATION.
    reason: short machine-readable cause, e.g. "wrench_warning".
    seq: bridge's haptic sequence number.
    """

    strength: float
    duration: float
    reason: str
    seq: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.strength) and 0.0 <= self.strength <= 1.0):
            raise ValueError(f"haptic strength must be in [0, 1], got {self.strength!r}")
        if not (math.isfinite(self.duration) and 0.0 <= self.duration <= MAX_HAPTIC_DURATION):
            raise ValueError(
                f"haptic duration must be in [0, {MAX_HAPTIC_DURATION}] s, got {self.duration!r}"
            )
        if not self.reason or len(self.reason) > MAX_REASON_CHARS:
            raise ValueError(
                f"haptic reason must be 1..{MAX_REASON_CHARS} chars, got {self.reason!r}"
            )


@dataclass(frozen=True, slots=True)
class Hello:
    """First line the bridge sends to an accepted client."""

    server: str = SERVER_NAME
    version: int = PROTOCOL_VERSION
    max_line_bytes: int = MAX_LINE_BYTES
    rate_hz: float = NOMINAL_RATE_HZ
    stale_after: float = 0.2


@dataclass(frozen=True, slots=True)
class Refusal:
    """Sent to a client the bridge will not serve; the bridge then closes the socket."""

    reason: str
    message: str


@dataclass(frozen=True, slots=True)
class RejectNotice:
    """Tells the client a frame of its was rejected (rate-limited per reason)."""

    reason: str
    seq: int | None
    count: int


ServerMessage = Hello | Refusal | HapticFrame | RejectNotice


def _line(obj: dict[str, Any]) -> bytes:
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode()


def encode_frame(frame: DeviceFrame) -> bytes:
    """Encode a device frame as one protocol line (what a streamer sends)."""
    b = frame.buttons
    return _line(
        {
            "type": FRAME_TYPE,
            "version": PROTOCOL_VERSION,
            "seq": frame.seq,
            "t": frame.t_device,
            "pos": list(frame.position),
            "quat": list(frame.quat_xyzw),
            "buttons": {
                "enable": b.enable,
                "clutch": b.clutch,
                "identify": b.identify,
                "constrain": b.constrain,
            },
        }
    )


def encode_server_message(msg: ServerMessage) -> bytes:
    """Encode a bridge → client message as one protocol line."""
    if isinstance(msg, Hello):
        return _line(
            {
                "type": HELLO_TYPE,
                "version": msg.version,
                "server": msg.server,
                "max_line_bytes": msg.max_line_bytes,
                "rate_hz": msg.rate_hz,
                "stale_after": msg.stale_after,
            }
        )
    if isinstance(msg, Refusal):
        return _line(
            {
                "type": REFUSAL_TYPE,
                "version": PROTOCOL_VERSION,
                "reason": msg.reason,
                "message": msg.message,
            }
        )
    if isinstance(msg, HapticFrame):
        return _line(
            {
                "type": HAPTIC_TYPE,
                "version": PROTOCOL_VERSION,
                "seq": msg.seq,
                "strength": msg.strength,
                "duration": msg.duration,
                "reason": msg.reason,
            }
        )
    return _line(
        {
            "type": REJECT_TYPE,
            "version": PROTOCOL_VERSION,
            "reason": msg.reason,
            "seq": msg.seq,
            "count": msg.count,
        }
    )


class ProtocolError(ValueError):
    """A bridge → client line that does not decode (client side)."""


def decode_server_message(line: bytes | str) -> ServerMessage:
    """Decode one bridge → client line (client side). Raises ProtocolError with context."""
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"server line is not JSON: {line[:80]!r}") from exc
    if not isinstance(obj, dict):
        raise ProtocolError(f"server line is not an object: {line[:80]!r}")
    kind = obj.get("type")
    if obj.get("version") != PROTOCOL_VERSION:
        raise ProtocolError(
            f"server speaks version {obj.get('version')!r}, this client {PROTOCOL_VERSION}"
        )
    try:
        if kind == HELLO_TYPE:
            return Hello(
                server=str(obj["server"]),
                version=int(obj["version"]),
                max_line_bytes=int(obj["max_line_bytes"]),
                rate_hz=float(obj["rate_hz"]),
                stale_after=float(obj["stale_after"]),
            )
        if kind == REFUSAL_TYPE:
            return Refusal(reason=str(obj["reason"]), message=str(obj["message"]))
        if kind == HAPTIC_TYPE:
            return HapticFrame(
                strength=float(obj["strength"]),
                duration=float(obj["duration"]),
                reason=str(obj["reason"]),
                seq=int(obj["seq"]),
            )
        if kind == REJECT_TYPE:
            seq = obj["seq"]
            return RejectNotice(
                reason=str(obj["reason"]),
                seq=None if seq is None else int(seq),
                count=int(obj["count"]),
            )
    except (KeyError, TypeError, ValueError) as exc:
        raise ProtocolError(f"malformed {kind!r} message: {exc}") from exc
    raise ProtocolError(
        f"unknown server message type {kind!r}; expected one of "
        f"{(HELLO_TYPE, REFUSAL_TYPE, HAPTIC_TYPE, REJECT_TYPE)}"
    )
