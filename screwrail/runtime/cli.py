"""`screwrail run <service>` and `screwrail up`: the runtime's command group.

Part of the `screwrail` CLI (screwrail/cli.py); also runnable on its own::

    python -m screwrail.runtime.cli run router
    python -m screwrail.runtime.cli up --duration 5
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
from collections.abc import Sequence
from typing import Any

from screwrail.runtime.scheduling import apply_requested_scheduling
from screwrail.runtime.shutdown import exit_process

log = logging.getLogger(__name__)

SERVICE_MODULES: dict[str, str] = {
    "router": "screwrail.runtime.router",
    "simulator": "services.simulator.node",
    "mujoco_driver": "drivers.mujoco_torque.node",
    "controller": "services.controller.node",
    "reshaper": "services.reshaper.node",
    "identifier": "services.identifier.node",
    "operator_bridge": "services.operator_bridge.node",
    "emulated_operator": "screwrail.runtime.emulated_operator",
    "telemetry": "services.telemetry.node",
    "summary": "services.summary.node",
    "viewer": "screwrail.runtime.viewer",
}
"""`screwrail run` words -> module with add_arguments(parser) and run(args)."""


def register(subparsers: Any) -> None:
    """Add ``run``, ``enable`` and ``up`` to the `screwrail` CLI."""
    register_run(subparsers)
    register_enable(subparsers)
    register_up(subparsers)


def register_run(subparsers: Any) -> None:
    """Add ``run <service> [flags]``. It imports only that service's module, when it runs (a
    router must not pay for MuJoCo and Pinocchio imports); the module parses its own flags."""
    run_p = subparsers.add_parser(
        "run", help="run one service (or the Zenoh router)",
        description="services: " + ", ".join(SERVICE_MODULES),
    )
    run_p.add_argument("service", choices=tuple(SERVICE_MODULES))
    run_p.add_argument("service_args", nargs=argparse.REMAINDER,
                       help="the service's own flags (see run <service> --help)")
    run_p.set_defaults(handler=run_service)


def register_enable(subparsers: Any) -> None:
    """Add ``enable``."""
    en = subparsers.add_parser(
        "enable", help="re-enable the robot after a trip (publishes ControllerMode enabled=true)"
    )
    from screwrail.runtime import enable

    enable.add_arguments(en)
    en.set_defaults(handler=enable.run)


def register_up(subparsers: Any) -> None:
    """Add ``up``."""
    from screwrail.runtime import launcher

    up = subparsers.add_parser("up", help="start the whole stack locally, supervised")
    launcher.add_arguments(up)
    up.set_defaults(handler=launcher.run)


def service_parser(name: str) -> argparse.ArgumentParser:
    """The argument parser of `screwrail run <name>` (imports the service's module)."""
    module = importlib.import_module(SERVICE_MODULES[name])
    parser = argparse.ArgumentParser(prog=f"screwrail run {name}", description=module.__doc__)
    module.add_arguments(parser)
    return parser


def _stop_quietly(signum: int, frame: object) -> None:
    raise SystemExit(0)


def run_service(args: argparse.Namespace) -> int:
    """Handler of ``run``: parse the service's flags and run it. A SIGTERM outside the
    service's own handling (while it starts, or while it closes after its stop) exits 0:
    the stop was asked for, the service is on its way out (`docker stop` during the
    scenario's end would otherwise report 143)."""
    signal.signal(signal.SIGTERM, _stop_quietly)
    name = args.service
    apply_requested_scheduling(os.environ)  # before the service starts any thread
    sargs = service_parser(name).parse_args(args.service_args)
    try:
        code = int(importlib.import_module(SERVICE_MODULES[name]).run(sargs) or 0)
    except SystemExit as exc:  # _stop_quietly, or a service's own SystemExit("why")
        if isinstance(exc.code, str):
            log.error("%s: %s", name, exc.code)
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    # no interpreter finalization: it resets the signal handlers, and a SIGTERM during its
    # (under load, seconds long) teardown of the Zenoh session would turn exit 0 into 143
    exit_process(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (``python -m screwrail.runtime.cli``)."""
    parser = argparse.ArgumentParser(prog="screwrail")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    return int(args.handler(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
