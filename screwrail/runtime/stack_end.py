"""The end of a scenario, on the bus: how a whole stack ends by itself.

A scenario with an end (`Scenario.end_s`) makes the simulator stop after that many steps;
its last NodeStats then carries ``scenario_end = 1`` (a counter: 0 until the end). Every
node served by `screwrail.runtime.node.serve`, and the router, watch the simulator's
NodeStats key and stop when they see it, so every service exits 0 shortly after the end
(`docker compose up` ends, `screwrail up` returns).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from schemas import Message, NodeStats, key_for
from screwrail.bus import Bus, Subscription

log = logging.getLogger(__name__)

END_COUNTER = "scenario_end"
SIMULATOR = "simulator"


def is_end(msg: Message) -> bool:
    """True for the simulator's NodeStats after the scenario's last step."""
    return (isinstance(msg, NodeStats) and msg.service == SIMULATOR
            and msg.counters.get(END_COUNTER, 0) > 0)


def end_key(robot: str) -> str:
    return key_for(NodeStats, robot, SIMULATOR)


def watch_end(bus: Bus, robot: str, on_end: Callable[[], None]) -> Subscription:
    """Call `on_end` once when the scenario's end is seen on `bus`."""
    seen = False

    def cb(key: str, msg: Message) -> None:
        nonlocal seen
        if is_end(msg) and not seen:
            seen = True
            log.info("scenario ended (simulator's stats): stopping")
            on_end()

    return bus.subscribe(end_key(robot), cb)
