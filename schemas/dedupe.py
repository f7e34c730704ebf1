"""Receiver-side de-duplication of safety events: an outbox (`screwrail.runtime.event_outbox`)
re-publishes its events after a router outage, so a receiver counts each event once by its
key (bus key, source, seq, stamp). Pure: no I/O, no clock."""

from __future__ import annotations

from collections import deque

from schemas.supervision import SafetyEvent

EventKey = tuple[str, str, int, float]


class EventDedupe:
    """Receiver side: remembers the last `capacity` event keys (bus key, source, seq, stamp)
    and tells a first arrival from a re-published copy. Bounded: a key older than the last
    `capacity` distinct events is forgotten (a replay that old would count again; the
    outbox replays at most its own capacity, 64 by default, so keep this larger)."""

    def __init__(self, capacity: int = 1024) -> None:
        if capacity < 1:
            raise ValueError(f"dedupe capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._order: deque[EventKey] = deque()
        self._seen: set[EventKey] = set()
        self.duplicates = 0

    @staticmethod
    def key_of(key: str, msg: SafetyEvent) -> EventKey:
        return (key, msg.source, msg.seq, msg.stamp)

    def first(self, key: str, msg: SafetyEvent) -> bool:
        """True the first time this event (received on bus key `key`) is seen; False for a
        copy (counted in `duplicates`)."""
        k = self.key_of(key, msg)
        if k in self._seen:
            self.duplicates += 1
            return False
        self._seen.add(k)
        self._order.append(k)
        if len(self._order) > self.capacity:
            self._seen.discard(self._order.popleft())
        return True
