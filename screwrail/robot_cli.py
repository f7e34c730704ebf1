"""`screwrail robot ...`: the robot descriptions the stack knows.

`screwrail robot urdf NAME FILE` writes a robot's URDF (for indy7, generated from the in-code
description; see docs/robots.md).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

URDF_WRITERS = ("indy7",)


def register(subparsers: Any) -> None:
    """Add the ``robot`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("robot", help="robot descriptions: URDF export")
    sub = parser.add_subparsers(dest="robot_command", required=True)
    urdf = sub.add_parser("urdf", help="write a robot's URDF to FILE ('-': standard output)")
    urdf.add_argument("name", choices=URDF_WRITERS, help="the robot")
    urdf.add_argument("file", help="output file, '-' for standard output")
    urdf.set_defaults(handler=_urdf)


def _urdf(args: argparse.Namespace) -> int:
    from robots.urdf import indy7_urdf

    text = indy7_urdf()
    if args.file == "-":
        print(text, end="")
        return 0
    path = Path(args.file)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    log.info("wrote %s (%d bytes)", path, len(text))
    return 0
