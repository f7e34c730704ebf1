"""The simulator's own 1 kHz wall clock for the real-time mode, and what it measures.

Not a core: this is the one place that reads the wall clock for the real-time loop. The bare
timer loop of `bench/loop.py` runs this same class with no work between ticks, so the
simulator's deadline misses and the floor's are counted by the same code.

Deadline miss (docs/performance.md): the loop's deadlines are t0 + k·period. Tick k is
*missed* when the loop comes to wait for deadline k and finds it already passed, i.e. the
wake-up for tick k-1 plus that tick's work took longer than the period. A missed tick does
not sleep; when it is more than ``resync_after_s`` late the schedule is re-based on now (a
*resync*), so a stall is not followed by a burst of catch-up steps.

Waiting: sleep to ``deadline - spin_s`` then busy-wait to the deadline (``spin_s = 0``: sleep
to the deadline). Optional SCHED_FIFO priority for the calling thread
(`set_realtime_priority`), which degrades to normal scheduling when not permitted.
"""

from __future__ import annotations

import bisect
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from screwrail.runtime.scheduling import set_fifo

log = logging.getLogger(__name__)

HIST_EDGES_US: tuple[int, ...] = (50, 100, 200, 300, 500, 800, 1000, 2000, 5000, 20000)
"""Upper bucket edges [µs] of the wake-late and work histograms (plus one open bucket)."""


@dataclass(frozen=True)
class ClockSettings:
    """How the real-time loop keeps its period (flags of the simulator node)."""

    period_s: float = 1e-3
    spin_s: float = 0.0
    """Sleep to deadline - spin_s, then busy-wait (holds a core and the GIL meanwhile)."""
    resync_after_s: float = 0.02
    rt_priority: int = 0
    """SCHED_FIFO priority 1..99 of every thread of the process; 0 = normal scheduling."""
    nice: int = 0
    """Nice value (-20..19) of every thread of the process under normal scheduling."""

    def __post_init__(self) -> None:
        if not self.period_s > 0 or self.spin_s < 0 or self.spin_s >= self.period_s:
            raise ValueError(f"bad clock settings: period {self.period_s} s, spin {self.spin_s} s"
                             " (need period > 0 and 0 <= spin < period)")
        if not 0 <= self.rt_priority <= 99:
            raise ValueError(f"rt_priority {self.rt_priority} outside 0..99")
        if not -20 <= self.nice <= 19:
            raise ValueError(f"nice {self.nice} outside -20..19")


class Histogram:
    """Counts of durations [ns] in the buckets of `HIST_EDGES_US`."""

    def __init__(self, edges_us: tuple[int, ...] = HIST_EDGES_US) -> None:
        self.edges_us = edges_us
        self._edges_ns = [e * 1000 for e in edges_us]
        self.counts = [0] * (len(edges_us) + 1)

    def add(self, ns: int) -> None:
        self.counts[bisect.bisect_left(self._edges_ns, ns)] += 1

    def as_counters(self, prefix: str) -> dict[str, int]:
        """``{prefix}.le_00050us: n, ..., {prefix}.gt_20000us: n`` (NodeStats labels)."""
        pairs = zip(self.edges_us, self.counts[:-1], strict=True)
        out = {f"{prefix}.le_{e:05d}us": c for e, c in pairs}
        out[f"{prefix}.gt_{self.edges_us[-1]:05d}us"] = self.counts[-1]
        return out


def set_realtime_priority(priority: int, whole_process: bool = False) -> str:
    """SCHED_FIFO at `priority` for the calling thread (threads it starts later inherit it),
    or with `whole_process` for every thread of the process now (Zenoh's threads too: the
    loop then never waits for the GIL or a Zenoh lock held by a preempted normal thread).
    0: leave scheduling alone. Never raises: without the permission (not root, no
    CAP_SYS_NICE, a container) it logs and keeps normal scheduling. Returns what is in
    effect, e.g. ``"SCHED_FIFO 50"`` or ``"normal"``."""
    return set_fifo(priority, whole_process)


def set_nice(nice: int) -> str:
    """Nice value `nice` for every thread of the process (Linux: nice is per thread). 0:
    leave it alone. Never raises: a refused negative value logs and keeps the old one.
    Returns what is in effect, e.g. ``"nice -10"`` or ``"nice 0"``."""
    if nice == 0:
        return "nice 0"
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    try:
        for tid in tids:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            except ProcessLookupError:
                continue
    except (OSError, AttributeError) as exc:
        log.warning("nice %d not permitted (%s): unchanged", nice, exc)
        return "nice 0"
    return f"nice {nice}"


def apply_scheduling(settings: ClockSettings) -> str:
    """`set_realtime_priority` (whole process) if ``rt_priority`` > 0, else `set_nice`."""
    if settings.rt_priority > 0:
        return set_realtime_priority(settings.rt_priority, whole_process=True)
    return "normal, " + set_nice(settings.nice)


class DeadlineClock:
    """Fixed-period deadlines on `time.perf_counter_ns`; counts misses and resyncs, and
    histograms of wake lateness (deadline -> return from `wait`, ticks not missed) and of the
    work between ticks (return from `wait` -> next call)."""

    def __init__(self, settings: ClockSettings = ClockSettings(),
                 now_ns: Callable[[], int] = time.perf_counter_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.settings = settings
        self._now = now_ns
        self._sleep = sleep
        self._period = round(settings.period_s * 1e9)
        self._spin = round(settings.spin_s * 1e9)
        self._resync = round(settings.resync_after_s * 1e9)
        self._deadline = 0
        self._woke = 0
        self.ticks = 0
        self.misses = 0
        self.resyncs = 0
        self.skipped_periods = 0
        """Whole periods the last `wait` skipped by re-basing the schedule (0 without a
        resync): a wall-clock plant still steps for them. A late tick without a resync
        skips none: the following ticks catch up without sleeping."""
        self.longest_stall_ns = 0
        self._recent_stall_ns = 0
        self.wake_late = Histogram()
        self.work = Histogram()

    def start(self) -> None:
        """Deadline 0 is now; the first `wait` waits for now + period."""
        self._deadline = self._woke = self._now()

    def wait(self) -> bool:
        """Advance to the next deadline and wait for it; True when it was already missed."""
        now = self._now()
        self.work.add(now - self._woke)
        self._deadline += self._period
        self.ticks += 1
        if now > self._deadline:
            self.misses += 1
            late = now - self._deadline
            self.longest_stall_ns = max(self.longest_stall_ns, late)
            self._recent_stall_ns = max(self._recent_stall_ns, late)
            self.skipped_periods = 0
            if late > self._resync:
                self.skipped_periods = late // self._period
                self.resyncs += 1
                self._deadline = now
            self._woke = now
            return True
        self.skipped_periods = 0
        left = self._deadline - now
        if left > self._spin:
            self._sleep((left - self._spin) * 1e-9)
        woke = self._now()
        while woke < self._deadline:  # spin_s > 0 (or a sleep that returned early)
            woke = self._now()
        self.wake_late.add(woke - self._deadline)
        self._woke = woke
        return False

    def rebase(self) -> int:
        """Re-base the schedule on now (the current tick's deadline becomes now); returns how
        far behind the deadline it was [ns] (0 if not behind)."""
        now = self._now()
        behind = max(0, now - self._deadline)
        self._deadline = max(self._deadline, now)
        self._woke = now
        return behind

    def take_recent_stall_ns(self) -> int:
        """The longest lateness since the last call (then forgotten): per-window figures."""
        out, self._recent_stall_ns = self._recent_stall_ns, 0
        return out

    def now_ns(self) -> int:
        """The clock's time now (the same source as its deadlines)."""
        return self._now()

    @property
    def deadline_ns(self) -> int:
        """The deadline of the current tick (perf_counter_ns)."""
        return self._deadline

    def counters(self, prefix: str = "rt") -> dict[str, int]:
        """Histograms as NodeStats counters (``rt.wake_late.le_00100us``, ``rt.work...``)."""
        return {**self.wake_late.as_counters(f"{prefix}.wake_late"),
                **self.work.as_counters(f"{prefix}.work")}
