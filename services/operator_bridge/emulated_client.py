"""The emulated operator as a TCP client of the operator protocol (node level: socket, threads).

The operator core produces desired TCP poses in the base frame; `device_frame_for` turns
them into the device frames a real controller would send, through the inverse of the
bridge's mapping with the anchor the bridge will latch at clutch-in (the device's home pose,
and the task's start pose, where the robot is when the operator grabs the dead-man). If the
robot is elsewhere at clutch-in the commands are offset by the difference — as for a
person, who would correct by eye; the emulated operator does not.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

import se3
from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.emulated_operator import OperatorSample
from services.operator_bridge.mapping import (
    R_Z_UP_FROM_Y_UP,
    Anchor,
    MappingConfig,
    device_pose_for_tcp,
)
from services.operator_bridge.protocol import (
    DeviceFrame,
    HapticFrame,
    ProtocolError,
    RejectNotice,
)
from services.operator_bridge.tasks import TaskParams

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

DEVICE_HOME: Array = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.1], [0.0, 0.0, 1.0, -0.3], [0.0, 0.0, 0.0, 1.0]]
)
"""Controller pose at clutch-in in a Y-up tracking space: hand 1.1 m up, 0.3 m ahead."""

EMULATOR_MAPPING = MappingConfig(R_base_device=R_Z_UP_FROM_Y_UP)


def device_frame_for(
    sample: OperatorSample,
    seq: int,
    anchor: Anchor,
    config: MappingConfig,
    t_device: float | None = None,
) -> DeviceFrame:
    """The device frame that makes the bridge command `sample.T_base_tcp` (pure)."""
    T_dev = device_pose_for_tcp(sample.T_base_tcp, anchor, config)
    p = T_dev[:3, 3]
    q = se3.matrix_to_quat(T_dev[:3, :3])
    return DeviceFrame(
        seq=seq,
        t_device=sample.t if t_device is None else t_device,
        position=(float(p[0]), float(p[1]), float(p[2])),
        quat_xyzw=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        buttons=sample.buttons,
    )


class StreamedOperator(Protocol):
    """What the client streams: an `EmulatedOperator`, or a sequence of them (a whole task)."""

    @property
    def task(self) -> TaskParams: ...  # the first task: its start pose is the clutch anchor
    @property
    def finished(self) -> bool: ...
    @property
    def haptics_received(self) -> int: ...
    @property
    def haptic_stops(self) -> int: ...
    def step(self, t: float) -> OperatorSample: ...
    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None: ...


@dataclass(frozen=True, slots=True)
class EmulatedRunStats:
    """What one run of the client did."""

    frames_sent: int
    haptics_received: int
    haptic_stops: int
    rejects_reported: int
    finished: bool


class EmulatedOperatorClient:
    """Streams an EmulatedOperator to a bridge at `rate_hz` of simulated time.

    speedup=1 sends on wall-clock deadlines like a real 50 Hz device; speedup=k runs k times
    faster than real time; speedup=None sends as fast as the socket allows. Haptic frames
    from the bridge reach `operator.on_haptic` at the simulated time of the latest frame
    sent. Threads live here, not in the core.

    One client is one connection. To reconnect with the same operator core (whose clock
    only goes forward), start the next client at `next_tick` of the last one, or at the
    tick the wall clock has reached since the first one's `wall_origin` (`resume_tick`):
    frame k is sent at simulated time k / rate_hz with seq k, so seq and t keep increasing
    across connections.
    """

    def __init__(
        self,
        operator: StreamedOperator,
        address: tuple[str, int],
        mapping: MappingConfig = EMULATOR_MAPPING,
        *,
        T_device_home: Array = DEVICE_HOME,
        rate_hz: float = 50.0,
        speedup: float | None = 1.0,
        tail: float = 0.5,
    ) -> None:
        self.operator = operator
        self.address = address
        self.mapping = mapping
        self.anchor = Anchor(np.array(T_device_home, dtype=np.float64), operator.task.T_start)
        self.rate_hz = rate_hz
        self.speedup = speedup
        self.tail = tail
        self.samples: list[OperatorSample] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t_sim = 0.0
        self._rejects = 0
        self._thread: threading.Thread | None = None
        self._result: EmulatedRunStats | None = None
        self.error: BaseException | None = None  # what ended a `start()`ed run, if it raised
        self.wall_origin: float | None = None  # wall time [s] of tick 0 (set by `run`)
        self.next_tick = 0  # tick of the next frame to send (= frames sent + start_tick)

    def run(self, max_time: float = 120.0, start_tick: int = 0,
            wall_origin: float | None = None) -> EmulatedRunStats:
        """Connect, stream until the operator finished (+ tail) or max_time [s, simulated].

        start_tick: first frame's tick (seq; simulated time start_tick / rate_hz).
        wall_origin: wall time [s] (time.monotonic) of tick 0; default: now minus the
            start tick's time, so the first frame goes out at once.
        """
        self.next_tick = start_tick
        client = ProtocolClient(self.address)
        try:
            hello = client.handshake()
            log.info("emulated operator connected to %s (from tick %d)", hello.server,
                     start_tick)
            reader = threading.Thread(
                target=self._read_loop, args=(client,), name="emulated-operator-rx", daemon=True
            )
            reader.start()
            sent = self._send_loop(client, max_time, start_tick, wall_origin)
        finally:
            self._stop.set()
            client.close()
        with self._lock:
            op = self.operator
            return EmulatedRunStats(sent, op.haptics_received, op.haptic_stops, self._rejects,
                                    op.finished)

    def resume_tick(self, now: float | None = None) -> int:
        """Tick a next connection starts at: past every frame sent, and at the wall clock's
        tick since `wall_origin` (the operator's time ran on while disconnected)."""
        if self.wall_origin is None or self.speedup is None:
            return self.next_tick
        now = time.monotonic() if now is None else now
        elapsed = (now - self.wall_origin) * self.speedup * self.rate_hz
        return max(self.next_tick, math.ceil(elapsed))

    def start(self, max_time: float = 120.0, start_tick: int = 0,
              wall_origin: float | None = None) -> EmulatedOperatorClient:
        """Run in a background thread; `join()` returns the stats (None if it raised: the
        exception is in `error`)."""

        def target() -> None:
            try:
                self._result = self.run(max_time, start_tick, wall_origin)
            except Exception as exc:  # noqa: BLE001 - reported to whoever joins
                self.error = exc
                log.warning("emulated operator connection failed: %s", exc)

        self._thread = threading.Thread(target=target, name="emulated-operator", daemon=True)
        self._thread.start()
        return self

    def join(self, timeout: float | None = None) -> EmulatedRunStats | None:
        if self._thread is not None:
            self._thread.join(timeout)
        return self._result

    @property
    def running(self) -> bool:
        """The `start()`ed thread is still streaming."""
        return self._thread is not None and self._thread.is_alive()

    def stop(self) -> None:
        self._stop.set()

    def _send_loop(self, client: ProtocolClient, max_time: float, start_tick: int = 0,
                   wall_origin: float | None = None) -> int:
        dt = 1.0 / self.rate_hz
        k = start_tick
        if wall_origin is None:
            wall_origin = time.monotonic() - (
                0.0 if self.speedup is None else k * dt / self.speedup)
        self.wall_origin = wall0 = wall_origin
        t_finished: float | None = None
        while not self._stop.is_set():
            t = k * dt
            if t > max_time or (t_finished is not None and t >= t_finished + self.tail):
                break
            with self._lock:
                sample = self.operator.step(t)
                self._t_sim = t
                if t_finished is None and self.operator.finished:
                    t_finished = t
            self.samples.append(sample)
            try:
                client.send_frame(device_frame_for(sample, k, self.anchor, self.mapping))
            except OSError as exc:
                log.warning("emulated operator: send failed at t=%.3f s: %s", t, exc)
                break
            k += 1
            self.next_tick = k
            if self.speedup is not None:
                delay = wall0 + k * dt / self.speedup - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
        return k - start_tick

    def _read_loop(self, client: ProtocolClient) -> None:
        while not self._stop.is_set():
            try:
                msg = client.recv_message()
            except ProtocolError as exc:  # e.g. a message type added later: ignore it
                log.debug("ignoring bridge line: %s", exc)
                continue
            except OSError:  # incl. ConnectionError: the bridge went away
                return
            if isinstance(msg, HapticFrame):
                with self._lock:
                    self.operator.on_haptic(self._t_sim, msg.strength, msg.reason)
            elif isinstance(msg, RejectNotice):
                self._rejects += 1
                log.warning("bridge rejected our frame %s: %s", msg.seq, msg.reason)
