"""`screwrail run router`: a Zenoh router (Python session in router mode) on loopback.

Every service is a client of it, so the router's access-control config (ZENOH_CONFIG) decides
who may publish what when the stack spans machines.
"""

from __future__ import annotations

import argparse
import logging
import threading
from typing import Any

from schemas import SchemaError, decode
from screwrail.bus import DEFAULT_ENDPOINT, open_router, split_endpoints
from screwrail.runtime.environment import env
from screwrail.runtime.node import stop_on_signals
from screwrail.runtime.stack_end import END_LINGER_S, end_key, is_end

log = logging.getLogger(__name__)

END_GRACE_S = END_LINGER_S + 3.0  # [s] the router outlives the scenario's end by this


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        default=env("ZENOH_LISTEN"),
        help=f"endpoint(s) to listen on, comma-separated (env ZENOH_LISTEN; default "
        f"{DEFAULT_ENDPOINT}: loopback only)",
    )
    parser.add_argument(
        "--zenoh-config",
        default=env("ZENOH_CONFIG") or None,
        help="json5 Zenoh config file loaded first (access control, TLS; env ZENOH_CONFIG)",
    )
    parser.add_argument("--robot", default=env("ROBOT_ID"),
                        help="robot whose scenario end stops the router (env ROBOT_ID)")


def run(args: argparse.Namespace) -> int:
    """Run the router until SIGINT/SIGTERM, or END_GRACE_S after the scenario's end."""
    listen = split_endpoints(args.listen)
    stop = threading.Event()
    session = open_router(listen, config_file=args.zenoh_config)
    log.info("zenoh router %s listening on %s", session.info.zid(), ",".join(listen))
    ended = threading.Event()

    def on_sample(sample: Any) -> None:
        try:
            msg = decode(str(sample.key_expr), sample.payload.to_bytes())
        except SchemaError:
            return
        if is_end(msg) and not ended.is_set():
            log.info("scenario ended: the router stops in %.0f s", END_GRACE_S)
            ended.set()

    sub = session.declare_subscriber(end_key(args.robot), on_sample)
    try:
        with stop_on_signals(stop.set):
            while not stop.wait(0.5):
                if ended.is_set():  # the nodes' last messages (final stats) still pass
                    stop.wait(END_GRACE_S)
                    break
        sub.undeclare()
    finally:
        session.close()
        log.info("zenoh router stopped")
    return 0
