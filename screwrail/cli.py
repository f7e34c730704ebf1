"""The `screwrail` command line.

Each feature package contributes its own sub-commands through a `register(subparsers)`
function; this module only lists them, so the command tree is visible in one place.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

# Modules exposing `register(subparsers: argparse._SubParsersAction) -> None`.
COMMAND_MODULES: tuple[str, ...] = (
    "screwrail.runtime.cli",  # run <service>, up, enable
    "screwrail.demo",  # demo (the README's main job)
    "screwrail.runtime.access_control",  # acl DIR (Zenoh access control, TLS)
    "schemas.cli",  # schemas export
    "services.identifier.cli",  # identify FILE.csv
    "experiments.cli",  # experiment table1|free-motion|interaction|all
    "services.operator_bridge.cli",  # operator serve|emulate
    "services.telemetry.cli",  # telemetry synthetic
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="screwrail", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    result = args.handler(args)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
