"""Every environment variable the stack reads: one table, read here and nowhere else.

A service's flags take their defaults from these variables (`screwrail run SERVICE --help`
names the variable beside each flag). An unset or empty variable means the table's default:
compose passes ``${NAME:-}`` as an empty string when the user sets nothing. The compose files
set container defaults of their own (a router address, all interfaces); docs/environment.md
lists both, generated from this table and the compose files
(`python -m screwrail.runtime.environment`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TypeVar

from schemas.budgets import TICK_EVERY

T = TypeVar("T", int, float)


@dataclass(frozen=True)
class Variable:
    """One environment variable: its default when unset or empty, and what it sets."""

    name: str
    default: str
    meaning: str
    read_by: str


class SettingError(ValueError):
    """A variable's value is not of its kind (the message names the variable and the value)."""


VARIABLES: tuple[Variable, ...] = (
    Variable("ZENOH_CONNECT", "tcp/127.0.0.1:7447",
             "router endpoint(s) a node connects to, comma-separated", "every node"),
    Variable("ZENOH_LISTEN", "tcp/127.0.0.1:7447", "where the router listens", "router"),
    Variable("ZENOH_CONFIG", "", "a json5 Zenoh config file loaded first (access control, TLS)",
             "every node, router"),
    Variable("ROBOT_ID", "indy7", "the robot id in every key expression", "every node, router"),
    Variable("ROBOT_MODEL", "indy7", "the robot model driven (a name of `screwrail robot "
             "list`): its joint count on the wire, plant, home and torque limits", "driver"),
    Variable("SCREWRAIL_CLOCK", "lockstep", "lockstep (paced by the simulator) or realtime",
             "every node, operator"),
    Variable("SCREWRAIL_SCENARIO", "door_task", "the scenario every service runs",
             "simulator, controller, operator_bridge, summary, operator"),
    Variable("SCREWRAIL_SEED", "0", "the scenario's random seed",
             "simulator, summary, operator"),
    Variable("SCREWRAIL_MODE", "", "the initial configuration (N1..N4, C1..C4, IDENT, hold); "
             "empty: the scenario's", "simulator, controller, operator_bridge"),
    Variable("SCREWRAIL_TICK_EVERY", str(TICK_EVERY),
             "lock-step: simulator steps per operator tick (0: no operator chain)",
             "controller, operator_bridge"),
    Variable("SCREWRAIL_ACCESS_CONTROL", "on",
             "on: every service logs in with its own identity; off: open router, with a warning",
             "up, demo, router's init"),
    Variable("SCREWRAIL_RT_PRIORITY", "", "SCHED_FIFO priority 1..99 for every thread of a "
             "service (empty or 0: normal scheduling)", "every service"),
    Variable("SIM_MAX_STEPS", "-1", "stop after this many steps; 0: run until stopped; "
             "-1: at the scenario's end", "simulator, driver"),
    Variable("SIM_WATCHDOG_STEPS", "20", "ticks without a fresh torque before safe hold",
             "driver"),
    Variable("SIM_WAIT_FOR", "", "services that must be up (NodeStats seen) before the "
             "first step, comma-separated", "simulator"),
    Variable("SIM_RT_PRIORITY", "0", "SCHED_FIFO priority of the 1 kHz loop thread alone",
             "simulator"),
    Variable("SIM_RT_NICE", "0", "nice value of the 1 kHz loop thread", "simulator"),
    Variable("SIM_RT_SPIN_US", "0", "busy-wait the last N microseconds before each deadline",
             "simulator"),
    Variable("SIM_RT_COMMANDS", "poll", "how the real-time loop reads torque commands: poll "
             "(in the loop thread) or callback (in a Zenoh callback)", "simulator"),
    Variable("SIM_PLANT_CLOCK", "wall", "wall: a stall's periods are stepped (a robot's "
             "plant); ticks: the plant waits (simulator only)", "simulator"),
    Variable("SIM_HOST", "", "stages run in the simulator's loop (e.g. controller)",
             "simulator"),
    Variable("OPERATOR_HOST", "127.0.0.1", "the bridge's TCP listen address",
             "operator_bridge"),
    Variable("OPERATOR_PORT", "7450", "the bridge's TCP port", "operator_bridge, operator"),
    Variable("OPERATOR_BRIDGE_HOST", "127.0.0.1", "where the emulated operator connects",
             "operator"),
    Variable("IDENTIFIER_PUBLISH_ESTIMATE", "", "a stored estimate (JSON) to publish at start-up",
             "identifier"),
    Variable("IDENTIFIER_GRASP_STIFFNESS", "", "the grasp's stiffness 'K_LIN K_ROT' [N/m, "
             "N m/rad] for the grasp correction; empty: none", "identifier"),
    Variable("TELEMETRY_RECORD", "", "record the telemetry to this .rrd file", "telemetry"),
    Variable("TELEMETRY_VIEWER", "", "stream the telemetry to the viewer at this URL",
             "telemetry"),
    Variable("VIEWER_BIND", "127.0.0.1", "the web viewer's listen address", "viewer"),
    Variable("SUMMARY_OUT", "out", "the folder summary.json is written to", "summary"),
    Variable("SUMMARY_PROGRESS_S", "10", "seconds between progress lines", "summary"),
    Variable("SUMMARY_TIMEOUT_S", "1800", "the run's bound [s]: past it the verdict is "
             "timeout", "summary"),
)
BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}


def env(name: str, environ: Mapping[str, str] = os.environ) -> str:
    """The value of `name`, or the table's default when unset or empty. A name missing from
    the table is a KeyError: every variable the stack reads is in it."""
    value = environ.get(name, "")
    return value if value else BY_NAME[name].default


def _parsed(name: str, environ: Mapping[str, str], parse: Callable[[str], T], what: str,
            empty: T | None) -> T:
    text = env(name, environ).strip()
    if not text and empty is not None:
        return empty
    try:
        return parse(text)
    except ValueError:
        raise SettingError(f"{name}={text!r}: expected {what}") from None


def env_int(name: str, environ: Mapping[str, str] = os.environ) -> int:
    """`env(name)` as an integer (empty: 0); another value is an `SettingError` naming it."""
    return _parsed(name, environ, int, "an integer", empty=0)


def env_float(name: str, environ: Mapping[str, str] = os.environ) -> float:
    """`env(name)` as a number (empty is an error: a number has no neutral value here);
    another value is an `SettingError` naming it."""
    return _parsed(name, environ, float, "a number", empty=None)


def markdown(compose_defaults: Mapping[str, str]) -> str:
    """docs/environment.md: the table, with the compose files' own defaults beside."""
    lines = [
        "# Environment variables",
        "",
        "Every variable the stack reads, generated from `screwrail/runtime/environment.py` "
        "(`python -m screwrail.runtime.environment > docs/environment.md`). Unset or empty "
        "means the default. A flag given on the command line wins over its variable. The "
        "compose column is what `docker compose up` passes when you set nothing "
        "(— : not set by compose).",
        "",
        "| variable | default | compose | sets | read by |",
        "|---|---|---|---|---|",
    ]
    for v in VARIABLES:
        compose = compose_defaults.get(v.name)
        shown = "—" if compose is None else (f"`{compose}`" if compose else "empty")
        default = f"`{v.default}`" if v.default else "empty"
        lines.append(f"| `{v.name}` | {default} | {shown} | {v.meaning} | {v.read_by} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    from screwrail.runtime.compose import variable_defaults  # noqa: PLC0415 (CLI only)

    sys.stdout.write(markdown(variable_defaults()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
