"""`screwrail telemetry synthetic`: a synthetic door session's recording, without the stack.

    screwrail telemetry synthetic --duration 60 --record out/synthetic.rrd

(The node itself is `screwrail run telemetry`, wired by screwrail.runtime.cli.)
"""

from __future__ import annotations

from typing import Any

from services.telemetry import synthetic


def register(subparsers: Any) -> None:
    """Add the ``telemetry`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("telemetry", help="Rerun telemetry tools")
    sub = parser.add_subparsers(dest="telemetry_command", required=True)
    synth = sub.add_parser("synthetic", help="write a synthetic door session's recording")
    synthetic.add_arguments(synth)
    synth.set_defaults(handler=synthetic.run_from_args)
