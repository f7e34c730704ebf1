"""ProtocolClient.handshake over a real loopback socket: unknown lines before hello are skipped."""

from __future__ import annotations

import json
import socket
import threading

import pytest

from services.operator_bridge.client import ProtocolClient, RefusedError
from services.operator_bridge.protocol import PROTOCOL_VERSION, ProtocolError


def _serve_lines(lines: list[bytes]) -> tuple[tuple[str, int], threading.Thread]:
    server = socket.create_server(("127.0.0.1", 0))

    def run() -> None:
        conn, _ = server.accept()
        with conn:
            conn.sendall(b"".join(lines))
            conn.recv(1)  # keep open until the client closes
        server.close()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return server.getsockname()[:2], th


def _line(obj: dict[str, object]) -> bytes:
    return (json.dumps(obj) + "\n").encode()


HELLO = {"type": "hello", "version": PROTOCOL_VERSION, "server": "t", "max_line_bytes": 1024,
         "rate_hz": 50.0, "stale_after": 0.2}


def test_clock_lines_before_hello_are_skipped() -> None:
    clock = _line({"type": "clock", "version": 1, "tick": 0, "t": 0.0})
    address, th = _serve_lines([clock, clock, _line(HELLO)])
    client = ProtocolClient(address)
    try:
        assert client.handshake().server == "t"
    finally:
        client.close()
        th.join(5)


def test_refusal_and_garbage_still_raise() -> None:
    refusal = _line({"type": "refusal", "version": PROTOCOL_VERSION, "reason": "busy",
                     "message": "one client at a time"})
    address, th = _serve_lines([refusal])
    client = ProtocolClient(address)
    with pytest.raises(RefusedError):
        client.handshake()
    th.join(5)
    address, th = _serve_lines([b"not json\n"])
    client = ProtocolClient(address)
    try:
        with pytest.raises(ProtocolError):
            client.handshake()
    finally:
        client.close()
        th.join(5)
