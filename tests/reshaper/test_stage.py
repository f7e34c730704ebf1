"""The reshaper's stage: pure (time passed in), each of its rules, and the same setpoints as
the reshaper node publishes over a real Zenoh session."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pytest

from schemas import (
    Buttons,
    ConstraintEstimate,
    Message,
    NodeStats,
    OperatorCommand,
    Setpoint,
    TcpState,
    Uncertainty,
    key_for,
)
from schemas.convert import pose_msg
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.scenarios import get_scenario
from services.metrics import constraint_line_from_screw
from services.reshaper.stage import ReshaperStage, ReshaperStageConfig

if TYPE_CHECKING:
    from conftest import ZenohRig

DT = 1e-3
TICK = 20
T_START = get_scenario("hold").start_pose()
AXIS = np.array([0.6, 0.0, -0.8])


def _moved(dx: float, dz: float = 0.0) -> np.ndarray:
    T = T_START.copy()
    T[0, 3] += dx
    T[2, 3] += dz
    return T


def command(seq: int, stamp: float, T: np.ndarray, *, enable: bool = True,
            identify: bool = False, constrained: bool = False,
            stale: bool = False) -> OperatorCommand:
    return OperatorCommand(
        seq=seq, stamp=stamp, pose=pose_msg(T), stale=stale, device_seq=seq,
        buttons=Buttons(enable=enable, clutch=False, identify=identify,
                        constrained=constrained))


def tcp(k: int, T: np.ndarray) -> TcpState:
    return TcpState(seq=k, stamp=k * DT, pose=pose_msg(T), twist=(0.0,) * 6,
                    answers_state_seq=k)


def estimate(stamp: float, seq: int = 0, T0: np.ndarray = T_START) -> ConstraintEstimate:
    """A prismatic constraint along AXIS through T0, as the identifier node sends it."""
    line = constraint_line_from_screw(T0, AXIS, None, 0.0)
    p = pose_msg(line.T0)
    return ConstraintEstimate(
        seq=seq, stamp=stamp, t0=p, line=tuple(float(x) for x in line.line),
        lambda_bar=tuple(float(x) for x in line.lambda_bar), rho=line.rho, kind="prismatic",
        axis=tuple(float(x) for x in AXIS / np.linalg.norm(AXIS)), point=None, pitch=None,
        radius=None, uncertainty=Uncertainty(axis_deg=0.1, radius_m=None,
                                             pitch_m_per_rad=None),
        med=0.001, samples_used=100, singular_value_ratio=0.01)


def position(sp: Setpoint) -> np.ndarray:
    return np.array(sp.pose_des.position)


# ---- acceptance of commands ----------------------------------------------------------------
def test_each_command_gives_one_setpoint_stamped_with_its_tick() -> None:
    stage = ReshaperStage()
    out = [stage.on_command(command(i, i * TICK * DT, _moved(0.001 * i)), now=0.0)
           for i in range(10)]
    assert [len(o) for o in out] == [1] * 10
    sps = [o[0] for o in out]
    assert [s.seq for s in sps] == list(range(10))
    assert [s.stamp for s in sps] == [i * TICK * DT for i in range(10)]
    assert [s.answers_command_seq for s in sps] == list(range(10))
    assert stage.counters["setpoints"] == 10


def test_a_replayed_command_gets_its_setpoint_again_never_a_new_one() -> None:
    stage = ReshaperStage()
    first = stage.on_command(command(0, 0.0, T_START), 0.0)
    again = stage.on_command(command(0, 0.0, T_START), 0.0)
    assert again == first and stage.counters["setpoint_replayed"] == 1
    stage.on_command(command(1, 0.02, _moved(0.001)), 0.0)
    stage.on_command(command(2, 0.04, _moved(0.002)), 0.0)
    assert stage.on_command(command(1, 0.02, _moved(0.001)), 0.0) == []  # not the last
    assert stage.counters["commands_duplicate"] == 0 and stage.counters["source_restarts"] == 1


def test_a_repeated_seq_without_its_setpoint_is_a_duplicate() -> None:
    stage = ReshaperStage(lockstep=False)
    stage.on_command(command(0, 0.0, T_START), now=1.0)
    stage.on_command(command(1, 0.0, T_START), now=0.5)  # core time back: refused
    assert stage.counters["commands_out_of_order"] == 1
    assert stage.on_command(command(1, 0.0, T_START), now=1.1) == []
    assert stage.counters["commands_duplicate"] == 1


def test_a_restarted_bridge_starts_a_fresh_core_at_the_measured_pose() -> None:
    stage = ReshaperStage()
    for i in range(30):
        stage.on_command(command(i, i * 0.02, _moved(0.0005 * i)), 0.0)
    T_meas = _moved(0.004)
    stage.on_tcp(tcp(30 * TICK, T_meas), 0.0)
    old_core = stage.core
    out = stage.on_command(command(0, 30 * 0.02, _moved(0.02)), 0.0)  # seq back to 0
    assert stage.counters["source_restarts"] == 1 and stage.core is not old_core
    assert np.allclose(position(out[0]), T_meas[:3, 3], atol=1e-12), "jumped to the command"
    for i in range(1, 80):
        out = stage.on_command(command(i, (30 + i) * 0.02, _moved(0.02)), 0.0)
    assert np.allclose(position(out[0]), _moved(0.02)[:3, 3], atol=1e-9)  # blended in


# ---- the hold rule -------------------------------------------------------------------------
def test_a_hold_before_any_setpoint_holds_the_measured_pose() -> None:
    stage = ReshaperStage()
    T_meas = _moved(0.01)
    stage.on_tcp(tcp(0, T_meas), 0.0)
    out = stage.on_command(command(0, 0.0, _moved(0.05), enable=False), 0.0)
    assert stage.counters["seeded_at_measured_pose"] == 1 and stage.counters["holding"] == 1
    assert np.allclose(position(out[0]), T_meas[:3, 3], atol=1e-12)


def test_lockstep_holds_the_pose_measured_at_the_commands_tick() -> None:
    stage = ReshaperStage()
    for i in range(10):
        stage.on_tcp(tcp(i * TICK, _moved(0.001 * i)), 0.0)
        stage.on_command(command(i, i * TICK * DT, _moved(0.001 * i)), 0.0)
    stage.on_tcp(tcp(10 * TICK, _moved(0.0123)), 0.0)
    stage.on_tcp(tcp(11 * TICK, _moved(0.05)), 0.0)  # a later state is in too
    out = stage.on_command(command(10, 10 * TICK * DT, _moved(0.2), enable=False), 0.0)
    assert np.allclose(position(out[0]), _moved(0.0123)[:3, 3], atol=1e-12)
    assert stage.counters["measured_pose_unkeyed"] == 0
    out = stage.on_command(command(11, 13 * TICK * DT, _moved(0.2)), 0.0)  # tick 13: not in
    assert stage.counters["measured_pose_unkeyed"] == 1


def test_real_time_silence_becomes_a_stale_hold_at_the_measured_pose() -> None:
    stage = ReshaperStage(lockstep=False)
    for i in range(20):
        stage.on_command(command(i, 0.0, _moved(0.0005 * i)), now=10.0 + 0.02 * i)
    t_last = 10.0 + 0.02 * 19
    assert stage.step(t_last + 0.01) == []  # within the timer period: nothing
    T_meas = _moved(0.003)
    stage.on_tcp(tcp(5, T_meas), 0.0)
    out = stage.step(t_last + 0.021)  # the timer: an update without a command
    assert len(out) == 1 and stage.counters["stale_holds"] == 0  # still fresh
    out = stage.step(t_last + 0.25)  # past the 0.2 s operator budget
    assert stage.counters["stale_holds"] == 1
    assert np.allclose(position(out[0]), T_meas[:3, 3], atol=1e-12)
    assert out[0].stamp == t_last + 0.25


# ---- constraint estimates and the lock-step identification hand-over ------------------------
def test_an_invalid_estimate_is_refused_and_the_line_in_force_kept() -> None:
    stage = ReshaperStage()
    assert stage.on_constraint(estimate(0.0), 0.0) == []
    line = stage.line
    assert line is not None and stage.counters["constraints"] == 1
    bad = estimate(0.5).model_copy(update={"rho": -1.0})
    assert stage.on_constraint(bad, 0.0) == []
    assert stage.counters["constraints_rejected"] == 1 and stage.line is line


def test_a_constrained_command_is_projected_on_the_line_in_force() -> None:
    stage = ReshaperStage()
    stage.on_constraint(estimate(0.0), 0.0)
    off = _moved(0.01, 0.01)  # off the AXIS direction
    for i in range(60):  # past the hand-over blend
        out = stage.on_command(command(i, i * 0.02, off, constrained=True), 0.0)
    sp = out[0]
    assert sp.constrained
    d = position(sp) - T_START[:3, 3]
    u = AXIS / np.linalg.norm(AXIS)
    assert np.linalg.norm(d - (d @ u) * u) < 1e-9, "not on the line"
    assert abs(d @ u - (off[:3, 3] - T_START[:3, 3]) @ u) < 1e-9


def _identify(stage: ReshaperStage, now: float) -> float:
    """Commands 0..9 with identify on, 10 with it off; returns the stamp of 10."""
    for i in range(11):
        stage.on_command(command(i, i * 0.02, _moved(0.001 * i), identify=i < 10), now)
    return 10 * 0.02


def test_after_an_identification_commands_wait_for_its_estimate_in_order() -> None:
    stage = ReshaperStage()
    t_j = _identify(stage, now=100.0)
    assert stage.awaiting == t_j and stage.counters["identifications_awaited"] == 1
    assert stage.on_command(command(11, 0.22, _moved(0.011), constrained=True), 100.1) == []
    assert stage.on_command(command(12, 0.24, _moved(0.012), constrained=True), 100.2) == []
    assert stage.counters["commands_queued"] == 2
    assert stage.on_constraint(estimate(0.1, seq=0), 100.3) == []  # not the awaited one
    assert stage.counters["constraints_unkeyed"] == 1 and stage.awaiting == t_j
    out = stage.on_constraint(estimate(t_j, seq=1), 100.4)
    assert [s.answers_command_seq for s in out] == [11, 12] and all(s.constrained for s in out)
    assert stage.awaiting is None


def test_a_queued_command_that_ends_an_identification_makes_the_rest_wait_again() -> None:
    stage = ReshaperStage()
    t_j = _identify(stage, now=0.0)
    for i, identify in ((11, True), (12, False), (13, False)):
        assert stage.on_command(command(i, i * 0.02, _moved(0.001 * i), identify=identify),
                                0.0) == []
    out = stage.on_constraint(estimate(t_j), 0.0)
    assert [s.answers_command_seq for s in out] == [11, 12] and stage.awaiting == 12 * 0.02
    out = stage.on_constraint(estimate(12 * 0.02, seq=1), 0.0)
    assert [s.answers_command_seq for s in out] == [13] and stage.awaiting is None


def test_an_estimate_that_came_first_is_not_waited_for() -> None:
    stage = ReshaperStage()
    stage.on_constraint(estimate(10 * 0.02), 0.0)
    _identify(stage, now=0.0)
    assert stage.awaiting is None and stage.counters["identifications_awaited"] == 0


def test_the_wait_for_an_estimate_ends_after_its_budget_on_the_callers_clock() -> None:
    stage = ReshaperStage(ReshaperStageConfig(identify_wait_s=2.0))
    _identify(stage, now=50.0)
    stage.on_command(command(11, 0.22, _moved(0.011)), 50.1)
    assert stage.step(51.9) == [] and stage.awaiting is not None
    out = stage.step(52.1)
    assert [s.answers_command_seq for s in out] == [11] and not out[0].constrained
    assert stage.counters["identify_wait_timeouts"] == 1


def test_real_time_does_not_wait_for_an_estimate() -> None:
    stage = ReshaperStage(lockstep=False)
    for i in range(11):
        stage.on_command(command(i, 0.0, _moved(0.001 * i), identify=i < 10), now=0.02 * i)
    assert stage.awaiting is None
    assert len(stage.on_command(command(11, 0.0, _moved(0.011)), now=0.22)) == 1


def test_unexpected_inputs_are_counted() -> None:
    stage = ReshaperStage()
    assert stage.handle(Setpoint(seq=0, stamp=0.0, t0=pose_msg(T_START), lambda_des=(0.0,) * 6,
                                 pose_des=pose_msg(T_START), constrained=False, alpha=0.0,
                                 answers_command_seq=0), 0.0) == []
    assert stage.counters["unexpected_inputs"] == 1


# ---- the node over Zenoh -----------------------------------------------------------------
R = "reshaper_stage"
TIMEOUT = 90.0  # [s] bound of every wait on a loaded machine (never a timing assertion)


def _wait(rig: ZenohRig, pred: Callable[[], bool], what: str) -> None:
    rig.wait(pred, what, TIMEOUT, poll=0.005)


def _inputs() -> list[tuple[Message, bool]]:
    """A lock-step session: (message, answered by a setpoint). Motion, an identification,
    a queued command released by its estimate, constrained motion, a hold, a replay, a
    restarted bridge."""
    msgs: list[tuple[Message, bool]] = []
    for i in range(40):
        T = _moved(0.0005 * i, 0.0002 * i)
        msgs.append((tcp(i * TICK, _moved(0.0004 * i, 0.0002 * i)), False))
        msgs.append((command(i, i * TICK * DT, T, identify=5 <= i < 25, constrained=i >= 25,
                             enable=not 32 <= i < 35), i != 26))
        if i == 26:  # 25 ended the identification: 26 waits for the estimate of 25's stamp
            msgs.append((estimate(25 * TICK * DT), True))
    msgs.append((command(39, 39 * TICK * DT, _moved(0.02)), True))  # replayed
    for i in range(10):  # the bridge restarted
        stamp = (40 + i) * TICK * DT
        msgs.append((tcp((40 + i) * TICK, _moved(0.015)), False))
        msgs.append((command(i, stamp, _moved(0.01 + 0.0005 * i)), True))
    return msgs


@pytest.mark.slow
def test_the_node_publishes_what_the_stage_returns_over_zenoh(zenoh_rig: ZenohRig) -> None:
    """The reshaper node on its own Zenoh session, fed by a second session through a router:
    every setpoint it publishes equals, field for field, what a stage fed the same messages
    returns (the stage's values crossing the wire exactly)."""
    from services.reshaper.node import ReshaperNode

    rig = zenoh_rig
    node = rig.start(lambda nbus: ReshaperNode(NodeConfig(
        "reshaper", robot=R, connect=rig.connect, clock="lockstep", stats_period_s=0.5), nbus))
    bus = rig.session()
    lock = threading.Lock()
    got: list[Setpoint] = []

    def on_setpoint(key: str, msg: Message) -> None:
        with lock:
            got.append(msg)  # type: ignore[arg-type]

    up = threading.Event()
    bus.subscribe(key_for(Setpoint, R), on_setpoint)
    # declared after the setpoints' subscription: the node's NodeStats arriving here means
    # the router knows both subscriptions (and the node's, declared before its first stats)
    bus.subscribe(key_for(NodeStats, R, "reshaper"), lambda k, m: up.set())
    stage = ReshaperStage()
    want: list[Setpoint] = []
    _wait(rig, up.is_set, "the reshaper node's stats")
    for msg, answered in _inputs():
        want += stage.handle(msg, time.monotonic())
        bus.publish(key_for(type(msg), R), msg)
        if isinstance(msg, TcpState):  # on its own key: it may overtake or be overtaken
            _wait(rig, lambda m=msg: node.stage.latest_tcp == m, f"TcpState {msg.seq}")
        elif isinstance(msg, OperatorCommand) and not answered:  # so is the estimate
            n = stage.counters["commands_queued"]
            _wait(rig, lambda n=n: node.counter("commands_queued") == n,  # type: ignore[misc]
                  f"command {msg.seq} queued")
        if answered:
            n = len(want)
            _wait(rig, lambda n=n: len(got) >= n, f"setpoint {n}")  # type: ignore[misc]
    rig.close()  # the node stopped: its counters are final
    with lock:
        assert got == want
    assert len(want) == 40 + 1 + 10
    c = node.counters()
    for name in ("setpoint_replayed", "source_restarts", "identifications_awaited",
                 "commands_queued"):
        assert c[name] == 1 == stage.counters[name], name
    assert c.get("measured_pose_unkeyed", 0) == 0 == stage.counters["measured_pose_unkeyed"]
    assert c["holding"] == stage.counters["holding"] > 0


def test_the_registry_names_the_stage() -> None:
    from services.stages import stage_class

    assert stage_class("reshaper") is ReshaperStage and ReshaperStage.service == "reshaper"
    with pytest.raises(ValueError, match="no stage named"):
        stage_class("nothing")
