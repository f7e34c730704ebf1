"""The emulated operator through the REAL bridge over loopback TCP, with recording/replay."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.operator_bridge.emulated_client import (
    EMULATOR_MAPPING,
    EmulatedOperatorClient,
    device_frame_for,
)
from services.operator_bridge.emulated_operator import (
    CARELESS,
    EmulatedOperator,
    OperatorProfile,
    Phase,
)
from services.operator_bridge.inprocess import InProcessOperator
from services.operator_bridge.mapping import (
    Anchor,
    BridgeCommand,
    ClutchMapper,
    MappingConfig,
    map_device_to_tcp,
)
from services.operator_bridge.recording import (
    CommandWriter,
    DeviceFrameWriter,
    read_commands,
    read_device_frames,
    replay_device_frames,
)
from services.operator_bridge.server import BridgeServer, ServerConfig
from services.operator_bridge.tasks import door_task, valve_task

T0 = np.eye(4)
T0[:3, :3] = Rotation.from_euler("x", 180, degrees=True).as_matrix()
T0[:3, 3] = (0.55, 0.0, 0.35)
MAPPING = MappingConfig(
    R_base_device=EMULATOR_MAPPING.R_base_device, stale_after=60.0, tcp_pose_max_age=1e9
)


def test_device_frame_for_inverts_the_bridge_mapping() -> None:
    op = EmulatedOperator(valve_task(T0), CARELESS, seed=3)
    anchor = Anchor(np.eye(4), T0)
    for k in range(0, 600, 7):
        s = op.step(k * 0.02)
        f = device_frame_for(s, k, anchor, MAPPING)
        T_dev = np.eye(4)
        T_dev[:3, :3] = Rotation.from_quat(f.quat_xyzw).as_matrix()
        T_dev[:3, 3] = f.position
        np.testing.assert_allclose(map_device_to_tcp(T_dev, anchor, MAPPING), s.T_base_tcp,
                                   atol=1e-12)


class Collect:
    def __init__(self, writer: CommandWriter) -> None:
        self.writer = writer
        self.commands: list[BridgeCommand] = []

    def __call__(self, cmd: BridgeCommand) -> None:
        self.commands.append(cmd)
        self.writer(cmd)


def test_emulated_operator_drives_the_real_bridge_and_replays(wait_until) -> None:
    task = door_task(T0, radius=0.3, travel=math.radians(60), duration=4.0)
    op = EmulatedOperator(task, CARELESS, seed=21)
    cmd_file, dev_file = io.StringIO(), io.StringIO()
    collect = Collect(CommandWriter(cmd_file, {"task": task.name, "seed": 21}))
    recorder = DeviceFrameWriter(dev_file, {"task": task.name})
    server = BridgeServer(ClutchMapper(MAPPING), collect, ServerConfig(port=0), recorder=recorder)
    with server:
        server.update_tcp_pose(T0)
        client = EmulatedOperatorClient(op, server.address, MAPPING, speedup=None)
        stats = client.run()
        assert stats.finished and stats.rejects_reported == 0
        wait_until(lambda: server.counters().disconnects == 1, "disconnect seen")
        counters = server.counters()
    assert counters.frames_accepted == stats.frames_sent and counters.rejected == {}
    live = list(collect.commands)
    fresh = [c for c in live if not c.stale]
    assert [c.device_seq for c in fresh] == list(range(stats.frames_sent))
    assert all(c.engaged for c in fresh)
    disconnect = live[len(fresh)]  # the disconnect's stale hold (tick heartbeats may follow)
    assert live[: len(fresh)] == fresh and all(c.stale for c in live[len(fresh):])
    # the bridge reproduces the operator's desired base-frame poses
    np.testing.assert_array_equal(client.samples[0].T_base_tcp, T0)  # clutch-in at T_start
    for c in fresh:
        assert c.device_seq is not None
        np.testing.assert_allclose(c.T_base_tcp, client.samples[c.device_seq].T_base_tcp,
                                   atol=1e-9)
    # command recording round trip
    cmd_file.seek(0)
    header, recorded = read_commands(cmd_file)
    assert header.meta == {"task": task.name, "seed": 21} and len(recorded) == len(live)
    for a, b in zip(live, recorded, strict=True):
        np.testing.assert_allclose(b.T_base_tcp, a.T_base_tcp, atol=1e-12)
        assert (a.t, a.seq, a.device_seq, a.buttons, a.engaged, a.stale, a.mode_requests) == (
            b.t, b.seq, b.device_seq, b.buttons, b.engaged, b.stale, b.mode_requests
        )
    # device-frame recording replayed through the pure cores gives the same commands
    dev_file.seek(0)
    _, records = read_device_frames(dev_file)
    replayed = replay_device_frames(records, MAPPING)
    for a, b in zip([*fresh, disconnect], replayed, strict=True):
        np.testing.assert_allclose(b.T_base_tcp, a.T_base_tcp, atol=1e-12)
        assert (a.t, a.device_seq, a.engaged, a.stale, a.buttons) == (
            b.t, b.device_seq, b.engaged, b.stale, b.buttons)


def test_haptic_from_bridge_stops_the_operator(wait_until) -> None:
    task = door_task(T0, radius=0.3, travel=math.radians(60), duration=20.0)
    profile = OperatorProfile(reaction_delay=0.2, haptic_wait=2.0, lead_in=0.5)
    op = EmulatedOperator(task, profile, seed=0)
    sent: list[int] = []
    commands: list[BridgeCommand] = []
    server: BridgeServer

    def on_command(cmd: BridgeCommand) -> None:
        commands.append(cmd)
        moved = np.linalg.norm(cmd.T_base_tcp[:3, 3] - T0[:3, 3])
        if moved > 0.005 and not sent:  # like a wrench warning from the controller
            sent.append(cmd.device_seq or 0)
            assert server.send_haptic(1.0, 0.5, "wrench_warning")

    server = BridgeServer(ClutchMapper(MAPPING), on_command, ServerConfig(port=0))
    with server:
        server.update_tcp_pose(T0)
        client = EmulatedOperatorClient(op, server.address, MAPPING, speedup=10.0)
        stats = client.run()
        wait_until(lambda: server.counters().disconnects == 1, "disconnect seen")
    assert stats.haptics_received == 1 and stats.haptic_stops == 1 and stats.finished
    waiting = [k for k, s in enumerate(client.samples) if s.phase is Phase.HAPTIC_WAIT]
    assert len(waiting) == pytest.approx(2.0 / 0.02, abs=1)
    assert waiting[0] > sent[0]  # it stopped after the warning, not before
    by_seq = {c.device_seq: c for c in commands if not c.stale}
    held = [by_seq[k].T_base_tcp for k in waiting]
    for T in held:
        np.testing.assert_allclose(T, held[0], atol=1e-12)  # the robot is told to stay
    assert client.samples[-1].theta == pytest.approx(task.travel)


def test_in_process_operator_equals_the_tcp_run_bit_for_bit(wait_until) -> None:
    task = valve_task(T0, radius=0.077, pitch=0.03, duration=3.0)
    commands: list[BridgeCommand] = []
    server = BridgeServer(ClutchMapper(MAPPING), commands.append, ServerConfig(port=0))
    with server:
        server.update_tcp_pose(T0)
        client = EmulatedOperatorClient(EmulatedOperator(task, CARELESS, seed=5), server.address,
                                        MAPPING, speedup=None)
        stats = client.run()
        wait_until(lambda: server.counters().disconnects == 1, "disconnect seen")
    tcp = [c for c in commands if not c.stale]
    local = InProcessOperator(EmulatedOperator(task, CARELESS, seed=5), MAPPING)
    in_proc = [local.step(k * 0.02, T0) for k in range(stats.frames_sent)]
    assert len(tcp) == len(in_proc) == stats.frames_sent
    for a, b in zip(tcp, in_proc, strict=True):
        assert b is not None
        np.testing.assert_array_equal(a.T_base_tcp, b.T_base_tcp)
        assert (a.device_seq, a.buttons, a.engaged) == (b.device_seq, b.buttons, b.engaged)


def test_client_ignores_unknown_bridge_lines_and_still_gets_haptics(wait_until) -> None:
    task = door_task(T0, duration=30.0)
    op = EmulatedOperator(task, OperatorProfile(lead_in=0.2), seed=0)
    server = BridgeServer(ClutchMapper(MAPPING), lambda c: None, ServerConfig(port=0))
    with server:
        server.update_tcp_pose(T0)
        client = EmulatedOperatorClient(op, server.address, MAPPING, speedup=5.0).start()
        wait_until(lambda: server.counters().frames_accepted > 20, "frames flowing")
        conn = server._client  # the live connection: write lines a newer bridge might send
        assert conn is not None
        conn.sock.sendall(b'{"type":"clock","version":1,"tick":3,"t":0.06}\n'
                          b'{"type":"something_new","version":1}\nnot json\n')
        assert server.send_haptic(1.0, 0.2, "wrench_warning")
        wait_until(lambda: op.haptics_received == 1, "the haptic after the unknown lines")
        client.stop()
        stats = client.join(timeout=30)
    assert stats is not None and stats.haptics_received == 1
