"""`screwrail operator serve|emulate` through a parser built with the module's register()."""

from __future__ import annotations

import argparse
import socket
import threading
from pathlib import Path

import numpy as np

from services.operator_bridge import cli
from services.operator_bridge.recording import read_commands, read_device_frames


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="screwrail")
    cli.register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    """True once something accepts on the port (checked via /proc, without connecting)."""
    hex_port = f":{port:04X}"
    with open("/proc/net/tcp") as f:
        return any(hex_port in line.split()[1] and line.split()[3] == "0A" for line in f)


def test_serve_and_emulate_commands(tmp_path: Path, wait_until) -> None:
    port = free_port()
    cmds, frames = tmp_path / "cmds.jsonl", tmp_path / "frames.jsonl"
    serve = parse(["operator", "serve", "--port", str(port), "--vr", "--duration", "60",
                   "--stale-after", "60", "--record-commands", str(cmds),
                   "--record-frames", str(frames), "--once"])
    result: list[int] = []
    th = threading.Thread(target=lambda: result.append(serve.handler(serve)), daemon=True)
    th.start()

    wait_until(lambda: _listening(port), "the bridge to listen")
    emulate = parse(["operator", "emulate", "--port", str(port), "--task", "drawer",
                     "--profile", "careful", "--speedup", "0", "--travel", "0.1"])
    assert emulate.handler(emulate) == 0
    th.join(timeout=30)
    assert result == [0]
    with cmds.open() as f:
        header, commands = read_commands(f)
    fresh = [c for c in commands if not c.stale]
    assert header.meta["source"] == "screwrail operator serve" and len(fresh) > 100
    start = np.array([0.5, 0.0, 0.4])
    moved = fresh[-1].T_base_tcp[:3, 3] - start
    assert 0.09 < -moved[0] < 0.11  # the drawer slides along -x by ~0.1 m (careful operator)
    with frames.open() as f:
        _, records = read_device_frames(f)
    assert len(records) > len(fresh)
