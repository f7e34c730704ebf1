"""Shared fixtures of the runtime tests: free ports, a real Zenoh router subprocess."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(
    port: int, proc: subprocess.Popen[bytes] | None = None, timeout: float = 60.0
) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode} before port {port} opened")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"port {port} not listening after {timeout} s")


def stop_process(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    """SIGTERM, bounded wait, then SIGKILL."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def spawn(args: list[str], log_path: Path | None = None, **env: str) -> subprocess.Popen[bytes]:
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **env}
    out = open(log_path, "wb") if log_path is not None else subprocess.DEVNULL  # noqa: SIM115
    return subprocess.Popen(
        [sys.executable, "-m", "screwrail.runtime.cli", *args],
        cwd=REPO,
        env=full_env,
        stdout=out,
        stderr=subprocess.STDOUT,
    )


@pytest.fixture
def router(tmp_path: Path) -> Iterator[str]:
    """A real Zenoh router subprocess on a free loopback port; yields its endpoint."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = spawn(["run", "router", "--listen", endpoint], tmp_path / "router.log")
    try:
        wait_port(port, proc)
        yield endpoint
    finally:
        stop_process(proc)


class Processes:
    """Spawns `python -m screwrail.runtime.cli ...` children; all killed at teardown."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen[bytes]] = []

    def spawn(self, args: list[str], name: str, **env: str) -> subprocess.Popen[bytes]:
        proc = spawn(args, self.log_dir / f"{name}.log", **env)
        self.procs.append(proc)
        return proc

    def wait_port(self, port: int, proc: subprocess.Popen[bytes]) -> None:
        """Until `proc` listens on `port` (see `wait_port`)."""
        wait_port(port, proc)

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace")[-4000:] if path.exists() else ""

    def stop_all(self) -> None:
        for proc in reversed(self.procs):
            stop_process(proc)


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Processes]:
    p = Processes(tmp_path)
    try:
        yield p
    finally:
        p.stop_all()


@pytest.fixture
def port() -> int:
    """A free loopback TCP port."""
    return free_port()


WAIT_TIMEOUT = 60.0  # [s] bound of a `wait_for` on this loaded machine (never a timing assertion)
Waiter = Callable[[Callable[[], bool], str], None]


def wait_for(pred: Callable[[], bool], what: str) -> None:
    """Poll `pred` every 20 ms until it holds; TimeoutError naming `what` after WAIT_TIMEOUT."""
    deadline = time.monotonic() + WAIT_TIMEOUT
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {WAIT_TIMEOUT} s")
        time.sleep(0.02)


@pytest.fixture
def wait() -> Waiter:
    """`wait_for` for the tests of this folder."""
    return wait_for
