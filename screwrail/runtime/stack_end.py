"""The end of a scenario, on the bus: how a whole stack ends by itself.

A scenario with an end (`Scenario.end_s`) makes the simulator stop stepping after that many
steps; its NodeStats then carry ``scenario_end = 1`` (a counter: 0 until the end). Every
node served by `screwrail.runtime.node.serve` (the simulator too) and the router watch the
simulator's NodeStats key and stop END_LINGER_S after they see it (the router 3 s later
still), so every service exits 0 within 10 s of the end (`docker compose up` ends,
`screwrail up` returns). The summary service stops at once: it exits first, which is what
`docker compose up --exit-code-from summary` needs (compose stops every other container as
soon as one exits).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from schemas import Message, NodeStats, key_for
from screwrail.bus import Bus, Subscription

log = logging.getLogger(__name__)

END_COUNTER = "scenario_end"
END_LINGER_S = 5.0  # [s] wall: services stay up this long after the end (summary first)
SIMULATOR = "simulator"


def is_end(msg: Message) -> bool:
    """True for the simulator's NodeStats after the scenario's last step."""
    return (isinstance(msg, NodeStats) and msg.service == SIMULATOR
            and msg.counters.get(END_COUNTER, 0) > 0)


def end_key(robot: str) -> str:
    return key_for(NodeStats, robot, SIMULATOR)


def watch_end(bus: Bus, robot: str, on_end: Callable[[], None],
              linger_s: float = 0.0) -> Subscription:
    """Call `on_end` once, `linger_s` [s] after the scenario's end is seen on `bus`."""
    seen = False

    def cb(key: str, msg: Message) -> None:
        nonlocal seen
        if is_end(msg) and not seen:
            seen = True
            log.info("scenario ended (simulator's stats): stopping in %.0f s", linger_s)
            if linger_s > 0:
                timer = threading.Timer(linger_s, on_end)
                timer.daemon = True
                timer.start()
            else:
                on_end()

    return bus.subscribe(end_key(robot), cb)
