"""`screwrail robot list` and `screwrail robot urdf NAME FILE`: the registered robots.

`list` shows each robot of the registry (``robots.registry``) with its joint count, where its
URDF comes from and whether it is installed here; `urdf` writes a robot's URDF (indy7's is
generated from the in-code description, the others are copied from their package). See
docs/robots.md.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

ROBOT_NAMES = ("indy7", "ur5", "panda")
"""The registry's names, repeated here so that `--help` needs no import (a test checks)."""


def register(subparsers: Any) -> None:
    """Add the ``robot`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("robot", help="robot descriptions: the registry, URDF export")
    sub = parser.add_subparsers(dest="robot_command", required=True)
    lst = sub.add_parser("list", help="list the registered robots and their state")
    lst.set_defaults(handler=_list)
    urdf = sub.add_parser("urdf", help="write a robot's URDF to FILE ('-': standard output)")
    urdf.add_argument("name", choices=ROBOT_NAMES, help="the robot")
    urdf.add_argument("file", help="output file, '-' for standard output")
    urdf.set_defaults(handler=_urdf)


def _list(args: argparse.Namespace) -> int:
    from robots.registry import entries

    rows = entries()
    width = max(len(e.name) for e in rows)
    for e in rows:
        status = "available" if e.available else f"unavailable: {e.note}"
        print(f"{e.name:<{width}}  {e.n_joints} joints  {e.source:<18}  {status}")
        print(f"{'':<{width}}  {e.summary}")
    return 0


def _urdf(args: argparse.Namespace) -> int:
    from robots.registry import urdf_text

    text = urdf_text(args.name)
    if args.file == "-":
        print(text, end="")
        return 0
    path = Path(args.file)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    log.info("wrote %s (%d bytes)", path, len(text))
    return 0
