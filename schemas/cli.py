"""`screwrail schemas export DIR [--check]`: write (or check) the JSON Schemas."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

from schemas.export import JSON_DIR, drift, export

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    """Add the ``schemas`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("schemas", help="message schemas (JSON Schema export)")
    sub = parser.add_subparsers(dest="schemas_command", required=True)
    exp = sub.add_parser("export", help="write one JSON Schema per message, <type>.json")
    exp.add_argument(
        "dir", type=Path, nargs="?", default=JSON_DIR, help=f"output directory (default {JSON_DIR})"
    )
    exp.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if DIR drifts from the models"
    )
    exp.set_defaults(handler=_export)


def _export(args: argparse.Namespace) -> int:
    directory: Path = args.dir
    if args.check:
        problems = drift(directory)
        for problem in problems:
            log.error("%s: %s", directory, problem)
        return 1 if problems else 0
    export(directory)
    return 0
