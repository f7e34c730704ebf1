"""The demo's operator: the runtime's lock-step operator client, recording or replaying.

`RecordingClient` is `LockstepOperatorClient` (screwrail/runtime/emulated_operator.py) with a
tap on the device frames it sends: the frames of one run, by tick. `ReplayClient` answers
each clock line of another run with the frame recorded for that tick (the paper records
C4's commands and replays them into C3): the bridge, which latches the same clutch-in anchor
in a fresh stack, maps them to the same OperatorCommands. A replay does not react to haptic
warnings (they are counted). Past the end of the recording the last frame is held.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import replace
from pathlib import Path
from typing import cast

from screwrail.runtime.emulated_operator import (
    CLOCK_TYPE,
    HoldingOperator,
    LockstepOperatorClient,
    OperatorCore,
)
from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.mapping import Anchor
from services.operator_bridge.protocol import (
    HAPTIC_TYPE,
    Buttons,
    DeviceFrame,
    ProtocolError,
)

log = logging.getLogger(__name__)

RECORDING_FORMAT = "screwrail.demo.device_frames"


class _Tap:
    """A ProtocolClient stand-in that keeps every frame it sends."""

    def __init__(self, client: ProtocolClient, frames: dict[int, DeviceFrame]) -> None:
        self.client = client
        self.frames = frames

    def send_frame(self, frame: DeviceFrame) -> None:
        self.frames[frame.seq] = frame
        self.client.send_frame(frame)


class RecordingClient(LockstepOperatorClient):
    """The lock-step operator client, keeping the frames it sends (tick -> frame)."""

    def __init__(self, operator: OperatorCore, address: tuple[str, int], anchor: Anchor) -> None:
        super().__init__(operator, address, anchor)
        self.frames: dict[int, DeviceFrame] = {}

    def on_line(self, client: ProtocolClient, line: bytes) -> None:
        super().on_line(cast(ProtocolClient, _Tap(client, self.frames)), line)


class ReplayClient(LockstepOperatorClient):
    """Answers clock line (tick j, t) with the recorded frame of tick j (seq j, t_device t)."""

    def __init__(
        self, frames: dict[int, DeviceFrame], address: tuple[str, int], anchor: Anchor
    ) -> None:
        super().__init__(HoldingOperator(anchor.T_base_tcp0), address, anchor)
        if not frames:
            raise ValueError("nothing to replay: the recording has no frames")
        self.frames = frames
        self._last_recorded = max(frames)
        self.held_ticks = 0

    def on_line(self, client: ProtocolClient, line: bytes) -> None:
        try:
            obj = json.loads(line)
        except ValueError:
            log.warning("unreadable line from the bridge: %r", line[:80])
            return
        kind = obj.get("type") if isinstance(obj, dict) else None
        if kind == CLOCK_TYPE:
            self.stats.clock_lines += 1
            tick, t = int(obj["tick"]), float(obj["t"])
            if tick <= self._last_tick:
                self.stats.duplicate_ticks += 1
                return
            self._last_tick = tick
            frame = self.frames.get(tick)
            if frame is None:  # past the end: hold the last recorded frame
                self.held_ticks += 1
                frame = replace(self.frames[self._last_recorded], seq=tick, t_device=t)
            client.send_frame(frame)
            self.stats.frames_sent += 1
        elif kind == HAPTIC_TYPE:
            self.stats.haptics += 1


def serve_in_thread(client: LockstepOperatorClient, stop: threading.Event,
                    retry_s: float = 30.0) -> threading.Thread:
    """Run `client.serve(stop)` on a daemon thread, retrying the connection up to retry_s."""

    def body() -> None:
        waited = 0.0
        while not stop.is_set():
            try:
                client.serve(stop)
                return
            except (OSError, ConnectionError, ProtocolError) as exc:
                if waited >= retry_s:
                    log.error("operator bridge at %s:%d unreachable: %s", *client.address, exc)
                    return
                stop.wait(0.2)
                waited += 0.2

    th = threading.Thread(target=body, name="demo-operator", daemon=True)
    th.start()
    return th


def write_frames(path: Path, frames: dict[int, DeviceFrame], meta: dict[str, object]) -> None:
    """The recorded stream as JSON lines (a header, then one frame per tick)."""
    with path.open("w", encoding="utf-8") as f:
        f.write(json.dumps({"format": RECORDING_FORMAT, "version": 1, "meta": meta}) + "\n")
        for tick in sorted(frames):
            fr = frames[tick]
            f.write(json.dumps({
                "seq": fr.seq, "t_device": fr.t_device, "position": list(fr.position),
                "quat_xyzw": list(fr.quat_xyzw),
                "buttons": {"enable": fr.buttons.enable, "clutch": fr.buttons.clutch,
                            "identify": fr.buttons.identify, "constrain": fr.buttons.constrain},
            }) + "\n")


def read_frames(path: Path) -> dict[int, DeviceFrame]:
    """Inverse of `write_frames` (repr-precision JSON floats: exact)."""
    out: dict[int, DeviceFrame] = {}
    with path.open(encoding="utf-8") as f:
        head = json.loads(f.readline())
        if head.get("format") != RECORDING_FORMAT:
            raise ValueError(f"{path}: not a {RECORDING_FORMAT} recording")
        for line in f:
            r = json.loads(line)
            p, q = r["position"], r["quat_xyzw"]
            out[int(r["seq"])] = DeviceFrame(
                int(r["seq"]), float(r["t_device"]), (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]),
                Buttons(**r["buttons"]),
            )
    return out
