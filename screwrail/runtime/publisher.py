"""A publisher thread behind a bounded drop-oldest queue: a periodic loop never blocks on
the network.

The real-time loop hands each message to `QueuedPublisher.put` (an append under a lock) and
goes on; a thread of its own encodes and publishes in order. When the network (or the
router) falls behind, the oldest queued messages are dropped and counted, not the loop's
next deadline: on the motion path the newest state is what matters.
"""

from __future__ import annotations

import logging
import threading
from collections import deque

from schemas import Message
from screwrail.bus import Bus

log = logging.getLogger(__name__)

DEFAULT_CAPACITY = 2048
IDLE_WAKE_S = 0.05  # [s] the thread also looks at the queue this often (a missed flush)


class QueuedPublisher:
    """Publishes `(key, msg)` pairs on `bus` from its own thread, oldest first."""

    def __init__(self, bus: Bus, capacity: int = DEFAULT_CAPACITY, name: str = "publisher"):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.bus = bus
        self.capacity = capacity
        self._queue: deque[tuple[str, Message]] = deque()
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0
        self.published = 0
        self.failed = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, key: str, msg: Message, flush: bool = True) -> None:
        """Queue one message (drops the oldest when full). `flush=False`: do not wake the
        thread yet (a loop queues its period's messages, then calls `flush` once: one
        thread switch per period instead of one per message)."""
        with self._cond:
            if len(self._queue) >= self.capacity:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append((key, msg))
            if flush:
                self._cond.notify()

    def flush(self) -> None:
        """Wake the thread for what is queued."""
        with self._cond:
            if self._queue:
                self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait(IDLE_WAKE_S)
                if not self._queue and self._closed:
                    return
                batch = list(self._queue)
                self._queue.clear()
            for key, msg in batch:
                try:
                    self.bus.publish(key, msg)
                    self.published += 1
                except Exception:  # a closed session at shutdown: count, never raise
                    self.failed += 1
                    log.debug("publish on %s failed", key, exc_info=True)

    def close(self, timeout_s: float = 2.0) -> None:
        """Publish what is queued, then stop the thread."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout_s)

    def counters(self, prefix: str = "publisher") -> dict[str, int]:
        return {f"{prefix}.dropped": self.dropped, f"{prefix}.published": self.published,
                f"{prefix}.failed": self.failed}
