"""Recording formats: round trips, raw-byte fidelity, replay through the cores, errors."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.operator_bridge.mapping import (
    BridgeCommand,
    ClutchMapper,
    MappingConfig,
    ModeRequest,
)
from services.operator_bridge.protocol import Buttons, DeviceFrame, encode_frame
from services.operator_bridge.recording import (
    CommandPlayer,
    CommandWriter,
    DeviceFrameWriter,
    DisconnectRecord,
    LineRecord,
    RecordingError,
    TcpPoseRecord,
    read_commands,
    read_device_frames,
    replay_device_frames,
)
from services.operator_bridge.validation import FrameValidator

T0 = np.eye(4)
T0[:3, :3] = Rotation.from_euler("xyz", [170, 10, 30], degrees=True).as_matrix()
T0[:3, 3] = (0.4, -0.2, 0.3)


def line(seq: int, t: float, x: float, **b: bool) -> bytes:
    q = Rotation.from_rotvec([0.0, 0.0, x]).as_quat()
    f = DeviceFrame(seq, t, (x, 0.1, 0.2), (q[0], q[1], q[2], q[3]), Buttons(**b))
    return encode_frame(f).rstrip(b"\n")


def session(writer: DeviceFrameWriter | None = None):
    """Feed a scripted session through validator + mapper like the server does."""
    cfg = MappingConfig(stale_after=1.0)
    val, mapper = FrameValidator(), ClutchMapper(cfg)
    cmds: list[BridgeCommand] = []
    script: list[tuple[str, float, object]] = [("tcp", 0.0, T0)]
    for k in range(40):
        b = {"enable": k >= 3 and not 20 <= k < 25, "identify": k in (10, 11, 30),
             "constrain": k == 15}
        script.append(("line", 0.02 * k, line(k, 0.02 * k, 0.01 * k, **b)))
        if k == 12:
            script.append(("line", 0.02 * k + 0.001, b"\xff garbage \x00"))
            script.append(("tcp", 0.02 * k + 0.002, T0 @ np.diag([1.0, 1, 1, 1])))
    script.append(("disconnect", 1.0, None))
    for kind, t, payload in script:
        if kind == "tcp":
            mapper.update_tcp_pose(payload, t)  # type: ignore[arg-type]
            if writer:
                writer.on_tcp_pose(t, payload)  # type: ignore[arg-type]
        elif kind == "line":
            res = val.check(payload)  # type: ignore[arg-type]
            if writer:
                writer.on_line(t, payload, res)  # type: ignore[arg-type]
            if isinstance(res, DeviceFrame) and (c := mapper.on_frame(res, t)) is not None:
                cmds.append(c)
        else:
            if writer:
                writer.on_disconnect(t)
            if (c := mapper.disconnect(t)) is not None:
                cmds.append(c)
    return cfg, cmds


def test_command_recording_round_trip_keeps_every_field() -> None:
    _, cmds = session()
    assert any(c.mode_requests for c in cmds) and any(not c.engaged for c in cmds)
    buf = io.StringIO()
    w = CommandWriter(buf, {"scenario": "unit"})
    for c in cmds:
        w(c)
    first = json.loads(buf.getvalue().splitlines()[0])
    assert first == {"type": "recording", "version": 1, "kind": "operator_commands",
                     "meta": {"scenario": "unit"}}
    buf.seek(0)
    header, back = read_commands(buf)
    assert header.meta == {"scenario": "unit"} and len(back) == len(cmds) == w.count
    for a, b in zip(cmds, back, strict=True):
        np.testing.assert_allclose(b.T_base_tcp, a.T_base_tcp, atol=1e-15)
        np.testing.assert_array_equal(b.T_base_tcp[:3, 3], a.T_base_tcp[:3, 3])  # exact floats
        assert (a.t, a.seq, a.device_seq, a.buttons, a.engaged, a.stale, a.identifying,
                a.constrained, a.mode_requests) == (b.t, b.seq, b.device_seq, b.buttons,
                                                    b.engaged, b.stale, b.identifying,
                                                    b.constrained, b.mode_requests)
    assert ModeRequest.IDENTIFY_START in {m for c in back for m in c.mode_requests}


def test_device_recording_keeps_raw_bytes_and_replays_to_the_same_commands() -> None:
    buf = io.StringIO()
    cfg, cmds = session(DeviceFrameWriter(buf))
    buf.seek(0)
    _, records = read_device_frames(buf)
    garbage = [r for r in records if isinstance(r, LineRecord) and r.verdict != "accepted"]
    assert [g.line for g in garbage] == [b"\xff garbage \x00"]
    assert garbage[0].verdict == "not_utf8"
    assert isinstance(records[0], TcpPoseRecord) and isinstance(records[-1], DisconnectRecord)
    replayed = replay_device_frames(records, cfg)
    assert len(replayed) == len(cmds)
    for a, b in zip(cmds, replayed, strict=True):
        np.testing.assert_allclose(b.T_base_tcp, a.T_base_tcp, atol=1e-12)
        assert (a.t, a.seq, a.device_seq, a.engaged, a.stale, a.mode_requests) == (
            b.t, b.seq, b.device_seq, b.engaged, b.stale, b.mode_requests)


def test_tcp_poses_are_written_lazily_once_before_the_next_line() -> None:
    buf = io.StringIO()
    w = DeviceFrameWriter(buf)
    for k in range(1000):  # a 1 kHz stream between two frames
        w.on_tcp_pose(k * 0.001, T0)
    w.on_line(1.0, b"{}", FrameValidator().check(b"{}"))
    rows = [json.loads(x) for x in buf.getvalue().splitlines()[1:]]
    assert [r["rec"] for r in rows] == ["tcp_pose", "line"] and rows[0]["t"] == 0.999


def test_command_player_zero_order_hold() -> None:
    _, cmds = session()
    player = CommandPlayer(cmds)
    assert player.at(-1.0) is None
    mid = cmds[len(cmds) // 2]
    at_mid, just_after = player.at(mid.t), player.at(mid.t + 0.005)
    assert at_mid is not None and at_mid.t == mid.t
    assert just_after is not None and just_after.t == mid.t
    last = cmds[-1]
    assert player.t_end == last.t
    assert player.at(1e9) is last


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "no header"),
        ('{"type":"recording","version":2,"kind":"operator_commands"}\n', "header"),
        ('{"type":"recording","version":1,"kind":"device_frames","meta":{}}\n', "kind"),
        ('{"type":"recording","version":1,"kind":"operator_commands","meta":{}}\n{"t":1}\n',
         "malformed"),
        ('{"type":"recording","version":1,"kind":"operator_commands","meta":{}}\nnope\n',
         "line 2"),
    ],
)
def test_bad_command_recordings_raise_with_context(text: str, match: str) -> None:
    with pytest.raises(RecordingError, match=match):
        read_commands(io.StringIO(text))
