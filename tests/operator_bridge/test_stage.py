"""The operator bridge's stage: pure (time passed in), each of its rules, and the same
commands as the bridge node publishes over a real Zenoh session from a real TCP device."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pytest

import se3
from schemas import (
    ControllerMode,
    HapticFeedback,
    Message,
    NodeStats,
    OperatorCommand,
    SafetyEvent,
    TcpState,
    key_for,
)
from schemas.convert import pose_matrix, pose_msg
from screwrail.runtime.config import NodeConfig
from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig
from services.operator_bridge.protocol import Buttons, DeviceFrame, encode_frame
from services.operator_bridge.stage import (
    MAX_HAPTIC_S,
    BridgeStage,
    BridgeStageConfig,
    ClockLine,
    DeviceStage,
    command_msg,
)
from services.operator_bridge.validation import Rejection

if TYPE_CHECKING:
    from conftest import ZenohRig

HELD = Buttons(enable=True)
T_TCP = se3.pose_from_pq([0.5, 0.1, 0.4], [1.0, 0.0, 0.0, 0.0])  # tool pointing down


def frame(seq: int, t: float, p: tuple[float, float, float] = (0.0, 0.0, 0.0),
          buttons: Buttons = HELD) -> bytes:
    return encode_frame(DeviceFrame(seq, t, p, (0.0, 0.0, 0.0, 1.0), buttons)).rstrip(b"\n")


def device(t_tcp: float = 0.0, **mapping: float) -> DeviceStage:
    d = DeviceStage(ClutchMapper(MappingConfig(**mapping)))
    d.tcp_pose(T_TCP, t_tcp)
    return d


def cmd_of(d: DeviceStage, line: bytes, now: float) -> BridgeCommand:
    res = d.line(line, now)
    assert res.command is not None, res
    return res.command


def tcp(k: int, T: np.ndarray = T_TCP) -> TcpState:
    return TcpState(seq=k, stamp=k * 1e-3, pose=pose_msg(T), twist=(0.0,) * 6,
                    answers_state_seq=k)


def event(kind: str, seq: int = 0) -> SafetyEvent:
    return SafetyEvent(seq=seq, stamp=0.0, kind=kind, source="simulator",  # type: ignore[arg-type]
                       detail="", values={})


# ---- the device side -----------------------------------------------------------------
def test_an_invalid_line_is_rejected_moves_nothing_and_notices_are_rate_limited() -> None:
    d = device()
    first = d.line(b'{"type":"frame"', 10.0)
    assert isinstance(first.frame, Rejection) and first.command is None
    assert first.notice is not None and first.notice.reason == "bad_json"
    assert d.line(b"not json", 10.5).notice is None  # same reason within the interval
    again = d.line(b"{", 11.1)
    assert again.notice is not None and again.notice.count == 3
    assert d.validator.rejected["bad_json"] == 3 and d.counters["commands"] == 0
    long = d.oversized(10**6, 11.2)
    assert long is not None and long.reason == "line_too_long"


def test_frames_must_move_forward_in_seq_and_time() -> None:
    d = device()
    cmd_of(d, frame(5, 1.0), 0.0)
    res = d.line(frame(5, 1.1), 0.0)
    assert isinstance(res.frame, Rejection) and res.frame.reason == "seq_not_increasing"
    d.connect(0.0)  # a new client starts afresh
    assert d.line(frame(0, 0.0), 0.0).command is not None


def test_no_command_before_a_measured_tcp_pose() -> None:
    d = DeviceStage()
    assert d.line(frame(0, 0.0), 0.0).command is None
    assert d.mapper.frames_without_tcp_pose == 1


def test_clutch_in_anchors_at_the_measured_pose_and_follows_the_device() -> None:
    d = device()
    first = cmd_of(d, frame(0, 0.0, (0.1, 0.2, 0.3)), 0.0)
    assert first.engaged and np.array_equal(first.T_base_tcp, T_TCP)
    moved = cmd_of(d, frame(1, 0.02, (0.11, 0.2, 0.3)), 0.02)
    assert np.allclose(moved.T_base_tcp[:3, 3], T_TCP[:3, 3] + (0.01, 0.0, 0.0), atol=1e-12)
    released = cmd_of(d, frame(2, 0.04, (0.2, 0.2, 0.3), Buttons()), 0.04)
    assert not released.engaged  # enable released: the command freezes where it was
    assert np.array_equal(released.T_base_tcp, moved.T_base_tcp)
    again = cmd_of(d, frame(3, 0.06, (0.5, 0.5, 0.5)), 0.06)  # re-anchors: no jump
    assert np.array_equal(again.T_base_tcp[:3, 3], T_TCP[:3, 3])
    assert d.mapper.clutch_ins == 2


def test_silence_and_a_disconnect_give_stale_holds() -> None:
    d = device(5.0, stale_after=0.2)
    assert d.poll(5.0) is None  # nothing before the first frame
    live = cmd_of(d, frame(0, 0.0), 5.0)
    assert d.poll(5.15) is None
    stale = d.poll(5.25)
    assert stale is not None and stale.stale and not stale.engaged
    assert np.array_equal(stale.T_base_tcp, live.T_base_tcp)
    gone = d.disconnect(5.3)
    assert gone is not None and gone.stale
    assert d.counters["stale_commands"] == 2 and d.counters["disconnects"] == 1


def test_haptic_frames_get_the_next_seq() -> None:
    d = DeviceStage()
    assert [d.haptic(0.5, 0.2, "x").seq for _ in range(3)] == [1, 2, 3]


# ---- the bus side --------------------------------------------------------------------
def test_a_tripped_command_goes_out_with_enable_released() -> None:
    d = device()
    d.drop_clutch()
    cmd = cmd_of(d, frame(0, 0.0), 0.0)
    msg = command_msg(cmd, 7)
    assert cmd.tripped and not msg.buttons.enable and msg.seq == 7 and msg.stamp == 0.0
    assert np.allclose(pose_matrix(msg.pose), cmd.T_base_tcp, atol=1e-12)


def _frame_in(stage: BridgeStage, line: bytes, now: float) -> list[Message]:
    res = stage.device.line(line, stage.clock(now))
    return [] if res.command is None else stage.on_command(res.command)


def test_a_trip_drops_the_clutch_until_a_fresh_press_asks_for_the_re_enable() -> None:
    stage = BridgeStage(lockstep=False)
    stage.handle(tcp(0), 0.0)
    stage.handle(ControllerMode(seq=0, stamp=0.0, mode="C4", enabled=True,
                                requested_by="supervisor"), 0.0)
    stage.handle(ControllerMode(seq=1, stamp=0.0, mode="hold", enabled=False,
                                requested_by="supervisor"), 0.0)  # hold is not remembered
    assert _frame_in(stage, frame(0, 0.0), 0.0)[0].buttons.enable  # type: ignore[attr-defined]
    stage.handle(event("protective_stop"), 0.1)
    assert stage.needs_re_enable
    held = _frame_in(stage, frame(1, 0.02), 0.12)
    assert len(held) == 1 and not held[0].buttons.enable  # type: ignore[attr-defined]
    _frame_in(stage, frame(2, 0.04, buttons=Buttons()), 0.14)  # released
    out = _frame_in(stage, frame(3, 0.06), 0.16)  # pressed afresh
    assert [type(m) for m in out] == [OperatorCommand, ControllerMode]
    req = out[1]
    assert isinstance(req, ControllerMode)
    assert (req.mode, req.enabled, req.requested_by) == ("C4", True, "operator")
    assert stage.counters["re_enable_requests"] == 1
    stage.handle(event("re_enabled", 1), 0.2)
    assert not stage.needs_re_enable and not stage.device.mapper.tripped


def test_lockstep_tick_states_ask_for_clock_lines_and_replay_their_command() -> None:
    stage = BridgeStage(BridgeStageConfig(tick_every=20))
    assert stage.handle(tcp(0), 99.0) == [ClockLine(0, 0.0)]
    stage.clock_sent(ClockLine(0, 0.0), True)
    assert stage.handle(tcp(7), 99.0) == [] and stage.clock(99.0) == 7e-3  # simulated time
    assert stage.handle(tcp(20), 99.0) == [ClockLine(1, 0.02)]
    stage.clock_sent(ClockLine(1, 0.02), True)
    (cmd,) = _frame_in(stage, frame(1, 0.02), 99.0)
    assert isinstance(cmd, OperatorCommand) and cmd.stamp == 0.02
    assert stage.handle(tcp(20), 99.0) == [cmd]  # re-published state: the same command
    assert stage.counters["command_replayed"] == 1
    assert stage.handle(tcp(0), 99.0) == []  # an older tick
    line = ClockLine(2, 0.04)
    assert stage.handle(tcp(40), 99.0) == [line]
    stage.clock_sent(line, False)  # no client: not claimed
    assert stage.counters["clock_no_client"] == 1
    assert stage.handle(tcp(40), 99.0) == [line]  # asked again (not a replay)
    stage.clock_sent(line, True)
    assert stage.counters["clock_ticks"] == 3
    assert stage.handle(tcp(40), 99.0) == [line]  # sent, not answered yet: once more
    stage.clock_sent(line, True)
    assert stage.counters["clock_resent"] == 1


def test_real_time_has_no_clock_lines() -> None:
    stage = BridgeStage(lockstep=False)
    assert stage.handle(tcp(0), 5.0) == [] and stage.clock(5.0) == 5.0


def test_haptic_requests_are_forwarded_capped() -> None:
    stage = BridgeStage()
    (f,) = stage.handle(HapticFeedback(seq=0, stamp=0.0, strength=0.8, duration_s=9.0,
                                       reason="wrench_warning"), 0.0)
    assert (f.strength, f.duration, f.reason, f.seq) == (0.8, MAX_HAPTIC_S,  # type: ignore
                                                         "wrench_warning", 1)


# ---- the node over Zenoh -----------------------------------------------------------------
R = "bridge_stage"
TIMEOUT = 90.0  # [s] bound of every wait on a loaded machine (never a timing assertion)
TICK = 20


def _wait(rig: ZenohRig, pred: Callable[[], bool], what: str) -> None:
    rig.wait(pred, what, TIMEOUT, poll=0.005)


def _buttons(j: int) -> Buttons:
    """Motion, an identify press, a release and a fresh press after the trip at tick 12."""
    return Buttons(enable=j not in (14, 15), identify=j in (4, 5))


@pytest.mark.slow
def test_the_node_publishes_what_the_stage_returns_over_zenoh(zenoh_rig: ZenohRig) -> None:
    """The bridge node (lock-step) on its own Zenoh session with a real TCP device answering
    its clock lines: every command and re-enable request it publishes equals what a stage fed
    the same states, events and frame lines returns."""
    from services.operator_bridge.node import BridgeNode, BridgeNodeConfig

    rig = zenoh_rig
    port = rig.free_port()
    node = rig.start(lambda nbus: BridgeNode(
        NodeConfig("operator_bridge", robot=R, connect=rig.connect, clock="lockstep",
                   stats_period_s=0.5), nbus,
        BridgeNodeConfig(port=port, tick_every=TICK, device_frame="z_up")))
    bus = rig.session()
    lock = threading.Lock()
    got: list[Message] = []
    up = threading.Event()

    def on_msg(key: str, msg: Message) -> None:
        with lock:
            got.append(msg)

    def n_got() -> int:
        with lock:
            return len(got)

    bus.subscribe(key_for(OperatorCommand, R), on_msg)
    bus.subscribe(key_for(ControllerMode, R), on_msg)
    bus.subscribe(key_for(NodeStats, R, "operator_bridge"), lambda k, m: up.set())
    stage = BridgeStage(BridgeStageConfig(tick_every=TICK, mapping=MappingConfig()))
    want: list[Message] = []
    client: ProtocolClient | None = None
    try:
        _wait(rig, up.is_set, "the bridge node's stats")
        client = ProtocolClient(("127.0.0.1", port))
        client.handshake()
        _wait(rig, lambda: node.server.client_connected, "the device's connection")
        stage.device.connect(0.0)
        for j in range(20):
            T = T_TCP.copy()
            T[2, 3] += 0.001 * j
            if j == 12:
                ev = event("protective_stop")
                stage.handle(ev, 0.0)
                bus.publish(key_for(SafetyEvent, R), ev)
                _wait(rig, lambda: node.stage.needs_re_enable, "the trip")
            state = tcp(j * TICK, T)
            (line,) = stage.handle(state, 0.0)
            assert isinstance(line, ClockLine)
            stage.clock_sent(line, True)
            bus.publish(key_for(TcpState, R), state)
            clock = client.recv_line()
            assert clock is not None and json.loads(clock) == {
                "type": "clock", "version": 1, "tick": j, "t": line.t}
            data = frame(j, line.t, (0.001 * j, 0.0, 0.0), _buttons(j))
            want += _frame_in(stage, data, 0.0)
            client.send_raw(data + b"\n")
            n = len(want)
            _wait(rig, lambda n=n: n_got() >= n, f"message {n}")  # type: ignore[misc]
        gone = stage.device.disconnect(stage.clock(0.0))  # the device goes: a stale hold
        assert gone is not None
        want += stage.on_command(gone)
        client.close()
        client = None
        _wait(rig, lambda: n_got() >= len(want), "the stale hold")
    finally:
        if client is not None:
            client.close()
    rig.close()  # the node stopped: what it published and its counters are final
    with lock:
        seen = list(got)
    for _ in seen[len(want):]:  # the server's staleness timer: a stale hold per poll since
        # the disconnect
        polled = stage.device.poll(stage.clock(0.0))
        assert polled is not None
        want += stage.on_command(polled)
    for kind in (OperatorCommand, ControllerMode):  # in order per key (keys may interleave)
        assert [m for m in seen if isinstance(m, kind)] == [
            m for m in want if isinstance(m, kind)], kind
    assert len([m for m in want if isinstance(m, ControllerMode)]) == 1
    assert sum(isinstance(m, OperatorCommand) and m.buttons.identify for m in want) > 0
    c = node.counters()
    assert c["re_enable_requests"] == 1 == stage.counters["re_enable_requests"]
    assert c["clock_ticks"] == 20 and c["server.clutch_drops"] == 1


def test_the_registry_names_the_stage() -> None:
    from services.stages import stage_class

    assert stage_class("operator_bridge") is BridgeStage
    assert BridgeStage.service == "operator_bridge"
