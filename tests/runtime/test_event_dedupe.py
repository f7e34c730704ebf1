"""Receivers count a re-published safety event once (screwrail.runtime.event_outbox's
EventDedupe): the pure rule, and the telemetry node over a real Zenoh router on loopback."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest

from schemas import ControllerMode, SafetyEvent, key_for
from schemas.dedupe import EventDedupe
from screwrail.bus import ZenohBus, open_router
from screwrail.runtime.config import NodeConfig
from services.telemetry import Telemetry, open_recording
from services.telemetry.node import SERVICE, TelemetryNode

R = "dedupe"
TIMEOUT = 30.0  # bound of every wait (never a timing assertion)


def event(seq: int, stamp: float, source: str = "simulator") -> SafetyEvent:
    return SafetyEvent(seq=seq, stamp=stamp, kind="watchdog_trip", source=source,
                       detail=f"trip {seq}", values={"steps": float(seq)})


def test_dedupe_key_is_key_source_seq_and_stamp() -> None:
    d = EventDedupe(capacity=8)
    k = key_for(SafetyEvent, R)
    assert d.first(k, event(0, 1.0))
    assert not d.first(k, event(0, 1.0))  # the outbox's copy
    assert d.first(k, event(0, 5.0))  # a restarted publisher: seq 0 again, a new stamp
    assert d.first(k, event(0, 1.0, source="controller"))  # another publisher's seq 0
    assert d.first(key_for(SafetyEvent, "other"), event(0, 1.0))  # another robot
    assert d.duplicates == 1


def test_dedupe_memory_is_bounded_to_the_last_capacity_keys() -> None:
    d = EventDedupe(capacity=3)
    k = key_for(SafetyEvent, R)
    for seq in range(5):
        assert d.first(k, event(seq, float(seq)))
    assert len(d._seen) == 3 and len(d._order) == 3
    assert not d.first(k, event(4, 4.0)) and not d.first(k, event(2, 2.0))
    assert d.first(k, event(0, 0.0))  # forgotten: older than the last 3
    with pytest.raises(ValueError, match="capacity"):
        EventDedupe(capacity=0)


def test_telemetry_over_zenoh_records_a_replayed_event_once(
    tmp_path: Path, port: int, wait: Callable[[Callable[[], bool], str], None]
) -> None:
    """Publish an event, the same event again (an outbox replay), a new one and a restarted
    publisher's seq 0: telemetry handles and logs 3, counts 1 duplicate."""
    endpoint = f"tcp/127.0.0.1:{port}"
    router = open_router([endpoint])
    try:
        with ZenohBus.connect(endpoint) as sub_bus, ZenohBus.connect(endpoint) as pub_bus:
            core = Telemetry(open_recording(record=tmp_path / "events.rrd"))
            node = TelemetryNode(NodeConfig(SERVICE, robot=R), sub_bus, core)
            probe = ControllerMode(seq=0, stamp=0.0, mode="N1", enabled=True,
                                   requested_by="test")
            deadline = time.monotonic() + TIMEOUT  # the subscription propagates
            while not core.counts().handled and time.monotonic() < deadline:
                pub_bus.publish(key_for(ControllerMode, R), probe)
                time.sleep(0.05)
            assert core.counts().handled, "nothing reached telemetry through the router"
            k = key_for(SafetyEvent, R)
            sent = [event(0, 0.5), event(0, 0.5), event(1, 0.7), event(0, 9.0)]
            for msg in sent:
                pub_bus.publish(k, msg)

            def arrived() -> int:
                c = core.counts()
                return c.handled.get("safety_event", 0) + c.duplicate_events

            wait(lambda: arrived() >= len(sent), "the four events")
            counts = core.counts()
            dup = node.counters()["duplicate_events"]
            node.close_recording()
    finally:
        router.close()
    assert counts.handled["safety_event"] == 3 and counts.logged["safety_event"] == 3
    assert counts.duplicate_events == 1 and dup == 1
