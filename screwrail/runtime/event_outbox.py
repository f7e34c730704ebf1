"""Safety events survive a router outage: a bounded outbox (publishers), and the thin
router-link poll that drives it; receivers de-duplicate with `schemas.dedupe.EventDedupe`.

`events/safety` has no history on the bus: an event published while this client has no
router (the router was restarted, the link was cut) reaches nobody. The outbox keeps the
last `capacity` events this node published; the node reports the router link it sees
(`link`, the set of router ids, polled about once per `poll_s`); when the link comes back —
routers seen again after none, or a *different* router id (a restart shorter than the poll)
— every kept event raised since the last poll that saw the old link up, minus `margin_s`
(10 s: a killed router stays listed by the session for a while, and events in flight when
the link broke are lost too), is re-published, oldest first, at
each delay of `replay_after_s` after the reconnection (receivers reconnect on their own
schedule, a second or two apart). Events raised after the reconnection and before the last
replay are included (a receiver may not be back yet).

Re-published events are the same messages: same ``seq`` (the events key's counter of this
publisher), ``stamp``, kind and values. A receiver that must not double-count keeps a
`schemas.dedupe.EventDedupe`: key (bus key, ``source``, ``seq``, ``stamp``) — the stamp is
part of it because a restarted publisher starts ``seq`` at 0 again. A receiver that only
tracks "the latest event" (the operator bridge's re-enable flag) ends in the right state
because replays are in order and end with the newest event.

`EventOutbox` and the dedupe are pure (no clock, no I/O: the node passes the time and
does the publishing); `watch_router_link` is the node-side loop (Zenoh session info).
Used by the simulator and the controller (services/*/node.py).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from schemas import SafetyEvent

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OutboxSettings:
    """Bounds and timing of the event outbox (times in seconds of the node's clock)."""

    capacity: int = 64
    poll_s: float = 0.5
    replay_after_s: tuple[float, ...] = (0.0, 1.0, 3.0)
    margin_s: float = 10.0
    """Replay events from this long before the last poll that saw the old link: a killed
    router stays listed for a while (up to Zenoh's lease, 10 s by default)."""

    def __post_init__(self) -> None:
        if self.capacity < 1 or not self.poll_s > 0 or not self.replay_after_s or any(
                d < 0 for d in self.replay_after_s) or self.margin_s < 0:
            raise ValueError(f"bad outbox settings: {self}")


class EventOutbox:
    """The last `capacity` published events and the re-publication rule (module docstring)."""

    def __init__(self, settings: OutboxSettings = OutboxSettings()) -> None:
        self.settings = settings
        self._kept: deque[tuple[float, SafetyEvent]] = deque(maxlen=settings.capacity)
        self._routers: frozenset[str] | None = None  # None: not observed yet
        self._last_good: float | None = None  # last poll that saw the current link up
        self._replay_from: float | None = None  # events published after this are replayed
        self._replays: list[float] = []  # when the pending replays are due
        self.reconnects = 0
        self.republished = 0

    def record(self, msg: SafetyEvent, t: float) -> None:
        """`msg` was just published at time `t`."""
        self._kept.append((t, msg))

    @property
    def kept(self) -> list[SafetyEvent]:
        """The kept events, oldest first."""
        return [m for _, m in self._kept]

    def link(self, routers: frozenset[str], t: float) -> list[SafetyEvent]:
        """The router ids this client sees at time `t`; returns the events to re-publish now
        (oldest first; empty almost always)."""
        prev, self._routers = self._routers, routers
        if not routers:  # no router: whatever is published now is lost
            return []
        if prev is not None and routers != prev:  # back after none, or a new router
            self.reconnects += 1
            last = self._last_good if self._last_good is not None else t
            self._replay_from = last - self.settings.margin_s
            self._replays = sorted(t + d for d in self.settings.replay_after_s)
        self._last_good = t
        if not self._replays or self._replays[0] > t:
            return []
        while self._replays and self._replays[0] <= t:
            self._replays.pop(0)
        since = self._replay_from if self._replay_from is not None else t
        out = [m for tp, m in self._kept if tp > since]
        self.republished += len(out)
        return out


def watch_router_link(
    session: Any,
    outbox: EventOutbox,
    publish: Callable[[SafetyEvent], None],
    stop: threading.Event,
    lock: threading.Lock,
    clock: Callable[[], float],
    on_replay: Callable[[int], None] = lambda n: None,
) -> None:
    """Poll `session`'s router link (``session.info.routers_zid()``) every
    ``outbox.settings.poll_s`` until `stop` is set; re-publish (`publish`, under `lock`, the
    lock the node holds when it publishes and records an event) what the outbox returns.
    `on_replay(n)` is called after n events were re-published."""
    while not stop.wait(outbox.settings.poll_s):
        try:
            routers = frozenset(str(z) for z in session.info.routers_zid())
        except Exception:  # the session is closing
            log.debug("router link poll failed", exc_info=True)
            continue
        with lock:
            n_reconnects = outbox.reconnects
            replay = outbox.link(routers, clock())
            for msg in replay:
                publish(msg)
        if outbox.reconnects != n_reconnects:
            log.info("router link back (%s): safety events since the outage will be "
                     "re-published", ", ".join(sorted(routers)))
        if replay:
            on_replay(len(replay))
            log.info("re-published %d safety event(s), seq %d..%d", len(replay),
                     replay[0].seq, replay[-1].seq)
