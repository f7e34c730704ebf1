"""Command watchdog for the real-time clock (pure: the caller says when steps and commands happen).

It counts the simulator's OWN steps since the last fresh command, so a stall of the simulator
process does not age commands. States:
- ``WAITING``: no command yet since start -> safe hold, no fault (a robot starts held).
- ``RUNNING``: commands are fresh; N steps (default 20) without one -> ``TRIPPED`` + a
  ``watchdog_trip`` event.
- ``TRIPPED``: safe hold. Recovery needs BOTH fresh commands again (at least
  ``recovery_commands`` since the trip and none missed for N steps) AND an explicit
  :meth:`re_enable` (the operator's request, forwarded by the controller / supervisor).
Freshness itself is the caller's rule (sequence number answering the last state, or the
receiver's clock), never a comparison of two hosts' clocks.
"""

from __future__ import annotations

from enum import StrEnum

from schemas import budgets
from services.simulator.safety import EventKind, SafetyEventRecord

DEFAULT_LIMIT_STEPS = budgets.WATCHDOG_PERIODS


class WatchdogState(StrEnum):
    WAITING = "waiting"
    RUNNING = "running"
    TRIPPED = "tripped"


class Watchdog:
    """Counts own steps since the last fresh command; trips at ``limit_steps``."""

    def __init__(self, limit_steps: int = DEFAULT_LIMIT_STEPS, recovery_commands: int = 5) -> None:
        if limit_steps < 1 or recovery_commands < 1:
            raise ValueError(
                f"limit_steps ({limit_steps}) and recovery_commands ({recovery_commands}) "
                "must be >= 1"
            )
        self.limit_steps = limit_steps
        self.recovery_commands = recovery_commands
        self.state = WatchdogState.WAITING
        self.steps_since_command = 0
        self.commands_since_trip = 0
        self.trips = 0
        self._fresh = False

    @property
    def hold(self) -> bool:
        """True when the robot must be in safe hold."""
        return self.state is not WatchdogState.RUNNING

    def fresh_command(self) -> None:
        """A fresh command arrived (call before :meth:`tick` of the step that applies it)."""
        self.steps_since_command = 0
        self._fresh = True
        if self.state is WatchdogState.WAITING:
            self.state = WatchdogState.RUNNING
        elif self.state is WatchdogState.TRIPPED:
            self.commands_since_trip += 1

    def tick(self, sim_step: int, t: float) -> SafetyEventRecord | None:
        """One simulator step happened; returns the trip event when it trips.

        A step that applied a fresh command does not count; the N-th consecutive step
        without one trips.
        """
        if self._fresh:
            self._fresh = False
        else:
            self.steps_since_command += 1
        if self.state is WatchdogState.TRIPPED and self.steps_since_command >= self.limit_steps:
            self.commands_since_trip = 0  # commands stopped again: recovery starts over
        if self.state is WatchdogState.RUNNING and self.steps_since_command >= self.limit_steps:
            self.state = WatchdogState.TRIPPED
            self.commands_since_trip = 0
            self.trips += 1
            return SafetyEventRecord(
                t,
                sim_step,
                EventKind.WATCHDOG_TRIP,
                f"no fresh torque command for {self.steps_since_command} simulator steps "
                f"(limit {self.limit_steps}): safe hold until fresh commands and a re-enable",
                {"steps_without_command": float(self.steps_since_command)},
            )
        return None

    def can_re_enable(self) -> bool:
        """Fresh commands are flowing again (enough of them, none missing)."""
        return (
            self.state is WatchdogState.TRIPPED
            and self.commands_since_trip >= self.recovery_commands
            and self.steps_since_command < self.limit_steps
        )

    def re_enable(self, sim_step: int, t: float) -> SafetyEventRecord | None:
        """Explicit re-enable; returns the ``re_enabled`` event, or None if refused."""
        if not self.can_re_enable():
            return None
        self.state = WatchdogState.RUNNING
        self.commands_since_trip = 0
        return SafetyEventRecord(
            t, sim_step, EventKind.RE_ENABLED, "watchdog re-enabled after fresh commands", {}
        )
