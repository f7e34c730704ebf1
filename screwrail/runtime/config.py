"""Runtime configuration shared by every node: flags with environment-variable defaults.

The variables and their defaults: `screwrail.runtime.environment` (docs/environment.md).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Literal

from screwrail.bus import DEFAULT_ENDPOINT, ZenohBus, ZenohSettings, split_endpoints
from screwrail.runtime.environment import env

ClockMode = Literal["lockstep", "realtime"]
CLOCK_MODES: tuple[str, ...] = ("lockstep", "realtime")
DEFAULT_ROBOT = "indy7"
DEFAULT_JOINTS = 6
"""The joint count of the default robot model (indy7): what a node's bus checks unless its
configuration names another robot model's."""


@dataclass(frozen=True)
class NodeConfig:
    """What every node needs to join the bus."""

    service: str
    robot: str = DEFAULT_ROBOT
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    zenoh_config: str | None = None
    clock: ClockMode = "lockstep"
    stats_period_s: float = 1.0
    joints: int = DEFAULT_JOINTS
    """The robot's joint count: joint states and torque commands of another are refused."""

    def open_bus(self) -> ZenohBus:
        """A Zenoh client session to the configured router, for a robot of `joints` joints."""
        return ZenohBus(
            ZenohSettings(mode="client", connect=self.connect, config_file=self.zenoh_config),
            joints=self.joints,
        )


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags every node takes (defaults from the environment)."""
    parser.add_argument(
        "--connect",
        default=env("ZENOH_CONNECT"),
        help="Zenoh router endpoint(s), comma-separated (env ZENOH_CONNECT)",
    )
    parser.add_argument(
        "--zenoh-config",
        default=env("ZENOH_CONFIG") or None,
        help="json5 Zenoh config file loaded first (env ZENOH_CONFIG)",
    )
    parser.add_argument(
        "--robot", default=env("ROBOT_ID"), help="robot id (env ROBOT_ID)"
    )
    parser.add_argument(
        "--clock",
        choices=CLOCK_MODES,
        default=env("SCREWRAIL_CLOCK"),
        help="lockstep (paced, default) or realtime (env SCREWRAIL_CLOCK)",
    )
    parser.add_argument(
        "--stats-period", type=float, default=1.0, help="NodeStats period [s] (default 1)"
    )


def node_config(service: str, args: argparse.Namespace) -> NodeConfig:
    """NodeConfig from parsed common flags."""
    return NodeConfig(
        service=service,
        robot=args.robot,
        connect=split_endpoints(args.connect),
        zenoh_config=args.zenoh_config,
        clock=args.clock,
        stats_period_s=args.stats_period,
    )
