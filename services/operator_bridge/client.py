"""Minimal blocking client of the operator protocol (used by the emulated operator and tests)."""

from __future__ import annotations

import contextlib
import json
import socket

from services.operator_bridge.protocol import (
    HAPTIC_TYPE,
    HELLO_TYPE,
    REFUSAL_TYPE,
    REJECT_TYPE,
    DeviceFrame,
    Hello,
    ProtocolError,
    Refusal,
    ServerMessage,
    decode_server_message,
    encode_frame,
)

SERVER_MESSAGE_TYPES = (HELLO_TYPE, REFUSAL_TYPE, HAPTIC_TYPE, REJECT_TYPE)


def _is_known_server_line(line: bytes) -> bool:
    """False only for a well-formed JSON object whose `type` this client does not know."""
    try:
        kind = json.loads(line).get("type")
    except (ValueError, UnicodeDecodeError, AttributeError):
        return True  # let decode_server_message report what is wrong with it
    return kind in SERVER_MESSAGE_TYPES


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

    def handshake(self, max_skipped: int = 1000) -> Hello:
        """Read the bridge's Hello, or raise RefusedError / ProtocolError.

        Lines of a type this client does not know are skipped, as the protocol says clients
        do: in lock-step the bridge may send a `clock` line to a client it has just accepted
        before that client reads its hello (the bridge re-sends it while it waits).
        """
        for _ in range(max_skipped + 1):
            line = self.recv_line()
            if line is None:
                raise ConnectionError("operator bridge closed the connection before its hello")
            if not _is_known_server_line(line):
                continue
            msg = decode_server_message(line)
            if isinstance(msg, Refusal):
                self.close()
                raise RefusedError(msg)
            if not isinstance(msg, Hello):
                raise ProtocolError(f"expected hello first, got {msg!r}")
            return msg
        raise ProtocolError(f"no hello from the bridge within {max_skipped} lines")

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
