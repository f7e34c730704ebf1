"""`screwrail up`: the whole stack as local processes on loopback, supervised.

The service list, commands, environment and restart policies come from docker-compose.yml
(`screwrail.runtime.compose`); the launcher only sets the variables the file interpolates,
pointing every endpoint at loopback on free ports:

    ZENOH_LISTEN / ZENOH_CONNECT = tcp/127.0.0.1:<port>   OPERATOR_HOST = 127.0.0.1
    OPERATOR_BRIDGE_HOST = 127.0.0.1   OPERATOR_PORT = <port>   SCREWRAIL_CLOCK / _SCENARIO /
    _SEED / SIM_MAX_STEPS / SUMMARY_OUT from the flags; TELEMETRY_RECORD + profile
    "telemetry" with --record. A scenario with an end (the default, door_task) ends the
    stack by itself; the exit code is then the summary service's verdict.
    ZENOH_CONFIG_<SERVICE> = that service's file of the run's credentials: access control is
    on by default, as in `docker compose up`; instead of the router container's init step
    the launcher writes the same files itself, per run, into a private temporary folder (mode
    0700, removed at exit); SCREWRAIL_ACCESS_CONTROL=off writes them open, with a warning.

Progress (`screwrail.runtime.progress`): the task's phase, simulated against wall time and
steps/s, from the bus (the run's supervisor identity, listening only); one line redrawn in
place when stderr is a terminal, else a plain line every ``--progress-every`` seconds.

A ``screwrail ...`` command runs as ``<this python> -P -m screwrail.cli ...`` (the entry
point the console script calls), so a development checkout needs no installed script. Every
process runs in the caller's working folder (relative paths mean the same to all of them)
and imports the same packages as the caller: ``-P`` keeps that folder off the import path,
and when the packages come from a source tree rather than site-packages, that tree is put
on PYTHONPATH (`import_path_env`).
"""

from __future__ import annotations

import argparse
import atexit
import logging
import os
import shutil
import site
import socket
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

from screwrail.runtime.access_control import (
    OFF_WARNING,
    access_control_enabled,
    config_variables,
    write_deployment,
    write_open_deployment,
)
from screwrail.runtime.compose import COMPOSE_FILE, REALTIME_OVERRIDE, ServiceSpec, services
from screwrail.runtime.config import CLOCK_MODES, env
from screwrail.runtime.node import stop_on_signals
from screwrail.runtime.progress import (
    DEFAULT_EVERY_S,
    ProgressDisplay,
    ProgressState,
    ProgressWatcher,
)
from screwrail.runtime.scenarios import DEFAULT_SCENARIO, SCENARIOS, get_scenario
from screwrail.runtime.scheduling import RT_PRIORITY_VARIABLE
from screwrail.runtime.supervisor import ENDED, ProcessSpec, Supervisor, SupervisorReport
from screwrail.runtime.viewer import (
    DEFAULT_GRPC_PORT,
    DEFAULT_WEB_PORT,
    VIEWER_KINDS,
    ViewerAddress,
    ViewerError,
    ViewerProcess,
)

log = logging.getLogger(__name__)

ROUTER = "router"
SUMMARY = "summary"


def cli_module() -> str:
    """The module whose main() the ``screwrail`` console script runs."""
    return "screwrail.cli"


def import_root() -> Path:
    """The folder this process imports the screwrail packages from."""
    return Path(__file__).resolve().parents[2]  # <root>/screwrail/runtime/launcher.py


def import_path_env(environ: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The PYTHONPATH a child needs to import the packages this process imports: nothing when
    they are installed (site-packages), else `import_root()` ahead of `environ`'s own."""
    root = str(import_root())
    sites = {str(Path(p).resolve()) for p in (*site.getsitepackages(),
                                               site.getusersitepackages())}
    parts = [p for p in environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root in sites or root in parts:
        return {}
    return {"PYTHONPATH": os.pathsep.join([root, *parts])}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, choices=sorted(SCENARIOS))
    parser.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    parser.add_argument("--record", type=Path, default=None,
                        help="write a Rerun recording (starts the telemetry service)")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop everything after this many seconds of wall time")
    parser.add_argument("--steps", type=int, default=0,
                        help="stop the stack when the simulator has done this many steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", default=None, help="controller configuration (N1..C4)")
    parser.add_argument("--port", type=int, default=0,
                        help="Zenoh router port on loopback (0 = a free one)")
    parser.add_argument("--operator-port", type=int, default=0,
                        help="operator bridge TCP port on loopback (0 = a free one)")
    parser.add_argument("--out", type=Path, default=Path("out"),
                        help="folder of the summary service's summary.json (env SUMMARY_OUT)")
    parser.add_argument("--compose-file", type=Path, default=COMPOSE_FILE,
                        help="the topology to run (default: the packaged docker-compose.yml)")
    parser.add_argument("--viewer", choices=VIEWER_KINDS, default="none",
                        help="watch the stack live: web = Rerun's web viewer (prints the URL to "
                        "open), native = the desktop viewer (needs a display); starts the "
                        "telemetry service")
    parser.add_argument("--viewer-bind", default="127.0.0.1",
                        help="address the viewer listens on (default: loopback only)")
    parser.add_argument("--viewer-port", type=int, default=DEFAULT_WEB_PORT,
                        help="the web viewer's HTTP port (default %(default)s)")
    parser.add_argument("--viewer-grpc-port", type=int, default=DEFAULT_GRPC_PORT,
                        help="the viewer's data port, streamed to by telemetry (default "
                        "%(default)s)")
    parser.add_argument("--split", action="store_true",
                        help="realtime: every stage in its own process (the controller over "
                        "the bus); default: the controller's stage runs in the simulator's "
                        "loop (docker-compose.realtime.yml)")
    parser.add_argument("--without", action="append", default=[],
                        help="do not start this service (repeatable), e.g. emulated_operator")
    parser.add_argument("--progress-every", type=float, default=DEFAULT_EVERY_S, metavar="S",
                        help="progress (phase, simulated vs wall time, steps/s): redrawn in "
                        "place when stderr is a terminal, else a line every S seconds "
                        "(default %(default)s; 0 = none)")
    parser.add_argument("--rt-priority", type=int, default=0, choices=range(0, 100),
                        metavar="N",
                        help="run the motion path (router, simulator, controller) at "
                        "SCHED_FIFO N (needs root or CAP_SYS_NICE; 0 = normal scheduling)")


def stack_variables(args: argparse.Namespace) -> dict[str, str]:
    """The compose variables `screwrail up` sets (module docstring)."""
    zport = args.port or free_port()
    oport = args.operator_port or free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    out = {
        "ZENOH_LISTEN": endpoint,
        "ZENOH_CONNECT": endpoint,
        "OPERATOR_HOST": "127.0.0.1",
        "OPERATOR_BRIDGE_HOST": "127.0.0.1",
        "OPERATOR_PORT": str(oport),
        "SCREWRAIL_CLOCK": args.clock,
        "SCREWRAIL_SCENARIO": args.scenario,
        "SCREWRAIL_SEED": str(args.seed),
    }
    if getattr(args, "out", None) is not None:
        out["SUMMARY_OUT"] = str(args.out.resolve())
    if args.mode:
        out["SCREWRAIL_MODE"] = args.mode
    if args.record is not None:
        out["TELEMETRY_RECORD"] = str(args.record.resolve())
    if getattr(args, "viewer", "none") != "none":
        out["TELEMETRY_VIEWER"] = viewer_address(args).grpc_url
        if args.record is None:  # the live stream is recorded beside the summary too
            out["TELEMETRY_RECORD"] = str((getattr(args, "out", None) or Path("out")).resolve()
                                          / "stack.rrd")
    if args.steps:
        out["SIM_MAX_STEPS"] = str(args.steps)
    if getattr(args, "rt_priority", 0):
        out[RT_PRIORITY_VARIABLE] = str(args.rt_priority)
    return out | run_credentials()


CREDENTIALS_VARIABLE = "SCREWRAIL_ZENOH_DIR"
"""The variable (not read by the compose file) naming the run's credentials folder."""


def run_credentials(environ: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The run's Zenoh files (those of the compose init step, per-service layout) in a fresh
    private temporary folder, removed when this process exits: ZENOH_CONFIG_<SERVICE> for
    every identity, and `CREDENTIALS_VARIABLE`. SCREWRAIL_ACCESS_CONTROL=off: open files."""
    try:
        enabled = access_control_enabled(environ)
    except ValueError as exc:
        raise SystemExit(f"screwrail up: {exc}") from None
    folder = Path(tempfile.mkdtemp(prefix="screwrail-zenoh-"))  # mode 0700
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    if enabled:
        dep = write_deployment(folder, per_service=True)
    else:
        log.warning("%s", OFF_WARNING)
        dep = write_open_deployment(folder, per_service=True)
    return {CREDENTIALS_VARIABLE: str(folder), **config_variables(dep)}


WAIT_FOR_VARIABLE = "SIM_WAIT_FOR"


def without_services(wait_for: str, skip: tuple[str, ...]) -> str:
    """A comma-separated service list (SIM_WAIT_FOR) without the services not started."""
    return ",".join(s for s in (p.strip() for p in wait_for.split(",")) if s and s not in skip)


def process_specs(
    specs: list[ServiceSpec], extra_env: Mapping[str, str], skip: tuple[str, ...] = ()
) -> list[ProcessSpec]:
    """Compose services -> processes (``screwrail`` -> this interpreter + the CLI module).
    A service in `skip` is not started, and no service waits for it (SIM_WAIT_FOR)."""
    module = cli_module()
    imports = import_path_env()
    out = []
    for s in specs:
        if s.name in skip:
            continue
        cmd = s.command
        argv = (sys.executable, "-P", "-m", module, *cmd[1:]) if cmd[0] == "screwrail" else cmd
        env = {**s.environment, **{k: v for k, v in extra_env.items() if k == "SIM_MAX_STEPS"},
               **imports}
        if WAIT_FOR_VARIABLE in env:
            env[WAIT_FOR_VARIABLE] = without_services(env[WAIT_FOR_VARIABLE], skip)
        ready = None
        if s.name == ROUTER:
            ready = int(env["ZENOH_LISTEN"].rsplit(":", 1)[1])
        out.append(ProcessSpec(s.name, tuple(argv), env, s.restart, ready))
    return out


def viewer_address(args: argparse.Namespace) -> ViewerAddress:
    """Where `--viewer` listens, and how the telemetry service and a browser reach it."""
    bind = args.viewer_bind
    host = "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind
    return ViewerAddress(bind=bind, host=host, web_port=args.viewer_port,
                         grpc_port=args.viewer_grpc_port)


def realtime_overrides(args: argparse.Namespace) -> tuple[Path, ...]:
    """The real-time grouping's override beside the compose file (`--clock realtime`
    without `--split`)."""
    if args.clock != "realtime" or getattr(args, "split", False):
        return ()
    return (Path(args.compose_file).with_name(REALTIME_OVERRIDE.name),)


def build(args: argparse.Namespace) -> tuple[list[ProcessSpec], dict[str, str]]:
    variables = stack_variables(args)
    watched = args.record is not None or getattr(args, "viewer", "none") != "none"
    profiles = ("telemetry",) if watched else ()
    specs = services(variables, profiles, path=args.compose_file,
                     overrides=realtime_overrides(args))
    return process_specs(specs, variables, tuple(args.without)), variables


def run(args: argparse.Namespace) -> int:
    """Run the stack until Ctrl-C / SIGTERM, --duration or --steps."""
    procs, variables = build(args)
    log.info("screwrail up: %s, clock %s, zenoh %s, operator port %s; services: %s",
             args.scenario, args.clock, variables["ZENOH_CONNECT"], variables["OPERATOR_PORT"],
             ", ".join(p.name for p in procs))
    log.info("this run's Zenoh credentials: %s (removed at the end; e.g. ZENOH_CONFIG=%s "
             "screwrail enable)", variables[CREDENTIALS_VARIABLE],
             variables["ZENOH_CONFIG_SUPERVISOR"])
    viewer = start_viewer(args)
    sup = Supervisor(procs, exit_with=("simulator",) if args.steps else ())
    progress = start_progress(args, variables)
    try:
        with stop_on_signals(lambda: sup.stop("signal")):
            report = sup.run(duration=args.duration)
    finally:
        if progress is not None:
            for part in progress:
                part.stop()
        if viewer is not None:
            viewer.stop()
    _log_report(report)
    if report.gave_up:
        return 1
    # a scenario that ended by itself (every service exited): the summary's code is the verdict
    summary = report.exit_codes.get(SUMMARY, [])
    ended = report.stopped_by == ENDED and get_scenario(args.scenario).end_s > 0
    return summary[-1] if ended and summary and summary[-1] > 0 else 0


def start_progress(args: argparse.Namespace, variables: Mapping[str, str]
                   ) -> tuple[ProgressDisplay, ProgressWatcher] | None:
    """The progress display on stderr, fed from the bus (screwrail.runtime.progress)."""
    every = getattr(args, "progress_every", DEFAULT_EVERY_S)
    if not every or every <= 0:
        return None
    follow_up = get_scenario(args.scenario).follow_up
    state = ProgressState(time.monotonic(), follow_up.mode if follow_up is not None else None)
    watcher = ProgressWatcher(variables["ZENOH_CONNECT"], variables.get("ZENOH_CONFIG_SUPERVISOR"),
                              env("ROBOT_ID"), state)
    display = ProgressDisplay(watcher.snapshot, sys.stderr, every_s=every)
    watcher.start()
    display.start()
    return display, watcher


def start_viewer(args: argparse.Namespace) -> ViewerProcess | None:
    """The `--viewer` process, ready; the URL to open is printed (stdout) for a web viewer."""
    if args.viewer == "none":
        return None
    viewer = ViewerProcess(args.viewer, viewer_address(args))
    try:
        viewer.start()
    except ViewerError as exc:
        raise SystemExit(f"screwrail up: {exc}") from None
    if args.viewer == "web":
        print(f"screwrail up: live view at {viewer.address.web_url}", flush=True)
    return viewer


def _log_report(report: SupervisorReport) -> None:
    for name, codes in report.exit_codes.items():
        log.info("  %-18s restarts %d, exit codes %s", name, report.restarts[name], codes)
    if report.gave_up:
        log.error("gave up on: %s", ", ".join(report.gave_up))
