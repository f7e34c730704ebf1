"""A progress bar on stderr in simulated seconds (no dependency; redraws at most 5 times/s)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

BAR_WIDTH = 30
REDRAW_PERIOD = 0.2  # [s] of wall time, on a terminal
LOG_PERIOD = 10.0  # [s] of wall time, when stderr is not a terminal


class ProgressBar:
    """`advance(sim_seconds)` as work completes; `note(text)` names what is running."""

    def __init__(self, total: float, label: str = "", stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.total = max(float(total), 1e-9)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.done = 0.0
        self.text = ""
        self._t0 = time.monotonic()
        self._drawn = 0.0
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def add_total(self, seconds: float) -> None:
        """More work than planned (a run longer than its estimate)."""
        self.total += seconds
        self._draw(force=False)

    def advance(self, seconds: float) -> None:
        self.done += seconds
        if self.done > self.total:
            self.total = self.done
        self._draw(force=False)

    def note(self, text: str) -> None:
        changed = text != self.text
        self.text = text
        self._draw(force=changed)

    def close(self) -> None:
        self._draw(force=True)
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self, force: bool) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        period = REDRAW_PERIOD if self._tty else LOG_PERIOD
        if not force and now - self._drawn < period:
            return
        self._drawn = now
        frac = min(self.done / self.total, 1.0)
        filled = int(round(frac * BAR_WIDTH))
        bar = "#" * filled + "-" * (BAR_WIDTH - filled)
        elapsed = now - self._t0
        line = (f"{self.label} [{bar}] {100 * frac:5.1f}% {self.done:6.1f}/{self.total:.0f} "
                f"sim-s {elapsed:5.0f} s {self.text}")
        if self._tty:
            self.stream.write("\r" + line[:150].ljust(100))
        else:  # a log file: one line now and then
            self.stream.write(line[:150] + "\n")
        self.stream.flush()
