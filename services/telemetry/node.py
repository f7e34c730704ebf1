"""The telemetry node: every key of one robot from the bus into the telemetry core.

    screwrail telemetry --robot indy7 --record out/demo.rrd [--spawn | --connect URL]
    python -m services.telemetry.node --record out/demo.rrd

One subscription, ``screwrail/{robot}/**`` (schemas.keys.all_keys_for), covers every row of
the key table. The bus decodes: an invalid payload never reaches the core and is counted by
the bus under ``rejected.<reason>``; those counters, and the bus's ``received`` and
``callback_errors``, are logged every `stats_period_s` to telemetry/<counter> and published
as this node's NodeStats on ``stats/telemetry``. No math here.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Protocol

from schemas import Message, NodeStats, all_keys_for, key_for
from screwrail.bus import DEFAULT_ENDPOINT, BusStats, Subscription, ZenohBus
from services.telemetry.config import TelemetryConfig
from services.telemetry.core import Telemetry
from services.telemetry.sinks import open_recording

log = logging.getLogger(__name__)

SERVICE = "telemetry"
STATS_PERIOD_S = 1.0


class TelemetryBus(Protocol):
    """What the node needs from screwrail.bus (ZenohBus and InMemoryBus both fit)."""

    stats: BusStats

    def subscribe(
        self, key_expr: str, callback: Callable[[str, Message], None]
    ) -> Subscription: ...

    def publish(self, key: str, msg: Message) -> None: ...


class TelemetryNode:
    """Feeds a `Telemetry` core from a bus; serialises the bus's callback threads."""

    def __init__(
        self,
        bus: TelemetryBus,
        core: Telemetry,
        robot: str,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.bus = bus
        self.core = core
        self.robot = robot
        self.clock = clock
        self._lock = threading.Lock()
        self._subscription: Subscription | None = None
        self._stats_key = key_for(NodeStats, robot, SERVICE)
        self._stats_seq = 0
        self.callback_errors = 0

    def start(self) -> None:
        """Subscribe to every key of the robot."""
        if self._subscription is None:
            self._subscription = self.bus.subscribe(all_keys_for(self.robot), self.on_message)

    def on_message(self, key: str, msg: Message) -> None:
        """Bus callback: stamp the receive time, hand the message to the core."""
        receive_time = self.clock()
        with self._lock:
            self.core.handle(key, msg, receive_time)

    def publish_stats(self) -> None:
        """Log the bus's counters into the recording and publish them as NodeStats."""
        counters = self.bus.stats.counters()
        now = self.clock()
        with self._lock:
            self.core.log_counters(counters, now)
        self.bus.publish(self._stats_key, NodeStats(
            seq=self._stats_seq, stamp=now, service=SERVICE, counters=counters))
        self._stats_seq += 1

    def run(self, stop: threading.Event, duration_s: float | None = None,
            stats_period_s: float = STATS_PERIOD_S) -> None:
        """Start, then publish stats every `stats_period_s` until `stop` or `duration_s`."""
        self.start()
        end = None if duration_s is None else self.clock() + duration_s
        while not stop.wait(stats_period_s):
            self.publish_stats()
            if end is not None and self.clock() >= end:
                break
        self.publish_stats()

    def close(self) -> None:
        """Unsubscribe and complete the recording (flush + disconnect its sinks)."""
        if self._subscription is not None:
            self._subscription.close()
            self._subscription = None
        with self._lock:
            self.core.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags (also used by `screwrail run telemetry` if the runtime wires it)."""
    parser.add_argument("--robot", default=os.environ.get("SCREWRAIL_ROBOT", "indy7"),
                        help="robot id in the keys (env SCREWRAIL_ROBOT; default indy7)")
    parser.add_argument("--zenoh", default=os.environ.get("ZENOH_CONNECT", DEFAULT_ENDPOINT),
                        help=f"router endpoint(s), comma-separated (env ZENOH_CONNECT; "
                             f"default {DEFAULT_ENDPOINT})")
    parser.add_argument("--record", type=Path, metavar="FILE.rrd", help="save to this file")
    parser.add_argument("--spawn", action="store_true", help="start a local Rerun viewer")
    parser.add_argument("--connect", metavar="URL",
                        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    parser.add_argument("--decimation", type=int, default=TelemetryConfig.decimation,
                        help="log every Nth message of the 1 kHz streams (default %(default)s)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="stop after S seconds (default: until SIGINT/SIGTERM)")


def run_from_args(args: argparse.Namespace) -> int:
    """Open the recording and the bus, run until stopped, close both."""
    if args.record is None and not args.spawn and args.connect is None:
        log.error("telemetry needs an output: --record FILE.rrd, --spawn or --connect URL")
        return 2
    config = TelemetryConfig(decimation=args.decimation)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    core = Telemetry(open_recording(record=args.record, spawn=args.spawn,
                                    connect=args.connect, config=config), config)
    try:
        bus = ZenohBus.connect(args.zenoh)
    except ConnectionError:
        core.close()
        raise
    with bus:
        node = TelemetryNode(bus, core, args.robot)
        try:
            node.run(stop, duration_s=args.duration)
        finally:
            node.close()
    counts = core.counts()
    log.info("telemetry done: handled %s, logged %s", dict(counts.handled), dict(counts.logged))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m services.telemetry.node``."""
    parser = argparse.ArgumentParser(prog="telemetry", description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return run_from_args(args)


if __name__ == "__main__":
    sys.exit(main())
