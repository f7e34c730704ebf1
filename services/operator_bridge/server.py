"""TCP server of the operator protocol (node level: sockets and threads, no math).

One client at a time. A second client is refused with a `refusal` line while the first is
live; if the first has sent nothing for `takeover_after` seconds (a half-open connection,
a crashed streamer) the newcomer takes over and the old socket is closed. Every line, the
staleness timer and a disconnect go to the device side of the bridge's stage
(`stage.DeviceStage`: validation, clutch mapping, staleness, rate-limited reject notices),
which holds every rule; each command it returns is handed to `on_command`; the transport
that publishes it (Zenoh) is not known here.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from services.operator_bridge.mapping import BridgeCommand, ClutchMapper
from services.operator_bridge.protocol import (
    DeviceFrame,
    HapticFrame,
    Hello,
    Refusal,
    ServerMessage,
    encode_server_message,
)
from services.operator_bridge.stage import DeviceStage
from services.operator_bridge.validation import FrameLimits, Rejection

log = logging.getLogger(__name__)

DEFAULT_PORT = 7450

class DeviceRecorder(Protocol):
    """Receives what the bridge received (e.g. `recording.DeviceFrameWriter`).

    Called on server threads with the server lock held, in arrival order.
    """

    def on_tcp_pose(self, t: float, T_base_tcp: NDArray[np.float64]) -> None: ...

    def on_line(self, t: float, line: bytes, result: DeviceFrame | Rejection) -> None: ...

    def on_disconnect(self, t: float) -> None: ...


@dataclass(frozen=True, slots=True)
class ServerConfig:
    """Server parameters.

    host/port: listening address (loopback by default; port 0 = pick a free port).
    tick_period: [s] between staleness polls (stale commands are emitted at this rate).
    takeover_after: [s] of client silence after which a new client may replace it.
    notice_interval: [s] minimum between reject notices (and warnings) of one reason.
    send_timeout: [s] for writes to the client.
    """

    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    limits: FrameLimits = field(default_factory=FrameLimits)
    tick_period: float = 0.02
    takeover_after: float = 2.0
    notice_interval: float = 1.0
    send_timeout: float = 1.0


@dataclass(frozen=True, slots=True)
class BridgeCounters:
    """Snapshot of the server's counters."""

    connections: int
    refusals: int
    takeovers: int
    disconnects: int
    frames_accepted: int
    rejected: dict[str, int]
    seq_gaps: int
    commands: int
    stale_commands: int
    haptics_sent: int
    haptics_dropped: int
    callback_errors: int
    frames_without_tcp_pose: int
    anchors_refused: int
    clutch_ins: int = 0
    clutch_drops: int = 0

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class _Client:
    def __init__(self, sock: socket.socket, addr: tuple[str, int], now: float) -> None:
        self.sock = sock
        self.addr = addr
        self.last_rx = now
        self.thread: threading.Thread | None = None
        self.send_lock = threading.Lock()

    def name(self) -> str:
        return f"{self.addr[0]}:{self.addr[1]}"


class BridgeServer:
    """Operator-protocol TCP server feeding a ClutchMapper; see module docstring.

    `on_command` runs on a server thread with the server lock held (so commands arrive in
    order); it must be quick. It may call `send_haptic` and `update_tcp_pose`.

    `device`: the device side of a bridge stage that others drive too (the node's); it must
    hold `mapper`. Every call into it is made with `lock` held.
    """

    def __init__(
        self,
        mapper: ClutchMapper,
        on_command: Callable[[BridgeCommand], None],
        config: ServerConfig = ServerConfig(),
        *,
        clock: Callable[[], float] = time.monotonic,
        recorder: DeviceRecorder | None = None,
        device: DeviceStage | None = None,
    ) -> None:
        if device is None:
            device = DeviceStage(mapper, config.limits, config.notice_interval)
        elif device.mapper is not mapper:
            raise ValueError("the device stage must hold the server's mapper")
        self.device = device
        self.config = config
        self._on_command = on_command
        self._recorder = recorder
        self._clock = clock
        self._lock = threading.RLock()
        self.lock = self._lock
        """Held by every call into `device` (re-entrant: `on_command` runs with it held)."""
        self._stop = threading.Event()
        self._listener: socket.socket | None = None
        self._client: _Client | None = None
        self._threads: list[threading.Thread] = []
        self._c: Counter[str] = Counter()

    @property
    def mapper(self) -> ClutchMapper:
        return self.device.mapper

    # ---- lifecycle -------------------------------------------------------------------
    def start(self) -> BridgeServer:
        """Bind, listen and start the accept and staleness threads."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.config.host, self.config.port))
        except OSError as exc:
            sock.close()
            raise OSError(
                f"operator bridge cannot bind {self.config.host}:{self.config.port}: {exc}"
            ) from exc
        sock.listen(2)
        sock.settimeout(0.1)
        self._listener = sock
        for target, name in ((self._accept_loop, "accept"), (self._tick_loop, "tick")):
            th = threading.Thread(target=target, name=f"operator-bridge-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        log.info("operator bridge listening on %s:%d", *self.address)
        return self

    def stop(self) -> None:
        """Close the listener and the client, join the threads."""
        self._stop.set()
        client = self._client
        if client is not None:
            _shutdown(client.sock)
        for th in self._threads:
            th.join(timeout=5.0)
        if client is not None and client.thread is not None:
            client.thread.join(timeout=5.0)
        if self._listener is not None:
            self._listener.close()

    def __enter__(self) -> BridgeServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) actually bound."""
        if self._listener is None:
            raise RuntimeError("operator bridge not started")
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    @property
    def client_connected(self) -> bool:
        return self._client is not None

    # ---- inputs from the runtime -----------------------------------------------------
    def update_tcp_pose(self, T_base_tcp: NDArray[np.float64], t: float | None = None) -> None:
        """Measured TCP pose (base frame); t defaults to the server clock."""
        with self._lock:
            t = self._clock() if t is None else t
            self.device.tcp_pose(T_base_tcp, t)
            if self._recorder is not None:
                self._recorder.on_tcp_pose(t, T_base_tcp)

    def drop_clutch(self) -> None:
        """The robot tripped: the mapper disengages until re-enabled (`ClutchMapper`)."""
        with self._lock:
            self.device.drop_clutch()

    def resume_after_trip(self) -> None:
        """The robot was re-enabled: the next engaged frame clutches in afresh."""
        with self._lock:
            self.device.resume_after_trip()

    def send_haptic(self, strength: float, duration: float, reason: str) -> bool:
        """Forward a vibration request to the client. False if no client or send failed."""
        with self._lock:
            frame = self.device.haptic(strength, duration, reason)
        return self.send_haptic_frame(frame)

    def send_haptic_frame(self, frame: HapticFrame) -> bool:
        """Send a haptic frame (its seq given by the device stage). False if no client or
        the send failed."""
        with self._lock:
            client = self._client
        ok = client is not None and self._send(client, frame)
        with self._lock:
            self._c["haptics_sent" if ok else "haptics_dropped"] += 1
        return ok

    def counters(self) -> BridgeCounters:
        """Snapshot of all counters."""
        with self._lock:
            c, d = self._c, self.device.counters
            validator = self.device.validator
            return BridgeCounters(
                connections=d["connections"],
                refusals=c["refusals"],
                takeovers=c["takeovers"],
                disconnects=d["disconnects"],
                frames_accepted=validator.accepted,
                rejected=dict(validator.rejected),
                seq_gaps=validator.seq_gaps,
                commands=d["commands"],
                stale_commands=d["stale_commands"],
                haptics_sent=c["haptics_sent"],
                haptics_dropped=c["haptics_dropped"],
                callback_errors=c["callback_errors"],
                frames_without_tcp_pose=self.mapper.frames_without_tcp_pose,
                anchors_refused=self.mapper.anchors_refused,
                clutch_ins=self.mapper.clutch_ins,
                clutch_drops=self.mapper.clutch_drops,
            )

    # ---- threads ---------------------------------------------------------------------
    def _accept_loop(self) -> None:
        assert self._listener is not None
        while not self._stop.is_set():
            try:
                sock, addr = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                log.exception("accept failed")
                continue
            self._admit(sock, (str(addr[0]), int(addr[1])))

    def _admit(self, sock: socket.socket, addr: tuple[str, int]) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(self.config.send_timeout)  # reads wait in select(), see _read_loop
        old = self._client
        if old is not None and old.thread is not None:
            old.thread.join(timeout=0.2)  # a client that just closed is still cleaning up
        with self._lock:
            old = self._client
            now = self._clock()
            if old is not None and now - old.last_rx <= self.config.takeover_after:
                self._c["refusals"] += 1
                refusal = Refusal(
                    "busy",
                    f"another operator client ({old.name()}) is connected; the bridge serves "
                    f"one client at a time (a client silent for {self.config.takeover_after} s "
                    "may be replaced)",
                )
                log.warning("refused operator client %s:%d: busy with %s", *addr, old.name())
                self._send(_Client(sock, addr, now), refusal)
                _shutdown(sock)
                sock.close()
                return
        if old is not None:
            log.warning("client %s silent; %s:%d takes over", old.name(), *addr)
            self._c["takeovers"] += 1
            _shutdown(old.sock)
            if old.thread is not None:
                old.thread.join(timeout=5.0)
        client = _Client(sock, addr, self._clock())
        with self._lock:
            self._client = client
            self.device.connect(self._clock())
        log.info("operator client %s connected", client.name())
        self._send(client, Hello(stale_after=self.mapper.config.stale_after))
        client.thread = threading.Thread(
            target=self._read_loop, args=(client,), name="operator-bridge-client", daemon=True
        )
        client.thread.start()

    def _read_loop(self, client: _Client) -> None:
        max_len = self.config.limits.max_line_bytes
        buf = bytearray()
        discarding = False
        try:
            while not self._stop.is_set():
                try:
                    readable, _, _ = select.select([client.sock], [], [], 0.1)
                    if not readable:
                        continue
                    data = client.sock.recv(65536)
                except (OSError, ValueError):  # ValueError: socket closed under select
                    break
                if not data:
                    break
                buf += data
                while True:
                    i = buf.find(b"\n")
                    if i < 0:
                        if len(buf) > max_len + 1:  # +1: a trailing '\r' is allowed
                            if not discarding:
                                with self._lock:
                                    notice = self.device.oversized(len(buf), self._clock())
                                    if notice is not None:
                                        log.warning("rejected an oversized line from %s "
                                                    "(%d so far)", client.name(), notice.count)
                                        self._send(client, notice)
                            discarding = True
                            buf.clear()
                        break
                    line = bytes(buf[:i])
                    del buf[: i + 1]
                    if discarding:  # the tail of an oversized line
                        discarding = False
                        continue
                    self._handle_line(client, line.removesuffix(b"\r"))
        finally:
            self._drop(client)

    def _handle_line(self, client: _Client, line: bytes) -> None:
        if not line.strip():
            return  # blank lines are allowed (keep-alive) and ignored
        with self._lock:
            t = self._clock()
            client.last_rx = t
            result = self.device.line(line, t)
            if self._recorder is not None:
                self._recorder.on_line(t, line, result.frame)
            if result.notice is not None:
                assert isinstance(result.frame, Rejection)
                log.warning("rejected frame from %s: %s (%s); %d so far", client.name(),
                            result.frame.reason, result.frame.detail, result.notice.count)
                self._send(client, result.notice)
            if result.command is not None:
                self._emit(result.command)

    def _drop(self, client: _Client) -> None:
        with self._lock:
            if self._client is client:
                self._client = None
                t = self._clock()
                if self._recorder is not None:
                    self._recorder.on_disconnect(t)
                cmd = self.device.disconnect(t)
                if cmd is not None:
                    self._emit(cmd)
        client.sock.close()
        log.info("operator client %s disconnected", client.name())

    def _tick_loop(self) -> None:
        while not self._stop.wait(self.config.tick_period):
            with self._lock:
                cmd = self.device.poll(self._clock())
                if cmd is not None:
                    self._emit(cmd)

    # ---- helpers ---------------------------------------------------------------------
    def _emit(self, cmd: BridgeCommand) -> None:
        try:
            self._on_command(cmd)
        except Exception:
            self._c["callback_errors"] += 1
            log.exception("on_command callback failed for command seq %d", cmd.seq)

    def _send(self, client: _Client, msg: ServerMessage) -> bool:
        data = encode_server_message(msg)
        with client.send_lock:
            try:
                client.sock.sendall(data)
                return True
            except OSError as exc:
                log.warning("send to %s failed: %s", client.name(), exc)
                return False


def _shutdown(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)
