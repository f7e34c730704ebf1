"""The harness's Observer counts a re-published safety event once (`n_events`), over a real
Zenoh router on loopback: the same event twice (an outbox replay), then new ones."""

from __future__ import annotations

import time

from reliability_harness import ROBOT, Observer, observe

from schemas import SafetyEvent, key_for
from screwrail.bus import ZenohBus, open_router

TIMEOUT = 30.0  # bound of every wait (never a timing assertion)


def trip(seq: int, stamp: float) -> SafetyEvent:
    return SafetyEvent(seq=seq, stamp=stamp, kind="watchdog_trip", source="simulator",
                       detail=f"trip {seq}", values={})


def test_observer_counts_a_replayed_event_once(zport: int) -> None:
    endpoint = f"tcp/127.0.0.1:{zport}"
    router = open_router([endpoint])
    try:
        with ZenohBus.connect(endpoint) as sub_bus, ZenohBus.connect(endpoint) as pub_bus:
            obs = Observer()
            observe(sub_bus, obs, keys=("events/safety",))
            k = key_for(SafetyEvent, ROBOT)
            first = trip(0, 0.5)
            # the probe is the first event itself: repeated until it arrives, counted once
            deadline = time.monotonic() + TIMEOUT
            while not obs.n_events("watchdog_trip") and time.monotonic() < deadline:
                pub_bus.publish(k, first)
                time.sleep(0.05)
            assert obs.n_events("watchdog_trip") == 1, "nothing reached the observer"
            pub_bus.publish(k, first)  # one more replay
            pub_bus.publish(k, trip(1, 0.7))  # a new event
            pub_bus.publish(k, trip(0, 9.0))  # a restarted simulator's seq 0
            obs.wait(lambda: obs.n_events("watchdog_trip") >= 3, TIMEOUT, "the new events")
            pub_bus.publish(k, trip(2, 9.5))  # after every copy above (in order per publisher)
            obs.wait(lambda: obs.n_events("watchdog_trip") >= 4, TIMEOUT, "the last event")
    finally:
        router.close()
    assert [(e.seq, e.stamp) for e in obs.events] == [(0, 0.5), (1, 0.7), (0, 9.0), (2, 9.5)]
    assert obs.event_dedupe.duplicates >= 1  # the replay (and probes that had arrived)
