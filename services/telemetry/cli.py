"""`screwrail telemetry ...`: the telemetry node and a synthetic recording.

    screwrail telemetry listen --record out/demo.rrd      # the node (services.telemetry.node)
    screwrail telemetry synthetic --duration 60           # a door session without the stack
"""

from __future__ import annotations

import argparse
from typing import Any

from services.telemetry import node, synthetic


def register(subparsers: Any) -> None:
    """Add the ``telemetry`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("telemetry", help="Rerun telemetry (recording, live viewer)")
    sub = parser.add_subparsers(dest="telemetry_command", required=True)
    listen = sub.add_parser("listen", help="subscribe to every key and log to Rerun")
    node.add_arguments(listen)
    listen.set_defaults(handler=node.run_from_args)
    synth = sub.add_parser("synthetic", help="write a synthetic door session's recording")
    synthetic.add_arguments(synth)
    synth.set_defaults(handler=_synthetic)


def _synthetic(args: argparse.Namespace) -> int:
    return synthetic.run_from_args(args)
