"""Shared helpers for operator-bridge tests: a line client over a real socket, a sink."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig
from services.operator_bridge.server import BridgeServer, ServerConfig

WAIT = 20.0  # [s] generous upper bound for "eventually" on a loaded shared machine


def wait_until(pred: Callable[[], bool], what: str, timeout: float = WAIT) -> None:
    """Poll until pred() holds; fail with `what` otherwise (never asserts on timing)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


class Sink:
    """Collects commands handed to on_command (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.commands: list[BridgeCommand] = []

    def __call__(self, cmd: BridgeCommand) -> None:
        with self._lock:
            self.commands.append(cmd)

    def snapshot(self) -> list[BridgeCommand]:
        with self._lock:
            return list(self.commands)

    def wait_for(self, pred: Callable[[list[BridgeCommand]], bool], what: str) -> None:
        wait_until(lambda: pred(self.snapshot()), what)


@pytest.fixture(name="wait_until")
def wait_until_fixture() -> Callable[..., None]:
    return wait_until


@pytest.fixture
def T_tcp() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (0.5, 0.1, 0.4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # tool pointing down
    return T


@pytest.fixture
def make_server(T_tcp: np.ndarray) -> Iterator[Callable[..., tuple[BridgeServer, Sink]]]:
    servers: list[BridgeServer] = []

    def make(
        mapping: MappingConfig | None = None,
        **server_kwargs: object,
    ) -> tuple[BridgeServer, Sink]:
        sink = Sink()
        config = ServerConfig(port=0, **server_kwargs)  # type: ignore[arg-type]
        if mapping is None:
            mapping = MappingConfig(stale_after=60.0, tcp_pose_max_age=1e9)
        server = BridgeServer(ClutchMapper(mapping), sink, config).start()
        server.update_tcp_pose(T_tcp)
        servers.append(server)
        return server, sink

    yield make
    for s in servers:
        s.stop()
