"""examples/circle_streamer.py against the real bridge: its commands trace the circle."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "circle_streamer.py"


def test_circle_streamer_drives_the_bridge(make_server, T_tcp, wait_until) -> None:
    server, sink = make_server()
    host, port = server.address
    radius = 0.04
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--host", host, "--port", str(port),
         "--radius", str(radius), "--period", "0.5", "--duration", "1.0"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "screwrail-operator-bridge" in proc.stderr  # it logged the bridge's hello
    wait_until(lambda: server.counters().disconnects == 1, "the example to disconnect")
    cmds = [c for c in sink.snapshot() if not c.stale]
    assert len(cmds) >= 10 and server.counters().rejected == {}
    assert all(c.engaged for c in cmds)
    centre = T_tcp[:3, 3] + (-radius, 0.0, 0.0)  # identity device->base mapping
    d = np.array([np.linalg.norm(c.T_base_tcp[:3, 3] - centre) for c in cmds])
    np.testing.assert_allclose(d, radius, atol=1e-9)
    np.testing.assert_allclose([c.T_base_tcp[:3, :3] for c in cmds], [T_tcp[:3, :3]] * len(cmds),
                               atol=1e-12)
