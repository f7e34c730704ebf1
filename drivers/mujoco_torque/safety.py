"""The driver's safety state machine (pure: no clock, no bus; one call per tick).

From the contract's "Safety behaviour a driver must implement":

- start-up: held (``safe_hold``) without a fault until the first fresh command;
- watchdog: more than N own ticks without a fresh command while following -> hold +
  ``watchdog_trip``; the newest command is held until then (zero-order hold);
- protective stop: |f| > force limit or |n| > moment limit on the measured wrench -> latch
  ``protective_stop`` + event;
- release of either latch only on an explicit re-enable request, and only while commands
  are fresh again (at least `recover_commands` since the latch, none missing for N ticks)
  and the wrench is below the limits; else the request is refused (not remembered).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Status = Literal["ok", "safe_hold", "protective_stop", "fault"]


@dataclass(frozen=True)
class SafetyLimits:
    watchdog_steps: int = 20
    force_limit_N: float = 100.0
    moment_limit_Nm: float = 30.0
    recover_commands: int = 5

    def __post_init__(self) -> None:
        if self.watchdog_steps < 1 or self.recover_commands < 1:
            raise ValueError("watchdog_steps and recover_commands must be >= 1")
        if not (self.force_limit_N > 0 and self.moment_limit_Nm > 0):
            raise ValueError("the protective-stop limits must be > 0")


@dataclass(frozen=True)
class Event:
    """A safety event to publish (kind as in schemas.SafetyEvent)."""

    kind: Literal["protective_stop", "watchdog_trip", "re_enabled"]
    detail: str
    values: dict[str, float]


@dataclass
class DriverSafety:
    """Per-tick decision: follow the newest command (``ok``) or hold."""

    limits: SafetyLimits = field(default_factory=SafetyLimits)
    commanded: bool = False
    latch: Status | None = None
    since_fresh: int = 0
    fresh_since_latch: int = 0
    counters: dict[str, int] = field(default_factory=lambda: {
        "watchdog_trips": 0, "protective_stops": 0, "missing_commands": 0,
        "refused_re_enables": 0, "re_enables": 0})

    @property
    def status(self) -> Status:
        if self.latch is not None:
            return self.latch
        return "ok" if self.commanded else "safe_hold"

    def tick(self, fresh: bool, enable_requested: bool, force_norm: float,
             moment_norm: float) -> list[Event]:
        """Advance one tick: `fresh` = a new command arrived since the last tick; the wrench
        norms are the last measured ones. Returns the events of this tick; `status` then says
        whether this tick follows the command."""
        lim = self.limits
        events: list[Event] = []
        if fresh:
            self.since_fresh = 0
            self.fresh_since_latch += 1
            self.commanded = True
        else:
            self.since_fresh += 1
            if self.commanded and self.latch is None:
                self.counters["missing_commands"] += 1
        over = force_norm > lim.force_limit_N or moment_norm > lim.moment_limit_Nm
        if over and self.latch != "protective_stop":
            self._latch("protective_stop")
            self.counters["protective_stops"] += 1
            events.append(Event("protective_stop",
                                f"wrench above the limits ({lim.force_limit_N:g} N, "
                                f"{lim.moment_limit_Nm:g} N m): latched in safe hold",
                                {"force_norm_N": force_norm, "moment_norm_Nm": moment_norm}))
        elif self.latch is None and self.commanded and self.since_fresh > lim.watchdog_steps:
            self._latch("safe_hold")
            self.counters["watchdog_trips"] += 1
            events.append(Event("watchdog_trip",
                                f"no fresh command for {self.since_fresh} ticks "
                                f"(N = {lim.watchdog_steps}): safe hold",
                                {"steps_without_command": float(self.since_fresh)}))
        if enable_requested and self.latch is not None:
            ready = (self.fresh_since_latch >= lim.recover_commands
                     and self.since_fresh <= lim.watchdog_steps and not over)
            if ready:
                events.append(Event("re_enabled", f"released from {self.latch} on request",
                                    {"force_norm_N": force_norm,
                                     "moment_norm_Nm": moment_norm}))
                self.latch = None
                self.counters["re_enables"] += 1
            else:
                self.counters["refused_re_enables"] += 1
        return events

    def _latch(self, status: Status) -> None:
        self.latch = status
        self.fresh_since_latch = 0
