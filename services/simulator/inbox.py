"""Messages of one key, queued by the transport and decoded on the caller's thread (polling).

The real-time loop reads its torque commands this way instead of through a Python callback:
with a callback, each sample makes a Zenoh thread take the GIL, decode and lock while the loop
runs (or wakes); polled, Zenoh's Rust thread only queues bytes and the loop decodes them when
it is ready, in its own thread (docs/performance.md, "callbacks vs polling").

On a `ZenohBus` the subscriber has a Zenoh ring channel (the oldest samples are dropped when
full: after a stall the newest commands matter); on a bus without a Zenoh session
(`InMemoryBus`, unit tests) a callback queues the decoded messages instead. Payloads that do
not decode are counted in the bus's stats exactly like the bus's own subscriptions do
(``received``, ``rejected.<reason>``).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from typing import Any

from schemas import Message, SchemaError, decode
from screwrail.bus import Bus

log = logging.getLogger(__name__)

DEFAULT_CAPACITY = 64


class PolledInbox:
    """Valid messages on `key` since the last `drain`, oldest first."""

    def __init__(self, bus: Bus, key: str, capacity: int = DEFAULT_CAPACITY) -> None:
        self.bus = bus
        self.key = key
        self._sub: Any = None
        self._queue: deque[Message] = deque(maxlen=capacity)
        self._lock = threading.Lock()
        session = getattr(bus, "session", None)
        if session is not None:
            import zenoh

            self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))
            self.polled = True
        else:
            self._handle = bus.subscribe(key, self._queued)
            self.polled = False

    def _queued(self, key: str, msg: Message) -> None:
        with self._lock:
            self._queue.append(msg)

    def drain(self) -> list[Message]:
        """Every valid message received since the last call (decoded here when polled)."""
        if self._sub is None:
            with self._lock:
                out = list(self._queue)
                self._queue.clear()
            return out
        out = []
        stats = self.bus.stats
        while True:
            sample = self._sub.try_recv()
            if sample is None:
                return out
            stats.add("received")
            key = str(sample.key_expr)
            try:
                out.append(decode(key, sample.payload.to_bytes(), joints=self.bus.joints))
            except SchemaError as exc:
                stats.add(f"rejected.{exc.reason}")
                if stats.should_log(f"rejected.{exc.reason}"):
                    log.warning("rejected payload on %s: %s (%d so far with this reason)", key,
                                exc, stats.get(f"rejected.{exc.reason}"))

    def close(self) -> None:
        """Undeclare (idempotent; the bus's close also ends it)."""
        sub, self._sub = self._sub, None
        if sub is not None:
            try:
                sub.undeclare()
            except Exception:  # the session is already closed
                log.debug("inbox undeclare after session close", exc_info=True)
        elif not self.polled:
            self._handle.close()
