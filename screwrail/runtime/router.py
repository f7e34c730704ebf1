"""`screwrail run router`: a Zenoh router (Python session in router mode) on loopback.

Every service is a client of it, so the router's access-control config (ZENOH_CONFIG) decides
who may publish what when the stack spans machines.
"""

from __future__ import annotations

import argparse
import logging
import threading

from screwrail.bus import DEFAULT_ENDPOINT, open_router, split_endpoints
from screwrail.runtime.config import env
from screwrail.runtime.node import stop_on_signals

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        default=env("ZENOH_LISTEN", DEFAULT_ENDPOINT),
        help=f"endpoint(s) to listen on, comma-separated (env ZENOH_LISTEN; default "
        f"{DEFAULT_ENDPOINT}: loopback only)",
    )
    parser.add_argument(
        "--zenoh-config",
        default=env("ZENOH_CONFIG", "") or None,
        help="json5 Zenoh config file loaded first (access control, TLS; env ZENOH_CONFIG)",
    )


def run(args: argparse.Namespace) -> int:
    """Run the router until SIGINT/SIGTERM."""
    listen = split_endpoints(args.listen)
    stop = threading.Event()
    session = open_router(listen, config_file=args.zenoh_config)
    log.info("zenoh router %s listening on %s", session.info.zid(), ",".join(listen))
    try:
        with stop_on_signals(stop.set):
            while not stop.wait(0.5):
                pass
    finally:
        session.close()
        log.info("zenoh router stopped")
    return 0
