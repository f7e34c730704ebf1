"""Device-frame parsing and validation (pure: bytes in, DeviceFrame or Rejection out).

Every malformed input yields a `Rejection` with a stable `reason` string (the counter key)
and a human-readable `detail`; no exception escapes `parse_frame_line` or
`FrameValidator.check`. A rejected frame never reaches the mapping core, so it never moves
anything.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, Final

from services.operator_bridge.protocol import (
    BUTTON_NAMES,
    FRAME_TYPE,
    MAX_LINE_BYTES,
    PROTOCOL_VERSION,
    Buttons,
    DeviceFrame,
)

# Stable rejection reasons (counter keys; documented in docs/operator-protocol.md).
LINE_TOO_LONG: Final = "line_too_long"
NOT_UTF8: Final = "not_utf8"
BAD_JSON: Final = "bad_json"
NOT_OBJECT: Final = "not_object"
MISSING_FIELD: Final = "missing_field"
UNKNOWN_TYPE: Final = "unknown_type"
UNSUPPORTED_VERSION: Final = "unsupported_version"
BAD_FIELD: Final = "bad_field"
NON_FINITE: Final = "non_finite"
OUT_OF_RANGE: Final = "out_of_range"
NON_UNIT_QUATERNION: Final = "non_unit_quaternion"
TIME_BACKWARDS: Final = "time_backwards"
SEQ_NOT_INCREASING: Final = "seq_not_increasing"

REJECTION_REASONS: Final = (
    LINE_TOO_LONG,
    NOT_UTF8,
    BAD_JSON,
    NOT_OBJECT,
    MISSING_FIELD,
    UNKNOWN_TYPE,
    UNSUPPORTED_VERSION,
    BAD_FIELD,
    NON_FINITE,
    OUT_OF_RANGE,
    NON_UNIT_QUATERNION,
    TIME_BACKWARDS,
    SEQ_NOT_INCREASING,
)

_MAX_SEQ: Final = 2**63 - 1


@dataclass(frozen=True, slots=True)
class FrameLimits:
    """Acceptance limits for device frames.

    max_line_bytes: longest line, newline excluded [bytes].
    max_abs_position: bound on each position component [m] (tracking volumes are small).
    quat_norm_tol: accepted | ||q|| - 1 |; accepted quaternions are then normalised.
    """

    max_line_bytes: int = MAX_LINE_BYTES
    max_abs_position: float = 10.0
    quat_norm_tol: float = 1e-3


@dataclass(frozen=True, slots=True)
class Rejection:
    """Why a line was not accepted. `reason` is one of REJECTION_REASONS."""

    reason: str
    detail: str
    seq: int | None = None


class _Reject(Exception):  # noqa: N818 - internal control flow only, never escapes
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


def _field(obj: dict[str, Any], name: str, path: str = "") -> Any:
    if name not in obj:
        raise _Reject(MISSING_FIELD, f"missing field '{path}{name}'")
    return obj[name]


def _number(value: Any, name: str) -> float:
    # bool is an int subclass: reject it explicitly.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Reject(BAD_FIELD, f"'{name}' must be a number, got {type(value).__name__}")
    try:
        x = float(value)
    except OverflowError as exc:  # int too large for a float
        raise _Reject(OUT_OF_RANGE, f"'{name}' too large") from exc
    if not math.isfinite(x):
        raise _Reject(NON_FINITE, f"'{name}' is {x}")
    return x


def _vector(value: Any, name: str, n: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        shape = len(value) if isinstance(value, list) else type(value).__name__
        raise _Reject(BAD_FIELD, f"'{name}' must be a list of {n} numbers, got {shape}")
    return tuple(_number(v, f"{name}[{i}]") for i, v in enumerate(value))


def _decode(line: bytes, limits: FrameLimits) -> DeviceFrame:
    if len(line) > limits.max_line_bytes:
        raise _Reject(LINE_TOO_LONG, f"{len(line)} bytes > {limits.max_line_bytes}")
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _Reject(NOT_UTF8, f"invalid UTF-8 at byte {exc.start}") from exc
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise _Reject(BAD_JSON, f"{type(exc).__name__}: {str(exc)[:80]}") from exc
    if not isinstance(obj, dict):
        raise _Reject(NOT_OBJECT, f"top level is {type(obj).__name__}, expected object")
    kind = _field(obj, "type")
    if kind != FRAME_TYPE:
        raise _Reject(UNKNOWN_TYPE, f"type {str(kind)[:32]!r}; expected {FRAME_TYPE!r}")
    version = _field(obj, "version")
    if isinstance(version, bool) or version != PROTOCOL_VERSION:
        raise _Reject(
            UNSUPPORTED_VERSION, f"version {str(version)[:16]!r}; supported: {PROTOCOL_VERSION}"
        )
    seq = _field(obj, "seq")
    if isinstance(seq, bool) or not isinstance(seq, int):
        raise _Reject(BAD_FIELD, f"'seq' must be an integer, got {type(seq).__name__}")
    if not 0 <= seq <= _MAX_SEQ:
        raise _Reject(OUT_OF_RANGE, f"'seq' {seq} outside [0, 2^63-1]")
    t = _number(_field(obj, "t"), "t")
    pos = _vector(_field(obj, "pos"), "pos", 3)
    if max(abs(c) for c in pos) > limits.max_abs_position:
        raise _Reject(OUT_OF_RANGE, f"'pos' {pos} beyond ±{limits.max_abs_position} m")
    quat = _vector(_field(obj, "quat"), "quat", 4)
    norm = math.sqrt(sum(c * c for c in quat))
    if abs(norm - 1.0) > limits.quat_norm_tol:
        raise _Reject(
            NON_UNIT_QUATERNION, f"|quat| = {norm:.6g}, tolerance {limits.quat_norm_tol}"
        )
    buttons_obj = _field(obj, "buttons")
    if not isinstance(buttons_obj, dict):
        raise _Reject(BAD_FIELD, "'buttons' must be an object")
    levels: dict[str, bool] = {}
    for name in BUTTON_NAMES:
        level = _field(buttons_obj, name, "buttons.")
        if not isinstance(level, bool):
            raise _Reject(BAD_FIELD, f"'buttons.{name}' must be true/false")
        levels[name] = level
    qx, qy, qz, qw = (c / norm for c in quat)
    return DeviceFrame(
        seq=seq,
        t_device=t,
        position=(pos[0], pos[1], pos[2]),
        quat_xyzw=(qx, qy, qz, qw),
        buttons=Buttons(**levels),
    )


def _seq_hint(line: bytes) -> int | None:
    """Best-effort sequence number of a rejected line (for the client notice)."""
    try:
        obj = json.loads(line)
        seq = obj.get("seq") if isinstance(obj, dict) else None
        return seq if isinstance(seq, int) and not isinstance(seq, bool) else None
    except Exception:  # noqa: BLE001 - a hint only; the line is already rejected
        return None


def parse_frame_line(line: bytes, limits: FrameLimits = FrameLimits()) -> DeviceFrame | Rejection:
    """Decode one line (newline stripped) into a DeviceFrame, or say why not. Never raises."""
    try:
        return _decode(line, limits)
    except _Reject as rej:
        seq = None if rej.reason in (LINE_TOO_LONG, NOT_UTF8, BAD_JSON) else _seq_hint(line)
        return Rejection(rej.reason, rej.detail, seq)
    except Exception as exc:  # noqa: BLE001 - defence in depth: nothing escapes
        return Rejection(BAD_JSON, f"unexpected {type(exc).__name__}: {str(exc)[:80]}")


class FrameValidator:
    """Per-connection validation: stateless checks plus strictly increasing seq and time.

    A rejected frame does not update the seq/time state. `reset()` at each new connection.
    Counts rejections by reason (`rejected`), accepted frames and sequence gaps.
    """

    def __init__(self, limits: FrameLimits = FrameLimits()) -> None:
        self.limits = limits
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.seq_gaps = 0
        self._last_seq: int | None = None
        self._last_t: float | None = None

    def reset(self) -> None:
        """Forget seq/time history (new connection); counters are kept."""
        self._last_seq = None
        self._last_t = None

    def check(self, line: bytes) -> DeviceFrame | Rejection:
        """Validate one line (newline stripped). Never raises."""
        result = parse_frame_line(line, self.limits)
        if isinstance(result, DeviceFrame):
            result = self._check_order(result)
        if isinstance(result, Rejection):
            self.rejected[result.reason] += 1
        else:
            self.accepted += 1
        return result

    def reject_oversized(self, n_bytes: int) -> Rejection:
        """Count a line the transport discarded for length (it never had the whole line)."""
        rej = Rejection(LINE_TOO_LONG, f"{n_bytes}+ bytes > {self.limits.max_line_bytes}")
        self.rejected[rej.reason] += 1
        return rej

    def _check_order(self, frame: DeviceFrame) -> DeviceFrame | Rejection:
        if self._last_seq is not None and frame.seq <= self._last_seq:
            return Rejection(
                SEQ_NOT_INCREASING, f"seq {frame.seq} after {self._last_seq}", frame.seq
            )
        if self._last_t is not None and frame.t_device <= self._last_t:
            return Rejection(
                TIME_BACKWARDS, f"t {frame.t_device!r} after {self._last_t!r}", frame.seq
            )
        if self._last_seq is not None and frame.seq > self._last_seq + 1:
            self.seq_gaps += 1
        self._last_seq = frame.seq
        self._last_t = frame.t_device
        return frame
