"""`screwrail up`'s progress: the task's phase, simulated time against wall time, steps/s.

The same information as the demo's periodic lines and the summary service's. `up` listens on
the bus with the run's supervisor identity (an observer: it publishes nothing) to the
simulator's NodeStats (``sim_step``, once per second), the identifier's estimates and the
safety events. Layers:

- `ProgressState` (pure): fed (wall time, message), `snapshot(now)` -> `Progress`;
- `progress_text(Progress)` (pure): one line of text;
- `status_line(text, width)` (pure): the in-place form for a terminal (``\\r`` + text cut to
  the width + erase to the end of the line);
- `ProgressDisplay`: when the stream is a terminal, a line redrawn in place every
  `REDRAW_S`; log lines written to the same stream meanwhile (the stack's forwarded output)
  erase it first and it is drawn again below them. Otherwise a plain log line every
  `every_s`. `ProgressWatcher` connects the two to the bus.
"""

from __future__ import annotations

import logging
import shutil
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

from schemas import ConstraintEstimate, Message, NodeStats, SafetyEvent, budgets, key_for
from screwrail.bus import Bus, ZenohBus, ZenohSettings

log = logging.getLogger(__name__)

REDRAW_S = 0.5
"""[s] How often the in-place line is redrawn on a terminal."""
DEFAULT_EVERY_S = 10.0
"""[s] Wall time between plain progress lines when the output is not a terminal."""
SIM_DT_S = budgets.PERIOD_S
"""[s] Simulated time per simulator step."""
WAITING = "waiting for the first step"
IDENTIFYING = "demonstrate + identify"


@dataclass(frozen=True)
class Progress:
    """Where the stack is (`progress_text` prints it)."""

    phase: str
    sim_s: float  # [s] simulated time (simulator steps x dt)
    wall_s: float  # [s] wall time since the first step was seen
    steps: int
    steps_per_s: float  # simulator steps per second of wall time since the first step
    protective_stops: int = 0
    elapsed_s: float = 0.0  # [s] wall time since `up` started


def progress_text(p: Progress) -> str:
    """One line: phase; simulated time in wall time (ratio), steps/s, protective stops."""
    if p.steps <= 0:
        return f"{p.phase} ({p.elapsed_s:.0f} s)"
    ratio = p.sim_s / p.wall_s if p.wall_s > 0 else 0.0
    stops = f", {p.protective_stops} protective stop(s)" if p.protective_stops else ""
    return (f"{p.phase}; {p.sim_s:.2f} s simulated in {p.wall_s:.1f} s wall ({ratio:.2f}x), "
            f"{p.steps_per_s:.0f} steps/s, step {p.steps}{stops}")


def status_line(text: str, width: int) -> str:
    """`text` as a terminal line redrawn in place: carriage return, at most width - 1
    characters (the last column would wrap on some terminals), erase to the end."""
    room = max(width - 1, 1)
    if len(text) > room:
        text = text[: max(room - 1, 0)] + "…"
    return f"\r{text}\x1b[K"


class ProgressState:
    """What the bus said so far; `snapshot(now)` computes the progress (time passed in)."""

    def __init__(self, started: float, after_mode: str | None = None) -> None:
        self.started = started
        self.after_mode = after_mode
        self.first: tuple[float, int] | None = None  # (wall time, sim_step) first seen > 0
        self.last: tuple[float, int] | None = None
        self.estimated = False
        self.protective_stops = 0

    def on_message(self, now: float, msg: Message) -> None:
        if isinstance(msg, NodeStats) and msg.service == "simulator":
            step = int(msg.counters.get("sim_step", 0))
            if step > 0:
                if self.first is None:
                    self.first = (now, step)
                if self.last is None or step >= self.last[1]:
                    self.last = (now, step)
        elif isinstance(msg, ConstraintEstimate):
            self.estimated = True
        elif isinstance(msg, SafetyEvent) and msg.kind == "protective_stop":
            self.protective_stops += 1

    def phase(self) -> str:
        if self.last is None:
            return WAITING
        if not self.estimated:
            return IDENTIFYING
        return f"constrained ({self.after_mode})" if self.after_mode else "constraint in force"

    def snapshot(self, now: float) -> Progress:
        elapsed = now - self.started
        if self.first is None or self.last is None:
            return Progress(self.phase(), 0.0, 0.0, 0, 0.0, self.protective_stops, elapsed)
        (t0, s0), (t1, s1) = self.first, self.last
        rate = (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0
        # the first step happened about s0 / rate before it was first reported
        wall = now - t0 + (s0 / rate if rate > 0 else 0.0)
        return Progress(self.phase(), s1 * SIM_DT_S, wall, s1, rate, self.protective_stops,
                        elapsed)


class _InPlaceStream:
    """A text stream in front of a terminal's: each write first erases the progress line and
    draws it again after a completed line, so log lines scroll above it."""

    def __init__(self, real: IO[str], lock: threading.RLock) -> None:
        self.real = real
        self.lock = lock
        self.line = ""  # the status line as drawn (status_line form), "" = none

    def write(self, s: str) -> int:
        with self.lock:
            if self.line:
                self.real.write("\r\x1b[K")
            n = self.real.write(s)
            if self.line and s.endswith("\n"):
                self.real.write(self.line)
            self.real.flush()
            return n

    def draw(self, line: str) -> None:
        with self.lock:
            self.line = line
            self.real.write(line)
            self.real.flush()

    def clear(self) -> None:
        with self.lock:
            if self.line:
                self.real.write("\r\x1b[K")
                self.real.flush()
            self.line = ""

    def flush(self) -> None:
        with self.lock:
            self.real.flush()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real, name)


class ProgressDisplay:
    """Shows `source()` on `stream`: in place on a terminal, periodic lines otherwise.

    `interactive` defaults to ``stream.isatty()``. On a terminal the logging handlers that
    write to `stream` are routed through `_InPlaceStream` while the display runs."""

    def __init__(self, source: Callable[[float], Progress], stream: IO[str],
                 every_s: float = DEFAULT_EVERY_S, interactive: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.source = source
        self.stream = stream
        self.every_s = every_s
        self.interactive = stream.isatty() if interactive is None else interactive
        self.clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.RLock()
        self._front = _InPlaceStream(stream, self._lock)
        self._rerouted: list[logging.StreamHandler[Any]] = []

    def start(self) -> None:
        if self.interactive:
            for h in logging.getLogger().handlers:
                if isinstance(h, logging.StreamHandler) and h.stream is self.stream:
                    h.setStream(self._front)  # type: ignore[arg-type]
                    self._rerouted.append(h)
        self._thread = threading.Thread(target=self._run, name="up-progress", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = REDRAW_S if self.interactive else self.every_s
        while not self._stop.wait(period):
            text = progress_text(self.source(self.clock()))
            if self.interactive:
                width = shutil.get_terminal_size(fallback=(100, 24)).columns
                self._front.draw(status_line(f"screwrail up: {text}", width))
            else:
                log.info("progress: %s", text)

    def stop(self) -> None:
        """Stop drawing; on a terminal the last line stays, as a plain line."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.interactive:
            with self._lock:
                drawn = self._front.line
                self._front.clear()
                for h in self._rerouted:
                    h.setStream(self.stream)
                self._rerouted.clear()
                if drawn:
                    self.stream.write(drawn.lstrip("\r").replace("\x1b[K", "") + "\n")
                    self.stream.flush()


class ProgressWatcher:
    """The bus side: a client session (the run's supervisor identity) subscribed to the
    simulator's NodeStats, the estimates and the safety events, feeding a `ProgressState`.
    The session is opened on a thread, retried until the router accepts it or `stop`."""

    def __init__(self, endpoint: str, config_file: str | None, robot: str,
                 state: ProgressState, clock: Callable[[], float] = time.monotonic) -> None:
        self.settings = ZenohSettings(mode="client", connect=(endpoint,),
                                      config_file=config_file)
        self.robot = robot
        self.state = state
        self.clock = clock
        self._lock = threading.Lock()
        self._bus: Bus | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._open, name="up-progress-bus", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def snapshot(self, now: float) -> Progress:
        with self._lock:
            return self.state.snapshot(now)

    def _on_message(self, key: str, msg: Message) -> None:
        with self._lock:
            self.state.on_message(self.clock(), msg)

    def _open(self) -> None:
        while not self._stop.is_set():
            try:
                bus = ZenohBus(self.settings)
            except Exception as exc:  # the router is not up yet: try again
                log.debug("progress: no session yet (%s)", exc)
                self._stop.wait(1.0)
                continue
            for key in (key_for(NodeStats, self.robot, "simulator"),
                        key_for(ConstraintEstimate, self.robot),
                        key_for(SafetyEvent, self.robot)):
                bus.subscribe(key, self._on_message)
            with self._lock:
                self._bus = bus
            if self._stop.is_set():
                self._close()
            return

    def _close(self) -> None:
        with self._lock:
            bus, self._bus = self._bus, None
        if bus is not None:
            bus.close()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=15.0)
        self._close()
