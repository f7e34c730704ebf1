"""The emulated operator (a real `screwrail run emulated_operator` process) reconnects by
itself when its bridge goes away and comes back, and goes on streaming with the same
operator core: seq and device time keep increasing across connections (the core's clock only
goes forward), nothing is rejected, the process is never restarted."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from reliability_harness import Processes, free_port

from services.operator_bridge.mapping import R_Z_UP_FROM_Y_UP, ClutchMapper, MappingConfig
from services.operator_bridge.node import ClockedBridgeServer, clock_line
from services.operator_bridge.protocol import DeviceFrame
from services.operator_bridge.server import ServerConfig
from services.operator_bridge.validation import Rejection

START_TIMEOUT = 120.0


class Frames:
    """DeviceRecorder: the frames one bridge accepted, in order."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.frames: list[DeviceFrame] = []
        self.rejected: list[str] = []

    def on_tcp_pose(self, t: float, T_base_tcp: np.ndarray) -> None:
        pass

    def on_line(self, t: float, line: bytes, result: DeviceFrame | Rejection) -> None:
        with self.cond:
            if isinstance(result, DeviceFrame):
                self.frames.append(result)
            else:
                self.rejected.append(result.reason)
            self.cond.notify_all()

    def on_disconnect(self, t: float) -> None:
        pass

    def wait(self, n: int, timeout: float) -> None:
        with self.cond:
            if not self.cond.wait_for(lambda: len(self.frames) >= n, timeout):
                raise AssertionError(f"{len(self.frames)} frames, wanted {n}")


class Bridge:
    """A real bridge server on `port`; in lock-step it also sends the clock lines (simulated
    time continues across bridges, as the simulator's does)."""

    tick = 0

    def __init__(self, port: int, rec: Frames, clock: str) -> None:
        mapper = ClutchMapper(MappingConfig(R_base_device=R_Z_UP_FROM_Y_UP))
        self.server = ClockedBridgeServer(mapper, lambda cmd: None, ServerConfig(port=port),
                                          recorder=rec)
        self.server.start()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._clock, daemon=True)
        if clock == "lockstep":
            self.thread.start()

    def _clock(self) -> None:
        while not self.done.wait(0.01):
            if self.server.send_line(clock_line(Bridge.tick, Bridge.tick * 0.02)):
                Bridge.tick += 1

    def stop(self) -> None:
        self.done.set()
        if self.thread.is_alive():
            self.thread.join(5.0)
        self.server.stop()


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_emulated_operator_reconnects_by_itself_and_goes_on(procs: Processes, clock: str) -> None:
    port = free_port()
    first = Frames()
    server = Bridge(port, first, clock)
    try:
        proc = procs.spawn("emulated_operator", [
            "run", "emulated_operator", "--port", str(port), "--bridge-host", "127.0.0.1",
            "--clock", clock, "--scenario", "door_free"])
        first.wait(25, START_TIMEOUT)
    finally:
        server.stop()  # the bridge goes away (its client socket is closed)
    with first.cond:
        last = first.frames[-1]
    assert proc.poll() is None, procs.log("emulated_operator")
    second = Frames()
    server = Bridge(port, second, clock)  # the bridge is back on the same port
    try:
        second.wait(25, 60.0)
    finally:
        server.stop()
    third = Frames()
    server = Bridge(port, third, clock)  # and once more: reconnecting is not a one-off
    try:
        third.wait(25, 60.0)
    finally:
        server.stop()
    assert proc.poll() is None, procs.log("emulated_operator")  # never restarted
    for rec in (first, second, third):
        assert rec.rejected == [], rec.rejected
        seqs = [f.seq for f in rec.frames]
        ts = [f.t_device for f in rec.frames]
        assert seqs == sorted(set(seqs)) and ts == sorted(set(ts))
        assert all(f.buttons.enable for f in rec.frames)
    # the operator's clock ran on: the new connections go on after the old ones' frames
    assert second.frames[0].seq > last.seq and second.frames[0].t_device > last.t_device
    assert third.frames[0].seq > second.frames[-1].seq
    assert "Traceback" not in procs.log("emulated_operator", tail=100000)
