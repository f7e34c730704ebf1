"""Watchdog: trips after N own steps without a fresh command; recovery needs both."""

from __future__ import annotations

import pytest

from services.simulator.safety import EventKind
from services.simulator.watchdog import Watchdog, WatchdogState


def _run(wd: Watchdog, steps: int, command: bool, start: int = 0) -> list:  # type: ignore[type-arg]
    events = []
    for k in range(start, start + steps):
        if command:
            wd.fresh_command()
        e = wd.tick(k, k * 1e-3)
        if e is not None:
            events.append(e)
    return events


def test_waits_held_until_the_first_command_without_a_fault() -> None:
    wd = Watchdog(limit_steps=20)
    assert _run(wd, 100, command=False) == []
    assert wd.hold and wd.state is WatchdogState.WAITING
    _run(wd, 1, command=True)
    assert not wd.hold


def test_trips_after_exactly_n_steps_without_command() -> None:
    wd = Watchdog(limit_steps=20)
    _run(wd, 10, command=True)
    assert _run(wd, 19, command=False) == []
    assert not wd.hold
    events = _run(wd, 1, command=False)
    assert [e.kind for e in events] == [EventKind.WATCHDOG_TRIP]
    assert events[0].values["steps_without_command"] == 20
    assert wd.hold and wd.trips == 1
    assert _run(wd, 50, command=False) == []  # one event per trip


def test_a_command_every_19_steps_never_trips() -> None:
    wd = Watchdog(limit_steps=20)
    for k in range(100):
        wd.fresh_command()
        assert _run(wd, 19, command=False, start=19 * k) == []
    assert wd.trips == 0


def test_recovery_needs_fresh_commands_and_an_explicit_re_enable() -> None:
    wd = Watchdog(limit_steps=20, recovery_commands=5)
    _run(wd, 5, command=True)
    _run(wd, 20, command=False)
    assert wd.state is WatchdogState.TRIPPED
    assert wd.re_enable(25, 0.025) is None  # no fresh commands yet
    _run(wd, 4, command=True)
    assert wd.re_enable(29, 0.029) is None  # not enough
    _run(wd, 1, command=True)
    assert wd.hold  # commands alone do not release it
    ev = wd.re_enable(30, 0.030)
    assert ev is not None and ev.kind is EventKind.RE_ENABLED
    assert not wd.hold


def test_commands_stopping_again_resets_recovery() -> None:
    wd = Watchdog(limit_steps=20, recovery_commands=5)
    _run(wd, 5, command=True)
    _run(wd, 20, command=False)
    _run(wd, 6, command=True)
    _run(wd, 20, command=False)
    assert not wd.can_re_enable()
    assert wd.re_enable(100, 0.1) is None


def test_rejects_bad_limits() -> None:
    with pytest.raises(ValueError, match="limit_steps"):
        Watchdog(limit_steps=0)
