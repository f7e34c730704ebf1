"""Moved: the safety-event outbox is shared, `screwrail.runtime.event_outbox` (re-exported
here for the simulator's tests)."""

from screwrail.runtime.event_outbox import EventOutbox, OutboxSettings

__all__ = ["EventOutbox", "OutboxSettings"]
