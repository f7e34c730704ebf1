"""Supervisor of local service processes: start in order, report and restart crashes, stop all.

Each child runs in its own session (a terminal's Ctrl-C reaches only the supervisor, which
then stops the children in reverse order: SIGTERM, bounded wait, SIGKILL); a child also gets
SIGTERM if the supervisor itself dies (PR_SET_PDEATHSIG), so nothing is left orphaned.
Child output is forwarded line by line to the ``screwrail.stack.<service>`` logger.
"""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

ENDED = "every service ended"

STOP_TIMEOUT_S = 10.0
RESTART_BACKOFF_S = (0.5, 1.0, 2.0, 5.0, 10.0)
MAX_RESTARTS = 5
"""Restarts within RESTART_WINDOW_S after which the supervisor gives up on a service."""
RESTART_WINDOW_S = 60.0


@dataclass(frozen=True)
class ProcessSpec:
    """How to run one service."""

    name: str
    argv: tuple[str, ...]
    env: dict[str, str]
    restart: str = "on-failure"  # compose words: no | on-failure | always | unless-stopped
    ready_port: int | None = None  # wait until this loopback TCP port accepts connections


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: list[float] = field(default_factory=list)
    next_start: float = 0.0
    exit_codes: list[int] = field(default_factory=list)
    gave_up: bool = False
    finished: bool = False


@dataclass(frozen=True)
class SupervisorReport:
    """What happened to each service."""

    exit_codes: dict[str, list[int]]
    restarts: dict[str, int]
    gave_up: tuple[str, ...]
    stopped_by: str


class Supervisor:
    """Runs a list of ProcessSpec until stopped (see module docstring)."""

    def __init__(
        self,
        specs: Sequence[ProcessSpec],
        *,
        exit_with: Sequence[str] = (),
        cwd: str | None = None,
        backoff_s: Sequence[float] = RESTART_BACKOFF_S,
        max_restarts: int = MAX_RESTARTS,
    ) -> None:
        self.children = [_Child(s) for s in specs]
        self.backoff_s = tuple(backoff_s)
        self.max_restarts = max_restarts
        self.exit_with = set(exit_with)
        self.cwd = cwd
        self.stop_event = threading.Event()
        self._stopped_by = "stop requested"
        self._readers: list[threading.Thread] = []

    # ---- process control ---------------------------------------------------------
    def _spawn(self, child: _Child) -> None:
        spec = child.spec
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **spec.env}
        child.proc = subprocess.Popen(
            list(spec.argv),
            env=env,
            cwd=self.cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        log.info("started %s (pid %d): %s", spec.name, child.proc.pid, " ".join(spec.argv))
        reader = threading.Thread(
            target=_forward, args=(spec.name, child.proc), name=f"log-{spec.name}", daemon=True
        )
        reader.start()
        self._readers.append(reader)
        if spec.ready_port is not None:
            self._wait_ready(child, spec.ready_port)

    def _wait_ready(self, child: _Child, port: int, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.stop_event.is_set():
            if child.proc is not None and child.proc.poll() is not None:
                return  # crashed: the monitor loop reports it
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.settimeout(0.2)
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    return
            time.sleep(0.05)
        log.warning("%s: port %d not open after %.0f s", child.spec.name, port, timeout)

    def start(self) -> None:
        """Start every service in order (waiting for ready ports)."""
        for child in self.children:
            if self.stop_event.is_set():
                return
            self._spawn(child)

    def poll_once(self, now: float) -> None:
        """Check each child: report exits, restart per policy, honour exit_with."""
        for child in self.children:
            proc = child.proc
            if proc is None:
                if not child.gave_up and not child.finished and now >= child.next_start:
                    self._spawn(child)
                continue
            rc = proc.poll()
            if rc is None:
                continue
            child.proc = None
            child.exit_codes.append(rc)
            name = child.spec.name
            if rc == 0 and name in self.exit_with:
                log.info("%s finished (exit 0): stopping the stack", name)
                child.finished = True
                self._stopped_by = f"{name} finished"
                self.stop_event.set()
                return
            if not self._should_restart(child.spec.restart, rc):
                child.finished = True
                log.log(logging.INFO if rc == 0 else logging.ERROR,
                        "%s exited with code %d (restart policy %s: not restarted)",
                        name, rc, child.spec.restart)
                continue
            child.restarts = [t for t in child.restarts if now - t < RESTART_WINDOW_S]
            if len(child.restarts) >= self.max_restarts:
                child.gave_up = True
                log.error("%s crashed %d times in %.0f s: giving up on it",
                          name, len(child.restarts) + 1, RESTART_WINDOW_S)
                continue
            delay = self.backoff_s[min(len(child.restarts), len(self.backoff_s) - 1)]
            child.restarts.append(now)
            child.next_start = now + delay
            log.error("%s CRASHED (exit code %d); restarting in %.1f s (restart %d)",
                      name, rc, delay, len(child.restarts))

    @staticmethod
    def _should_restart(policy: str, rc: int) -> bool:
        if policy in ("always", "unless-stopped"):
            return True
        return policy == "on-failure" and rc != 0

    def run(self, duration: float | None = None, poll_s: float = 0.2) -> SupervisorReport:
        """Start, monitor until stopped / duration [s] / an exit_with service finished."""
        t_end = None if duration is None else time.monotonic() + duration
        try:
            self.start()
            while not self.stop_event.wait(poll_s):
                now = time.monotonic()
                if t_end is not None and now >= t_end:
                    self._stopped_by = f"duration {duration} s elapsed"
                    break
                self.poll_once(now)
                if all(c.finished or c.gave_up for c in self.children):
                    self._stopped_by = ENDED
                    break
        finally:
            self.stop_all()
        return self.report()

    def stop(self, reason: str = "stop requested") -> None:
        self._stopped_by = reason
        self.stop_event.set()

    def stop_all(self) -> None:
        """SIGTERM every running child in reverse start order; SIGKILL after the timeout."""
        running = [c for c in reversed(self.children) if c.proc is not None]
        for child in running:
            assert child.proc is not None
            if child.proc.poll() is None:
                child.proc.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for child in running:
            assert child.proc is not None
            try:
                rc = child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.error("%s did not stop within %.0f s: killing it", child.spec.name,
                          STOP_TIMEOUT_S)
                child.proc.kill()
                rc = child.proc.wait(timeout=5.0)
            child.exit_codes.append(rc)
            child.proc = None
        for reader in self._readers:
            reader.join(timeout=2.0)
        log.info("stack stopped (%s)", self._stopped_by)

    def report(self) -> SupervisorReport:
        return SupervisorReport(
            exit_codes={c.spec.name: list(c.exit_codes) for c in self.children},
            restarts={c.spec.name: len(c.restarts) for c in self.children},
            gave_up=tuple(c.spec.name for c in self.children if c.gave_up),
            stopped_by=self._stopped_by,
        )


def _die_with_parent() -> None:
    """In the child: SIGTERM when the supervisor dies, even by SIGKILL (Linux prctl)."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _forward(name: str, proc: subprocess.Popen[bytes]) -> None:
    out = logging.getLogger(f"screwrail.stack.{name}")
    assert proc.stdout is not None
    for raw in proc.stdout:
        out.info("%s", raw.decode(errors="replace").rstrip())

