"""The telemetry node: every key of one robot from the bus into the telemetry core.

    screwrail run telemetry --record out/demo.rrd [--spawn | --viewer URL]
    python -m services.telemetry.node --record out/demo.rrd

One subscription, ``screwrail/{robot}/**`` (schemas.keys.all_keys_for), covers every row of
the key table. The bus decodes: an invalid payload never reaches the core and is counted by
the bus under ``rejected.<reason>``. Every `--stats-period` the node's counters (its bus's
as ``bus.<name>``) are logged to telemetry/<counter> and published as NodeStats on
``stats/telemetry``. Receive times are this process's monotonic clock. No math here.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from schemas import Message, all_keys_for
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env
from screwrail.runtime.node import Node, serve
from services.telemetry.config import TelemetryConfig
from services.telemetry.core import Telemetry
from services.telemetry.sinks import open_recording

log = logging.getLogger(__name__)

SERVICE = "telemetry"


class TelemetryNode(Node):
    """Feeds a `Telemetry` core from a bus; serialises the bus's callback threads."""

    def __init__(
        self,
        cfg: NodeConfig,
        bus: Bus,
        core: Telemetry,
        clock: Callable[[], float] = time.monotonic,
        duration_s: float | None = None,
    ) -> None:
        super().__init__(cfg, bus)
        self.core = core
        self.clock = clock
        self.duration_s = duration_s
        self._core_lock = threading.Lock()
        self.subscribe_raw(all_keys_for(cfg.robot), self.on_message)

    def on_message(self, key: str, msg: Message) -> None:
        """Bus callback: stamp the receive time, hand the message to the core."""
        receive_time = self.clock()
        with self._core_lock:
            self.core.handle(key, msg, receive_time)
        self.count("messages")

    def counters(self) -> dict[str, int]:
        """Node and bus counters, plus ``duplicate_events`` (re-published safety events
        dropped by the core)."""
        out = super().counters()
        with self._core_lock:
            out["duplicate_events"] = self.core.counts().duplicate_events
        return out

    def publish_stats(self) -> None:
        """Log the node's and its bus's counters into the recording, then publish NodeStats."""
        counters = self.counters()
        with self._core_lock:
            self.core.log_counters(counters, self.clock())
        super().publish_stats()

    def run(self) -> None:
        """Publish stats until stopped (SIGINT/SIGTERM) or `duration_s` has passed."""
        self.start_stats()
        self.stop_event.wait(self.duration_s)
        self.stop_event.set()

    def close_recording(self) -> None:
        """Complete the recording (flush + disconnect its sinks)."""
        with self._core_lock:
            self.core.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags (common runtime flags + outputs and decimation)."""
    add_common_arguments(parser)
    parser.add_argument("--record", type=Path, metavar="FILE.rrd",
                        default=env("TELEMETRY_RECORD") or None,
                        help="save the recording to this file (env TELEMETRY_RECORD)")
    parser.add_argument("--spawn", action="store_true", help="start a local Rerun viewer")
    parser.add_argument("--viewer", metavar="URL", default=env("TELEMETRY_VIEWER") or None,
                        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy "
                        "(env TELEMETRY_VIEWER)")
    parser.add_argument("--decimation", type=int, default=TelemetryConfig.decimation,
                        help="log every Nth message of the 1 kHz streams (default %(default)s)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="stop after S seconds (default: until SIGINT/SIGTERM)")


def run(args: argparse.Namespace) -> int:
    """Open the recording and the bus, run until stopped, complete the recording."""
    if args.record is None and not args.spawn and args.viewer is None:
        log.error("telemetry needs an output: --record FILE.rrd, --spawn or --viewer URL")
        return 2
    if args.record is not None:
        folder = args.record.parent if str(args.record.parent) else Path(".")
        # a folder that does not exist yet is made (as the summary makes its own); one that
        # cannot be made is reported just below, as missing or not writable
        with contextlib.suppress(OSError):
            folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK | os.X_OK):
            log.error("telemetry: cannot write the recording %s: folder %s is %s by uid %d",
                      args.record, folder,
                      "missing" if not folder.exists() else "not writable", os.getuid())
            return 2
    config = TelemetryConfig(decimation=args.decimation)
    core = Telemetry(open_recording(record=args.record, spawn=args.spawn, connect=args.viewer,
                                    config=config), config)
    nodes: list[TelemetryNode] = []

    def make(cfg: NodeConfig, bus: Bus) -> TelemetryNode:
        nodes.append(TelemetryNode(cfg, bus, core, duration_s=args.duration))
        return nodes[-1]

    try:
        code = serve(node_config(SERVICE, args), make)
    finally:
        # under the node's lock: a bus callback or the stats thread may still be adding rows
        # (the bus's threads outlive `serve` by a little), which raised in the flush before
        if nodes:
            nodes[-1].close_recording()
        else:
            core.close()
    counts = core.counts()
    log.info("telemetry: handled %s; logged %s; rejected %s", dict(counts.handled),
             dict(counts.logged), dict(counts.rejected))
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m services.telemetry.node``."""
    parser = argparse.ArgumentParser(prog="telemetry", description=(__doc__ or "").split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
