"""`screwrail run <service>` and `screwrail up`: the runtime's command group.

Wire into screwrail/cli.py with the module name ``screwrail.runtime.cli``; until then::

    python -m screwrail.runtime.cli run router
    python -m screwrail.runtime.cli up --duration 5
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import Any

SERVICE_MODULES: dict[str, str] = {
    "router": "screwrail.runtime.router",
    "simulator": "services.simulator.node",
    "controller": "services.controller.node",
    "reshaper": "services.reshaper.node",
    "identifier": "services.identifier.node",
    "operator_bridge": "services.operator_bridge.node",
    "emulated_operator": "screwrail.runtime.emulated_operator",
    "telemetry": "services.telemetry.node",
}
"""`screwrail run` words -> module with add_arguments(parser) and run(args)."""


def register(subparsers: Any) -> None:
    """Add ``run`` and ``up`` to the `screwrail` CLI."""
    run_p = subparsers.add_parser("run", help="run one service (or the Zenoh router)")
    run_sub = run_p.add_subparsers(dest="service", required=True)
    for name, module in SERVICE_MODULES.items():
        p = run_sub.add_parser(name, help=f"run the {name} ({module})")
        p.set_defaults(handler=_make_run(name, module), service_module=module)
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:  # a node not written yet must not break the whole CLI
            p.set_defaults(import_error=str(exc))
            continue
        mod.add_arguments(p)

    from screwrail.runtime import launcher

    up = subparsers.add_parser("up", help="start the whole stack locally, supervised")
    launcher.add_arguments(up)
    up.set_defaults(handler=launcher.run)


def _make_run(name: str, module: str) -> Any:
    def handler(args: argparse.Namespace) -> int:
        err = getattr(args, "import_error", None)
        if err:
            logging.getLogger(__name__).error("cannot run %s: %s", name, err)
            return 2
        return int(importlib.import_module(module).run(args) or 0)

    return handler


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
