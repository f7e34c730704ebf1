"""One `screwrail up` stack run, started from code (the launcher's build + Supervisor) on a
background thread, with the demo's Zenoh client connected once the router is up."""

from __future__ import annotations

import argparse
import logging
import socket
import threading
import time
from collections.abc import Mapping
from dataclasses import replace
from types import TracebackType
from typing import Self

from screwrail.bus import ZenohBus
from screwrail.runtime.compose import COMPOSE_FILE
from screwrail.runtime.compose import services as compose_services
from screwrail.runtime.launcher import process_specs, realtime_overrides, stack_variables
from screwrail.runtime.supervisor import Supervisor, SupervisorReport

log = logging.getLogger(__name__)


class StackError(RuntimeError):
    """The stack did not come up (which service, how long waited)."""


class Stack:
    """`screwrail up --scenario S --mode M --clock C --seed N --without ...` as a context."""

    def __init__(self, scenario: str, mode: str, clock: str, seed: int,
                 without: tuple[str, ...],
                 extra_args: Mapping[str, tuple[str, ...]] | None = None) -> None:
        """`extra_args`: service -> flags appended to its command (e.g. the identifier's
        ``--publish-estimate FILE``). The launcher drops `without` from SIM_WAIT_FOR."""
        without = (*without, "summary")  # the demo writes its own summary
        self.args = argparse.Namespace(
            scenario=scenario, clock=clock, record=None, duration=None, steps=0, seed=seed,
            mode=mode, port=0, operator_port=0, compose_file=COMPOSE_FILE, without=list(without),
        )
        self.variables = stack_variables(self.args)
        specs = compose_services(self.variables, (), path=self.args.compose_file,
                                 overrides=realtime_overrides(self.args))
        extra = extra_args or {}
        procs = [replace(p, argv=p.argv + extra.get(p.name, ()))
                 for p in process_specs(specs, self.variables, tuple(without))]
        self.services = tuple(p.name for p in procs)
        self.supervisor = Supervisor(procs)  # in the caller's working folder
        self.report: SupervisorReport | None = None
        self._thread = threading.Thread(target=self._run, name="demo-supervisor", daemon=True)
        self.bus: ZenohBus | None = None

    @property
    def endpoint(self) -> str:
        return self.variables["ZENOH_CONNECT"]

    @property
    def operator_address(self) -> tuple[str, int]:
        return ("127.0.0.1", int(self.variables["OPERATOR_PORT"]))

    def _run(self) -> None:
        self.report = self.supervisor.run()

    def start(self, timeout: float = 60.0) -> ZenohBus:
        log.info("screwrail up --scenario %s --mode %s --clock %s --seed %d (services: %s)",
                 self.args.scenario, self.args.mode, self.args.clock, self.args.seed,
                 ", ".join(self.services))
        self._thread.start()
        port = int(self.endpoint.rsplit(":", 1)[1])
        deadline = time.monotonic() + timeout
        while True:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.settimeout(0.2)
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise StackError(f"router on {self.endpoint} not up after {timeout:.0f} s")
            time.sleep(0.05)
        # the demo re-enables as the supervisor: that identity of the run's credentials
        self.bus = ZenohBus.connect(self.endpoint,
                                    config_file=self.variables["ZENOH_CONFIG_SUPERVISOR"])
        return self.bus

    def stop(self) -> SupervisorReport | None:
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        self.supervisor.stop("demo phase done")
        self._thread.join(timeout=30.0)
        return self.report

    def __enter__(self) -> Self:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
