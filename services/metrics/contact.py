"""Contact force / moment norms of a wrench trajectory, and safety-event counts."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

PROTECTIVE_STOP = "protective_stop"  # schemas.supervision.SafetyEventKind


@dataclass(frozen=True)
class WrenchStats:
    """Norms of the contact wrench over a run (sensor frame, tool weight compensated)."""

    force_peak_N: float
    force_rms_N: float
    moment_peak_Nm: float
    moment_rms_Nm: float
    samples: int


def wrench_stats(wrenches: ArrayLike) -> WrenchStats:
    """Peak and RMS of |f| and |n| for wrenches (N, 6) in (f, n) order [N, Nm]."""
    w = np.asarray(wrenches, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != 6 or w.shape[0] == 0:
        raise ValueError(f"wrenches must have shape (N>0, 6) in (f, n) order, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("wrenches contain NaN or Inf")
    f = np.linalg.norm(w[:, :3], axis=1)
    n = np.linalg.norm(w[:, 3:], axis=1)
    return WrenchStats(
        float(f.max()),
        float(np.sqrt(np.mean(f**2))),
        float(n.max()),
        float(np.sqrt(np.mean(n**2))),
        int(w.shape[0]),
    )


class HasKind(Protocol):
    """Anything with a `kind` (schemas.SafetyEvent and friends)."""

    @property
    def kind(self) -> str: ...


@dataclass(frozen=True)
class EventCounts:
    """How many events of each kind a run raised (every trip is counted, never hidden)."""

    protective_stops: int
    by_kind: tuple[tuple[str, int], ...]  # sorted (kind, count) pairs

    def count(self, kind: str) -> int:
        return dict(self.by_kind).get(kind, 0)


def count_events(events: Iterable[HasKind | str]) -> EventCounts:
    """Count safety events by kind (objects with `.kind`, or the kind strings themselves)."""
    counts: dict[str, int] = {}
    for event in events:
        kind = event if isinstance(event, str) else event.kind
        counts[kind] = counts.get(kind, 0) + 1
    return EventCounts(counts.get(PROTECTIVE_STOP, 0), tuple(sorted(counts.items())))


def count_protective_stops(events: Iterable[HasKind | str]) -> int:
    """Number of protective-stop events in the list."""
    return count_events(events).protective_stops


def count_status_onsets(statuses: Iterable[str], status: str = PROTECTIVE_STOP) -> int:
    """Number of times a status stream (e.g. JointState.status per sample) enters `status`."""
    onsets, previous = 0, None
    for s in statuses:
        if s == status and previous != status:
            onsets += 1
        previous = s
    return onsets
