"""`screwrail operator serve|emulate`: a standalone bridge (no Zenoh) and the emulated operator.

`serve` is for bringing up a device streamer: it runs the TCP server with a fixed, assumed
TCP pose (no robot), logs a summary each second and can record both recordings.
`emulate` streams the emulated operator to a bridge (standalone or the runtime's node).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from services.operator_bridge.emulated_client import EMULATOR_MAPPING, EmulatedOperatorClient
from services.operator_bridge.emulated_operator import PROFILES, EmulatedOperator
from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig
from services.operator_bridge.recording import CommandWriter, DeviceFrameWriter
from services.operator_bridge.server import DEFAULT_PORT, BridgeServer, ServerConfig
from services.operator_bridge.tasks import TaskParams, door_task, drawer_task, valve_task

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    """Add the ``operator`` command group to the `screwrail` CLI."""
    parser = subparsers.add_parser("operator", help="operator bridge tools (TCP protocol)")
    sub = parser.add_subparsers(dest="operator_command", required=True)

    serve = sub.add_parser("serve", help="standalone bridge: accept a streamer, log, record")
    _address(serve)
    serve.add_argument("--tcp", type=float, nargs=3, default=(0.5, 0.0, 0.4), metavar="XYZ",
                       help="assumed TCP position [m] (tool pointing down)")
    serve.add_argument("--scale", type=float, default=1.0, help="position scale")
    serve.add_argument("--stale-after", type=float, default=0.2, help="[s]")
    serve.add_argument("--vr", action="store_true", help="device frame is Y-up (OpenVR)")
    serve.add_argument("--record-commands", type=Path, help="operator_commands JSONL file")
    serve.add_argument("--record-frames", type=Path, help="device_frames JSONL file")
    serve.add_argument("--duration", type=float, default=math.inf, help="[s] then exit")
    serve.add_argument("--once", action="store_true", help="exit when the first client leaves")
    serve.set_defaults(handler=_serve)

    emu = sub.add_parser("emulate", help="stream the emulated operator to a bridge")
    _address(emu)
    emu.add_argument("--task", choices=("drawer", "door", "valve"), default="door")
    emu.add_argument("--profile", choices=sorted(PROFILES), default="careless")
    emu.add_argument("--seed", type=int, default=0)
    emu.add_argument("--radius", type=float, help="[m] door/valve radius")
    emu.add_argument("--pitch", type=float, default=0.03, help="[m/rad] valve pitch")
    emu.add_argument("--travel", type=float, help="[m] drawer or [rad] door/valve")
    emu.add_argument("--start", type=float, nargs=3, default=(0.5, 0.0, 0.4), metavar="XYZ",
                     help="TCP start position [m] (tool pointing down)")
    emu.add_argument("--speedup", type=float, default=1.0, help="x real time (0 = unpaced)")
    emu.set_defaults(handler=_emulate)


def _address(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="bridge address (default loopback)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT)


def _tool_down(p: Any) -> np.ndarray:
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = p
    return T


def _serve(args: argparse.Namespace) -> int:
    R = EMULATOR_MAPPING.R_base_device if args.vr else np.eye(3)
    mapping = MappingConfig(
        R_base_device=R, position_scale=args.scale, stale_after=args.stale_after,
        tcp_pose_max_age=1e9,  # the assumed pose never ages
    )
    with contextlib.ExitStack() as stack:
        writer = None
        if args.record_commands:
            f = stack.enter_context(args.record_commands.open("w"))
            writer = CommandWriter(f, {"source": "screwrail operator serve"})
        recorder = None
        if args.record_frames:
            f = stack.enter_context(args.record_frames.open("w"))
            recorder = DeviceFrameWriter(f, {"source": "screwrail operator serve"})
        last: list[BridgeCommand] = []

        def on_command(cmd: BridgeCommand) -> None:
            last[:] = [cmd]
            if writer is not None:
                writer(cmd)

        config = ServerConfig(host=args.host, port=args.port)
        server = BridgeServer(ClutchMapper(mapping), on_command, config, recorder=recorder)
        with server:
            server.update_tcp_pose(_tool_down(args.tcp))
            t_end = time.monotonic() + args.duration
            with contextlib.suppress(KeyboardInterrupt):
                while time.monotonic() < t_end:
                    time.sleep(min(0.2, max(0.0, t_end - time.monotonic())))
                    if args.once and server.counters().disconnects > 0:
                        break
                    server.update_tcp_pose(_tool_down(args.tcp))  # keeps the pose fresh
                    c = server.counters()
                    if last:
                        p = last[0].T_base_tcp[:3, 3]
                        log.info("cmd seq %d engaged=%s stale=%s p=%s | accepted %d rejected %s",
                                 last[0].seq, last[0].engaged, last[0].stale, np.round(p, 4),
                                 c.frames_accepted, c.rejected)
    return 0


def _task(args: argparse.Namespace) -> TaskParams:
    T = _tool_down(args.start)
    if args.task == "drawer":
        return drawer_task(T, travel=args.travel or 0.25)
    if args.task == "door":
        return door_task(T, radius=args.radius or 0.30, travel=args.travel or math.radians(60))
    return valve_task(T, radius=args.radius or 0.077, pitch=args.pitch, travel=args.travel)


def _emulate(args: argparse.Namespace) -> int:
    task = _task(args)
    operator = EmulatedOperator(task, PROFILES[args.profile], seed=args.seed)
    client = EmulatedOperatorClient(
        operator, (args.host, args.port), speedup=args.speedup or None
    )
    stats = client.run()
    log.info("emulated %s (%s, seed %d): %s", task.name, args.profile, args.seed, stats)
    return 0 if stats.finished else 1
