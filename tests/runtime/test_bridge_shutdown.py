"""The operator bridge process stops on SIGTERM / SIGINT within the supervisor's grace period
(10 s, then SIGKILL) with exit code 0, a client connected and TCP states streaming."""

from __future__ import annotations

import signal
import subprocess
import threading
from typing import Any

import numpy as np
import pytest

from schemas import TcpState, key_for
from schemas.convert import pose_msg
from screwrail.bus import ZenohBus
from services.operator_bridge.client import ProtocolClient

GRACE_S = 10.0  # screwrail.runtime.supervisor: SIGTERM, 10 s, SIGKILL


def _stream_tcp_states(endpoint: str, stop: threading.Event) -> None:
    T = np.eye(4)
    T[:3, 3] = (0.5, 0.0, 0.3)
    with ZenohBus.connect(endpoint) as bus:
        k = 0
        while not stop.wait(0.002):
            bus.publish(key_for(TcpState, "indy7"),
                        TcpState(seq=k, stamp=k * 1e-3, pose=pose_msg(T), twist=(0.0,) * 6,
                                 answers_state_seq=k))
            k += 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_bridge_exits_cleanly_within_the_grace_period(
    router: str, procs: Any, port: int, sig: signal.Signals
) -> None:
    bridge = procs.spawn(["run", "operator_bridge", "--connect", router, "--port", str(port)],
                         "operator_bridge")
    procs.wait_port(port, bridge)
    client = ProtocolClient(("127.0.0.1", port))
    client.sock.settimeout(30.0)
    stop = threading.Event()
    feeder = threading.Thread(target=_stream_tcp_states, args=(router, stop), daemon=True)
    try:
        client.handshake()
        feeder.start()
        line = client.recv_line()  # a clock line: the bridge is serving this client
        assert line is not None and b'"clock"' in line, line
        bridge.send_signal(sig)
        try:
            rc = bridge.wait(timeout=GRACE_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"operator bridge still running {GRACE_S} s after {sig.name}:\n"
                        + procs.log("operator_bridge"))
    finally:
        stop.set()
        feeder.join(timeout=10)
        client.close()
    assert rc == 0, procs.log("operator_bridge")
    assert "operator_bridge: stopped" in procs.log("operator_bridge")
