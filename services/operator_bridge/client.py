"""Minimal blocking client of the operator protocol (used by the emulated operator and tests)."""

from __future__ import annotations

import contextlib
import socket

from services.operator_bridge.protocol import (
    DeviceFrame,
    Hello,
    ProtocolError,
    Refusal,
    ServerMessage,
    decode_server_message,
    encode_frame,
)


class RefusedError(ConnectionError):
    """The bridge refused this client (its `refusal` message is attached)."""

    def __init__(self, refusal: Refusal) -> None:
        super().__init__(f"operator bridge refused the connection: {refusal.message}")
        self.refusal = refusal


class ProtocolClient:
    """One TCP connection to a bridge: send frames or raw bytes, read bridge messages."""

    def __init__(self, address: tuple[str, int], timeout: float = 10.0) -> None:
        self.sock = socket.create_connection(address, timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = b""

    def handshake(self) -> Hello:
        """Read the bridge's first message: Hello, or raise RefusedError / ProtocolError."""
        msg = self.recv_message()
        if isinstance(msg, Refusal):
            self.close()
            raise RefusedError(msg)
        if not isinstance(msg, Hello):
            raise ProtocolError(f"expected hello first, got {msg!r}")
        return msg

    def send_frame(self, frame: DeviceFrame) -> None:
        self.sock.sendall(encode_frame(frame))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    def recv_line(self) -> bytes | None:
        """Next line from the bridge (newline stripped); None once the bridge closed."""
        while b"\n" not in self._buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                return None
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line

    def recv_message(self) -> ServerMessage:
        """Next decoded message; ConnectionError if the bridge closed."""
        line = self.recv_line()
        if line is None:
            raise ConnectionError("operator bridge closed the connection")
        return decode_server_message(line)

    def close(self) -> None:
        """Shut down (wakes a thread blocked in recv, sends FIN at once), then close."""
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()

    def __enter__(self) -> ProtocolClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
