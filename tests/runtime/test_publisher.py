"""The publisher thread: the caller never blocks, order is kept, the oldest are dropped and
counted when the network falls behind."""

from __future__ import annotations

import threading
import time

from schemas import HapticFeedback, Message
from screwrail.bus import InMemoryBus
from screwrail.runtime.publisher import QueuedPublisher

KEY = "screwrail/pub/operator/haptic"


def _msg(i: int) -> HapticFeedback:
    return HapticFeedback(seq=i, stamp=0.0, strength=0.5, duration_s=0.1,
                          reason="wrench_warning")


def _wait(cond: object, what: str) -> None:
    deadline = time.monotonic() + 10.0
    while not cond():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def test_a_blocked_network_drops_the_oldest_and_never_blocks_the_caller() -> None:
    bus = InMemoryBus()
    release = threading.Event()
    got: list[int] = []
    timed_out: list[int] = []

    def slow(key: str, msg: Message) -> None:  # a subscriber that holds the publisher up
        if not release.wait(10.0):
            timed_out.append(msg.seq)  # the caller was blocked while we held the thread
        got.append(msg.seq)

    bus.subscribe(KEY, slow)
    pub = QueuedPublisher(bus, capacity=8)
    pub.put(KEY, _msg(0))
    _wait(lambda: not pub._queue, "the first message taken by the publisher thread")
    for i in range(1, 21):
        pub.put(KEY, _msg(i))  # the thread is stuck in message 0: these queue, then drop
    release.set()
    pub.close()
    assert got == [0, *range(13, 21)], got  # the 8 newest, in order
    assert pub.dropped == 12 and pub.published == 9
    assert not timed_out, "put waited for the blocked publisher thread"


def test_close_publishes_what_is_queued() -> None:
    bus = InMemoryBus()
    got: list[int] = []
    bus.subscribe(KEY, lambda k, m: got.append(m.seq))
    pub = QueuedPublisher(bus)
    for i in range(100):
        pub.put(KEY, _msg(i))
    pub.close()
    assert got == list(range(100)) and pub.dropped == 0
