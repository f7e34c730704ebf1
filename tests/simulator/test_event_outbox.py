"""The safety-event outbox's re-publication rule (pure; screwrail/runtime/event_outbox.py)."""

from __future__ import annotations

import pytest

from schemas import SafetyEvent
from screwrail.runtime.event_outbox import EventOutbox, OutboxSettings

A = frozenset({"router-a"})
B = frozenset({"router-b"})
NONE: frozenset[str] = frozenset()


def event(seq: int, kind: str = "watchdog_trip") -> SafetyEvent:
    return SafetyEvent(seq=seq, stamp=seq * 1e-3, kind=kind, source="simulator",  # type: ignore[arg-type]
                       detail=f"event {seq}", values={})


def outbox(**kw: object) -> EventOutbox:
    return EventOutbox(OutboxSettings(**{"poll_s": 0.5, "replay_after_s": (0.0, 1.0),
                                         "margin_s": 0.5, **kw}))  # type: ignore[arg-type]


def test_nothing_is_replayed_while_the_link_stays_up() -> None:
    ob = outbox()
    ob.record(event(0), 0.1)
    for i in range(10):
        assert ob.link(A, 0.5 * i) == []
    assert ob.reconnects == 0 and ob.republished == 0


def test_events_raised_during_an_outage_are_replayed_in_order_at_each_delay() -> None:
    ob = outbox()
    ob.record(event(0, "re_enabled"), 0.2)  # long before the outage: delivered
    assert ob.link(A, 5.0) == []  # last poll with the link up
    assert ob.link(NONE, 5.5) == []  # the router is gone
    ob.record(event(1), 5.6)
    ob.record(event(2, "re_enabled"), 6.0)
    assert ob.link(NONE, 6.0) == []
    first = ob.link(A, 6.5)  # back: replay now...
    assert [m.seq for m in first] == [1, 2]
    assert ob.link(A, 7.0) == []
    ob.record(event(3, "protective_stop"), 7.2)  # raised after the reconnection
    second = ob.link(A, 7.5)  # ...and again 1 s later, with the newer event
    assert [m.seq for m in second] == [1, 2, 3]
    assert ob.link(A, 8.0) == [] and ob.link(A, 20.0) == []  # no more replays
    assert ob.reconnects == 1 and ob.republished == 5


def test_events_just_before_the_outage_are_replayed_too() -> None:
    """A margin (here 0.5 s): an event published shortly before the last good poll may have
    been lost (a dead router is still listed for a while)."""
    ob = outbox()
    ob.record(event(0), 1.0)  # more than a poll period before the last good poll
    ob.record(event(1), 4.8)
    ob.link(A, 5.0)
    ob.link(NONE, 5.5)
    assert [m.seq for m in ob.link(A, 8.0)] == [1]


def test_a_new_router_id_is_a_reconnection_even_without_a_poll_seeing_none() -> None:
    ob = outbox()
    ob.link(A, 1.0)
    ob.record(event(7), 1.2)
    assert [m.seq for m in ob.link(B, 1.5)] == [7]
    assert ob.reconnects == 1


def test_the_outbox_is_bounded_and_keeps_the_newest() -> None:
    ob = outbox(capacity=3)
    ob.link(A, 0.0)
    ob.link(NONE, 0.5)
    for i in range(10):
        ob.record(event(i), 1.0 + i * 0.01)
    assert [m.seq for m in ob.kept] == [7, 8, 9]
    assert [m.seq for m in ob.link(A, 2.0)] == [7, 8, 9]


@pytest.mark.parametrize("kw", [{"capacity": 0}, {"poll_s": 0.0}, {"replay_after_s": ()},
                                {"replay_after_s": (-1.0,)}, {"margin_s": -1.0}])
def test_bad_settings_are_refused(kw: dict[str, object]) -> None:
    with pytest.raises(ValueError, match="outbox"):
        OutboxSettings(**kw)  # type: ignore[arg-type]
