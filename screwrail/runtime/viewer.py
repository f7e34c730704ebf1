"""The live viewer beside a running stack: Rerun's web viewer or its desktop viewer.

``web`` starts ``rerun --serve-web``: an HTTP server for the viewer's page and a gRPC server
that the telemetry service streams to; the page connects to the gRPC server from the
browser. Both bind loopback unless told otherwise. ``native`` starts the desktop viewer,
which needs a display. ``none`` starts nothing. The telemetry service is given
`ViewerAddress.grpc_url` (``--viewer``, env ``TELEMETRY_VIEWER``); a person opens
`ViewerAddress.web_url`.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from screwrail.runtime.environment import env

log = logging.getLogger(__name__)

VIEWER_KINDS = ("none", "web", "native")
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
READY_TIMEOUT_S = 30.0
"""[s] Longest wait for the viewer's ports to accept connections after it starts."""


class ViewerError(RuntimeError):
    """The viewer could not be started (binary missing, a port taken, no display)."""


@dataclass(frozen=True)
class ViewerAddress:
    """Where the viewer listens (`bind`) and how clients reach it (`host`)."""

    bind: str = "127.0.0.1"
    host: str = "127.0.0.1"
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT

    @property
    def grpc_url(self) -> str:
        """The URL the telemetry service streams to."""
        return f"rerun+http://{self.host}:{self.grpc_port}/proxy"

    @property
    def web_url(self) -> str:
        """The page to open in a browser: the web viewer, connected to the live stream."""
        return f"http://{self.host}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"


def rerun_binary() -> str:
    """The ``rerun`` executable of the installed rerun-sdk (beside this Python), else PATH."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return str(beside)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun viewer binary was not found (it comes with rerun-sdk)")
    return found


def viewer_command(kind: str, address: ViewerAddress, binary: str) -> list[str]:
    """The command line that starts a viewer of `kind` at `address`."""
    if kind == "web":
        return [binary, "--serve-web", "--bind", address.bind,
                "--web-viewer-port", str(address.web_port), "--port", str(address.grpc_port),
                "--expect-data-soon"]
    if kind == "native":
        return [binary, "--bind", address.bind, "--port", str(address.grpc_port),
                "--expect-data-soon"]
    raise ViewerError(f"no viewer process for kind {kind!r}; choose one of {VIEWER_KINDS}")


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


class ViewerProcess:
    """A viewer child process: `start` returns once its ports accept connections."""

    def __init__(self, kind: str, address: ViewerAddress = ViewerAddress(),
                 env: dict[str, str] | None = None) -> None:
        if kind not in VIEWER_KINDS or kind == "none":
            raise ViewerError(f"no viewer process for kind {kind!r}; choose web or native")
        self.kind = kind
        self.address = address
        self.env = env
        self.proc: subprocess.Popen[bytes] | None = None
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (stderr of the viewer; read when it fails)

    def start(self, timeout: float = READY_TIMEOUT_S) -> None:
        if self.kind == "native" and not (os.environ.get("DISPLAY")
                                          or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewerError("the desktop viewer needs a display (DISPLAY is not set); "
                              "use --viewer web on a machine without one")
        cmd = viewer_command(self.kind, self.address, rerun_binary())
        log.info("viewer: %s", " ".join(cmd))
        self.proc = subprocess.Popen(cmd, env=self.env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=self._log)
        ports = [self.address.grpc_port] + ([self.address.web_port] if self.kind == "web"
                                            else [])
        deadline = time.monotonic() + timeout
        while not all(_accepts(self.address.host, p) for p in ports):
            if self.proc.poll() is not None:
                self._log.seek(0)
                err = self._log.read().decode(errors="replace")
                raise ViewerError(f"the viewer exited with {self.proc.returncode}: "
                                  f"{err.strip()[-500:]}")
            if time.monotonic() > deadline:
                self.stop()
                raise ViewerError(f"the viewer's ports {ports} did not open in {timeout} s")
            time.sleep(0.1)

    def stop(self, timeout: float = 5.0) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``screwrail run viewer``: the web viewer as a service of its own (compose's viewer)."""
    parser.add_argument("--kind", choices=("web", "native"), default="web")
    parser.add_argument("--bind", default=env("VIEWER_BIND"),
                        help="address to listen on (env VIEWER_BIND; a container: 0.0.0.0)")
    parser.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT,
                        help="the page's HTTP port (default %(default)s)")
    parser.add_argument("--grpc-port", type=int, default=DEFAULT_GRPC_PORT,
                        help="the data port telemetry streams to (default %(default)s)")


def run(args: argparse.Namespace) -> int:
    """Serve the viewer until SIGINT/SIGTERM, or until it exits by itself."""
    host = "127.0.0.1" if args.bind in ("0.0.0.0", "::") else args.bind
    viewer = ViewerProcess(args.kind, ViewerAddress(args.bind, host, args.web_port,
                                                    args.grpc_port))
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        viewer.start()
        log.info("viewer: streams to %s; page %s", viewer.address.grpc_url,
                 viewer.address.web_url)
        while not stop.wait(0.5):
            if viewer.proc is not None and viewer.proc.poll() is not None:
                return int(viewer.proc.returncode or 0)
        return 0
    except ViewerError as exc:
        log.error("%s", exc)
        return 2
    finally:
        viewer.stop()
        for s, h in old.items():
            signal.signal(s, h)
