"""The `screwrail` command line.

The command tree is listed here, one line per command. A command's module (which defines its
options and runs it) is imported only when that command runs, so `screwrail --help` and a
command's `--help` load neither the simulator nor the bus nor the experiments unless that
command needs them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """One `screwrail` command: its word, the module and function (``register`` unless
    told) that add it to the parser, and the one line `screwrail --help` shows for it."""

    name: str
    module: str
    summary: str
    register: str = "register"


COMMANDS: tuple[Command, ...] = (
    Command("demo", "screwrail.demo",
            "identify a door's hinge from a demonstration, then open it carelessly with and "
            "without the identified constraint and compare the contact forces"),
    Command("run", "screwrail.runtime.cli",
            "run one service of the stack (or the Zenoh router) in this terminal",
            "register_run"),
    Command("enable", "screwrail.runtime.cli",
            "re-enable the robot after a protective stop", "register_enable"),
    Command("up", "screwrail.runtime.cli",
            "start the whole stack on this machine (the services of docker-compose.yml), "
            "supervised", "register_up"),
    Command("acl", "screwrail.runtime.access_control",
            "write Zenoh access-control and credential files for a stack across machines"),
    Command("schemas", "schemas.cli",
            "export (or check) the JSON Schemas of the stack's messages"),
    Command("identify", "services.identifier.cli",
            "identify a constraint (prismatic, revolute or helical) from a demonstration CSV"),
    Command("experiment", "experiments.cli",
            "reproduce the paper's experiments (Table I, free motion, interaction)"),
    Command("operator", "services.operator_bridge.cli",
            "operator device tools: a standalone bridge, the emulated operator"),
    Command("telemetry", "services.telemetry.cli",
            "Rerun recordings without the stack (a synthetic door session)"),
    Command("robot", "screwrail.robot_cli",
            "the registered robot arms: list them, write a robot's URDF"),
)
"""Every command, in the order `screwrail --help` lists them."""

DESCRIPTION = (
    "Constraint-aware teleoperation of a torque-controlled robot arm (Kim et al., RA-L 2024): "
    "identify a geometric constraint from a demonstration, reshape the operator's motion onto "
    "it, and run the whole stack (simulated Indy7 in MuJoCo, Zenoh bus) on this machine."
)


def _selected(argv: Sequence[str]) -> str | None:
    """The command word of `argv` (the first argument that is not a top-level flag)."""
    for arg in argv:
        if arg == "--":
            continue
        if not arg.startswith("-"):
            return arg
    return None


def _not_loaded(args: argparse.Namespace) -> int:
    raise SystemExit(f"screwrail: the {args.command!r} command was not loaded")


def build_parser(load: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The `screwrail` parser. The commands named in `load` (default: all) get their real
    parsers, which imports their modules; every other command is listed by its summary."""
    names = {c.name for c in COMMANDS} if load is None else set(load)
    parser = argparse.ArgumentParser(
        prog="screwrail", description=DESCRIPTION,
        epilog="`screwrail COMMAND --help` shows a command's options.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        if command.name in names:
            getattr(importlib.import_module(command.module), command.register)(subparsers)
            loaded = subparsers.choices[command.name]
            loaded.description = loaded.description or command.summary[0].upper() + (
                command.summary[1:] + ".")
        else:
            stub = subparsers.add_parser(command.name, help=command.summary, add_help=False)
            stub.set_defaults(handler=_not_loaded)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = _selected(argv)
    parser = build_parser(load=() if selected is None else (selected,))
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    result = args.handler(args)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
