"""The demo's operator in real time (`--clock realtime`): the operator bridge's
50 Hz streaming client (services/operator_bridge/emulated_client.py) records; a 50 Hz
wall-clock player replays the same frames."""

from __future__ import annotations

import logging
import threading
import time

from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.emulated_client import (
    EMULATOR_MAPPING,
    EmulatedOperatorClient,
    device_frame_for,
)
from services.operator_bridge.emulated_operator import EmulatedOperator
from services.operator_bridge.protocol import DeviceFrame

log = logging.getLogger(__name__)

RATE_HZ = 50.0


class RealtimeRecording:
    """Streams `operator` at 50 Hz of wall time; `frames()` = what was sent, by seq."""

    def __init__(self, operator: EmulatedOperator, address: tuple[str, int]) -> None:
        self.operator = operator
        self.client = EmulatedOperatorClient(operator, address, rate_hz=RATE_HZ)

    def start(self) -> None:
        self.client.start(max_time=1e9)

    def stop(self) -> None:
        self.client.stop()
        self.client.join(5.0)

    def frames(self) -> dict[int, DeviceFrame]:
        return {k: device_frame_for(s, k, self.client.anchor, EMULATOR_MAPPING)
                for k, s in enumerate(list(self.client.samples))}


class RealtimeReplay:
    """Sends recorded frames in order at 50 Hz of wall time, then holds the last one."""

    def __init__(self, frames: dict[int, DeviceFrame], address: tuple[str, int]) -> None:
        self.frames = [frames[k] for k in sorted(frames)]
        self.address = address
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="demo-replay", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def _run(self) -> None:
        client = ProtocolClient(self.address)
        try:
            client.handshake()
            t0 = time.monotonic()
            k = 0
            last = self.frames[-1]
            while not self._stop.is_set():
                fr = self.frames[k] if k < len(self.frames) else DeviceFrame(
                    k, last.t_device + (k - len(self.frames) + 1) / RATE_HZ, last.position,
                    last.quat_xyzw, last.buttons)
                client.send_frame(fr)
                self.sent += 1
                k += 1
                self._stop.wait(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
        except OSError as exc:
            log.warning("replay ended: %s", exc)
        finally:
            client.close()
