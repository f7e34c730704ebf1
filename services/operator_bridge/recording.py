"""Record / replay of operator commands and raw device frames (JSON lines; see
docs/operator-protocol.md, "Recordings").

Readers and writers take open text streams (the caller owns the file); `replay_device_frames`
and `CommandPlayer` are pure.
"""

from __future__ import annotations

import bisect
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Final, TextIO

import numpy as np
from numpy.typing import NDArray

import se3
from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig, ModeRequest
from services.operator_bridge.protocol import BUTTON_NAMES, Buttons, DeviceFrame
from services.operator_bridge.validation import FrameLimits, FrameValidator, Rejection

Array = NDArray[np.float64]

RECORDING_TYPE: Final = "recording"
RECORDING_VERSION: Final = 1
ACCEPTED: Final = "accepted"


class RecordingKind(StrEnum):
    OPERATOR_COMMANDS = "operator_commands"
    DEVICE_FRAMES = "device_frames"


class RecordingError(ValueError):
    """A recording that does not parse (file position in the message)."""


@dataclass(frozen=True, slots=True)
class RecordingHeader:
    kind: RecordingKind
    meta: dict[str, Any] = field(default_factory=dict)
    version: int = RECORDING_VERSION


@dataclass(frozen=True, eq=False)
class TcpPoseRecord:
    """The measured TCP pose the bridge was given at receiver time t [s]."""

    t: float
    T_base_tcp: Array


@dataclass(frozen=True, slots=True)
class LineRecord:
    """A raw line from the device at receiver time t [s]; verdict = "accepted" or a reason."""

    t: float
    line: bytes
    verdict: str


@dataclass(frozen=True, slots=True)
class DisconnectRecord:
    t: float


DeviceRecord = TcpPoseRecord | LineRecord | DisconnectRecord


def _dump(stream: TextIO, obj: Mapping[str, Any]) -> None:
    stream.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")


def _pq(T: Array) -> tuple[list[float], list[float]]:
    p, q = se3.pq_from_pose(T)
    return [float(x) for x in p], [float(x) for x in q]


def _pose(obj: Mapping[str, Any]) -> Array:
    return se3.pose_from_pq(np.asarray(obj["pos"], float), np.asarray(obj["quat"], float))


def _write_header(stream: TextIO, kind: RecordingKind, meta: Mapping[str, Any] | None) -> None:
    _dump(
        stream,
        {"type": RECORDING_TYPE, "version": RECORDING_VERSION, "kind": kind.value,
         "meta": dict(meta or {})},
    )


def _read(stream: TextIO, kind: RecordingKind) -> tuple[RecordingHeader, list[dict[str, Any]]]:
    rows: list[dict[str, Any]] = []
    header: RecordingHeader | None = None
    for n, text in enumerate(stream, start=1):
        if not text.strip():
            continue
        try:
            obj = json.loads(text)
        except ValueError as exc:
            raise RecordingError(f"line {n}: not JSON: {exc}") from exc
        if header is None:
            if obj.get("type") != RECORDING_TYPE or obj.get("version") != RECORDING_VERSION:
                raise RecordingError(
                    f"line {n}: expected a recording header (type {RECORDING_TYPE!r}, "
                    f"version {RECORDING_VERSION}), got {text[:80]!r}"
                )
            if obj.get("kind") != kind.value:
                raise RecordingError(f"recording kind {obj.get('kind')!r}; expected {kind.value!r}")
            header = RecordingHeader(kind, dict(obj.get("meta", {})), obj["version"])
            continue
        rows.append(obj)
    if header is None:
        raise RecordingError("empty recording: no header line")
    return header, rows


# ---- operator commands ---------------------------------------------------------------
def command_to_record(cmd: BridgeCommand) -> dict[str, Any]:
    pos, quat = _pq(cmd.T_base_tcp)
    return {
        "t": cmd.t,
        "seq": cmd.seq,
        "device_seq": cmd.device_seq,
        "pos": pos,
        "quat": quat,
        "buttons": {name: getattr(cmd.buttons, name) for name in BUTTON_NAMES},
        "engaged": cmd.engaged,
        "stale": cmd.stale,
        "identifying": cmd.identifying,
        "constrained": cmd.constrained,
        "mode_requests": [m.value for m in cmd.mode_requests],
    }


def command_from_record(obj: Mapping[str, Any]) -> BridgeCommand:
    return BridgeCommand(
        t=float(obj["t"]),
        seq=int(obj["seq"]),
        device_seq=None if obj["device_seq"] is None else int(obj["device_seq"]),
        T_base_tcp=_pose(obj),
        buttons=Buttons(**{name: bool(obj["buttons"][name]) for name in BUTTON_NAMES}),
        engaged=bool(obj["engaged"]),
        stale=bool(obj["stale"]),
        identifying=bool(obj["identifying"]),
        constrained=bool(obj["constrained"]),
        mode_requests=tuple(ModeRequest(m) for m in obj["mode_requests"]),
    )


class CommandWriter:
    """Writes an `operator_commands` recording; usable directly as an on_command callback."""

    def __init__(self, stream: TextIO, meta: Mapping[str, Any] | None = None) -> None:
        self.stream = stream
        self.count = 0
        _write_header(stream, RecordingKind.OPERATOR_COMMANDS, meta)

    def write(self, cmd: BridgeCommand) -> None:
        _dump(self.stream, command_to_record(cmd))
        self.count += 1

    __call__ = write


def read_commands(stream: TextIO) -> tuple[RecordingHeader, list[BridgeCommand]]:
    header, rows = _read(stream, RecordingKind.OPERATOR_COMMANDS)
    try:
        return header, [command_from_record(r) for r in rows]
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordingError(f"malformed command record: {exc!r}") from exc


class CommandPlayer:
    """Zero-order hold over recorded commands (pure): the latest command with t' <= t."""

    def __init__(self, commands: Sequence[BridgeCommand]) -> None:
        self.commands = sorted(commands, key=lambda c: c.t)
        self._times = [c.t for c in self.commands]

    def at(self, t: float) -> BridgeCommand | None:
        i = bisect.bisect_right(self._times, t)
        return self.commands[i - 1] if i else None

    @property
    def t_end(self) -> float:
        return self._times[-1] if self._times else 0.0


# ---- raw device frames ---------------------------------------------------------------
class DeviceFrameWriter:
    """Writes a `device_frames` recording; plugs into BridgeServer(recorder=...).

    TCP poses arrive at up to 1 kHz but only matter at a clutch-in: the latest one is
    written (once) just before the next line or disconnect record, which replays the same.
    """

    def __init__(self, stream: TextIO, meta: Mapping[str, Any] | None = None) -> None:
        self.stream = stream
        self.lines = 0
        self._pending: TcpPoseRecord | None = None
        _write_header(stream, RecordingKind.DEVICE_FRAMES, meta)

    def on_tcp_pose(self, t: float, T_base_tcp: Array) -> None:
        self._pending = TcpPoseRecord(t, np.array(T_base_tcp, dtype=np.float64))

    def on_line(self, t: float, line: bytes, result: DeviceFrame | Rejection) -> None:
        self._flush()
        verdict = ACCEPTED if isinstance(result, DeviceFrame) else result.reason
        text = line.decode("utf-8", errors="surrogateescape")
        _dump(self.stream, {"rec": "line", "t": t, "line": text, "verdict": verdict})
        self.lines += 1

    def on_disconnect(self, t: float) -> None:
        self._flush()
        _dump(self.stream, {"rec": "disconnect", "t": t})

    def _flush(self) -> None:
        if self._pending is not None:
            pos, quat = _pq(self._pending.T_base_tcp)
            _dump(self.stream, {"rec": "tcp_pose", "t": self._pending.t, "pos": pos, "quat": quat})
            self._pending = None


def read_device_frames(stream: TextIO) -> tuple[RecordingHeader, list[DeviceRecord]]:
    header, rows = _read(stream, RecordingKind.DEVICE_FRAMES)
    out: list[DeviceRecord] = []
    try:
        for r in rows:
            kind = r["rec"]
            if kind == "tcp_pose":
                out.append(TcpPoseRecord(float(r["t"]), _pose(r)))
            elif kind == "line":
                raw = str(r["line"]).encode("utf-8", errors="surrogateescape")
                out.append(LineRecord(float(r["t"]), raw, str(r["verdict"])))
            elif kind == "disconnect":
                out.append(DisconnectRecord(float(r["t"])))
            else:
                raise RecordingError(f"unknown record {kind!r}; expected tcp_pose/line/disconnect")
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordingError(f"malformed device record: {exc!r}") from exc
    return header, out


def replay_device_frames(
    records: Iterable[DeviceRecord],
    config: MappingConfig | None = None,
    limits: FrameLimits | None = None,
) -> list[BridgeCommand]:
    """Re-run validation and mapping over a device recording (pure).

    Reproduces the commands the bridge emitted for frames and disconnects; stale commands
    from the bridge's periodic staleness poll are not reproduced (their times are not
    recorded; the commands recording has them). Command seq numbers therefore differ
    from the live run's once a poll emitted; compare by device_seq.
    """
    validator = FrameValidator(limits or FrameLimits())
    mapper = ClutchMapper(config or MappingConfig())
    out: list[BridgeCommand] = []
    for rec in records:
        if isinstance(rec, TcpPoseRecord):
            mapper.update_tcp_pose(rec.T_base_tcp, rec.t)
        elif isinstance(rec, LineRecord):
            result = validator.check(rec.line)
            if isinstance(result, DeviceFrame):
                cmd = mapper.on_frame(result, rec.t)
                if cmd is not None:
                    out.append(cmd)
        else:
            validator.reset()
            cmd = mapper.disconnect(rec.t)
            if cmd is not None:
                out.append(cmd)
    return out
