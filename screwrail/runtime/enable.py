"""`screwrail enable`: the supervisor's re-enable (after a watchdog trip, fault or protective
stop). Publishes ControllerMode(enabled=true, requested_by="re_enable": the controller keeps
its configuration; with --mode, requested_by="supervisor" and that mode) a few times; the
simulator re-enables at its next step if fresh commands are flowing again (watchdog rule),
else it refuses (counted) and the request must be repeated. The operator's way is a press of
the device's enable button (the operator bridge publishes the same message)."""

from __future__ import annotations

import argparse
import logging
import time

from schemas import ControllerMode, key_for
from screwrail.bus import Bus
from screwrail.runtime.config import add_common_arguments, node_config

log = logging.getLogger(__name__)


def request_enable(bus: Bus, robot: str, mode: str, seq: int, requested_by: str = "supervisor",
                   stamp: float | None = None) -> None:
    """Publish one re-enable request."""
    bus.publish(
        key_for(ControllerMode, robot),
        ControllerMode(seq=seq, stamp=time.monotonic() if stamp is None else stamp,
                       mode=mode, enabled=True, requested_by=requested_by),  # type: ignore[arg-type]
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--mode", default=None,
                        help="also switch the controller to this configuration (default: "
                        "re-enable only, the configuration stays)")
    parser.add_argument("--repeat", type=int, default=5, help="requests, 0.2 s apart")


def run(args: argparse.Namespace) -> int:
    cfg = node_config("supervisor", args)
    with cfg.open_bus() as bus:
        time.sleep(0.5)  # let the subscription interest reach us through the router
        for i in range(args.repeat):
            if args.mode is None:
                request_enable(bus, cfg.robot, "hold", i, requested_by="re_enable")
            else:
                request_enable(bus, cfg.robot, args.mode, i)
            time.sleep(0.2)
    log.info("re-enable requested %d times (mode %s)", args.repeat, args.mode)
    return 0
