"""Node logic on the in-memory bus (real cores, no transport): freshness, replay, rejection."""

from __future__ import annotations

import numpy as np

from robots import indy7
from schemas import (
    JointState,
    Message,
    Setpoint,
    TcpState,
    TorqueCommand,
    Wrench,
    encode,
    key_for,
)
from schemas.convert import pose_msg
from screwrail.bus import InMemoryBus
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.inprocess import run_inprocess
from screwrail.runtime.scenarios import get_scenario
from services.controller.node import ControllerNode, ControllerNodeConfig
from services.simulator.node import CONTRACT_COUNTERS, SimNodeConfig, SimulatorNode

R = "indy7"


def collect(bus: InMemoryBus) -> list[Message]:
    out: list[Message] = []
    bus.subscribe(f"screwrail/{R}/**", lambda k, m: out.append(m))
    return out


def state(seq: int, q: tuple[float, ...]) -> tuple[Wrench, JointState]:
    w = Wrench(seq=seq, stamp=seq * 1e-3, force=(0.0,) * 3, torque=(0.0,) * 3, state_seq=seq)
    js = JointState(seq=seq, stamp=seq * 1e-3, q=q, dq=(0.0,) * 6, tau_measured=(0.0,) * 6,
                    status="ok", sim_step=seq)
    return w, js


def setpoint(stamp: float, T: np.ndarray, seq: int = 0) -> Setpoint:
    p = pose_msg(T)
    return Setpoint(seq=seq, stamp=stamp, t0=p, lambda_des=(0.0,) * 6, pose_des=p,
                    constrained=False, alpha=0.0, answers_command_seq=seq)


def test_controller_waits_for_the_tick_setpoint_and_answers_each_state_once() -> None:
    bus = InMemoryBus()
    ControllerNode(NodeConfig("controller"), bus, ControllerNodeConfig(tick_every=20))
    seen = collect(bus)
    q0 = tuple(float(v) for v in get_scenario("hold").get_scene().start_q)
    w, js = state(0, q0)
    bus.publish(key_for(Wrench, R), w)
    bus.publish(key_for(JointState, R), js)
    tcp = [m for m in seen if isinstance(m, TcpState)]
    assert [t.answers_state_seq for t in tcp] == [0]
    assert not any(isinstance(m, TorqueCommand) for m in seen), "answered before the setpoint"
    T = np.eye(4)
    T[:3, 3] = tcp[0].pose.position
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    bus.publish(key_for(Setpoint, R), setpoint(0.0, T))
    cmds = [m for m in seen if isinstance(m, TorqueCommand)]
    assert [c.answers_state_seq for c in cmds] == [0]
    bus.publish(key_for(JointState, R), js)  # re-published while the simulator waits
    cmds2 = [m for m in seen if isinstance(m, TorqueCommand)]
    assert cmds2[-1] == cmds[0] and len(cmds2) == 2  # the cached answer, not a second step
    # a state without its wrench is not answered; one whose wrench arrives later is
    w1, js1 = state(1, q0)
    bus.publish(key_for(JointState, R), js1)
    assert len([m for m in seen if isinstance(m, TorqueCommand)]) == 2
    bus.publish(key_for(Wrench, R), w1)
    assert [m for m in seen if isinstance(m, TorqueCommand)][-1].answers_state_seq == 1
    # garbage on the state key is counted and answers nothing
    bus.publish_raw(key_for(JointState, R), encode(js1).replace(b'"ok"', b'"bogus"'))
    # counted per delivery: the controller's subscription and the test's collector
    assert bus.stats.rejected() == {"invalid_value": 2}
    assert len([m for m in seen if isinstance(m, TorqueCommand)]) == 3


def test_nodes_on_the_in_memory_bus_equal_the_in_process_composition() -> None:
    steps = 300
    bus = InMemoryBus()
    rec: dict[int, JointState] = {}
    bus.subscribe(key_for(JointState, R),
                  lambda k, m: rec.setdefault(m.seq, m))  # type: ignore[arg-type, union-attr]
    ControllerNode(NodeConfig("controller"), bus, ControllerNodeConfig(tick_every=0))
    sim = SimulatorNode(NodeConfig("simulator"), bus,
                        SimNodeConfig(scenario="hold", max_steps=steps, pace=False))
    sim.run_lockstep()
    ref = run_inprocess("hold", steps, tick_every=0)
    q = np.array([rec[k].q for k in range(steps + 1)])
    assert np.array_equal(q, ref.q)
    assert sim.counter("steps") == steps


def test_simulator_accepts_a_restarted_controllers_commands() -> None:
    """Commands are ordered by the state they answer, not by the sender's seq (which a
    restarted controller starts again at 0)."""
    bus = InMemoryBus()
    sim = SimulatorNode(NodeConfig("simulator"), bus, SimNodeConfig(scenario="hold"))
    key = key_for(TorqueCommand, R)
    tau = (0.0,) * 6
    sim._published_k = 10  # as if states 0..10 had been published
    bus.publish(key, TorqueCommand(seq=500, stamp=0.0, tau=tau, answers_state_seq=5))
    bus.publish(key, TorqueCommand(seq=0, stamp=0.0, tau=tau, answers_state_seq=6))
    assert sim._cmd is not None and sim._cmd.answers_state_seq == 6
    bus.publish(key, TorqueCommand(seq=1, stamp=0.0, tau=tau, answers_state_seq=4))  # older
    bus.publish(key, TorqueCommand(seq=2, stamp=0.0, tau=tau, answers_state_seq=6))  # replay
    assert sim._cmd.answers_state_seq == 6 and sim._cmd.seq == 0
    assert sim.counter("commands_out_of_order") == 1
    assert sim.counter("commands_duplicate") == 1


def test_reshaper_follows_a_restarted_bridge() -> None:
    from schemas import Buttons, OperatorCommand
    from services.reshaper.node import ReshaperNode

    bus = InMemoryBus()
    node = ReshaperNode(NodeConfig("reshaper"), bus)
    seen = collect(bus)
    T = get_scenario("hold").start_pose()
    buttons = Buttons(enable=True, clutch=False, identify=False, constrained=False)

    def cmd(seq: int, t: float, dx: float) -> OperatorCommand:
        T2 = T.copy()
        T2[0, 3] += dx
        return OperatorCommand(seq=seq, stamp=t, pose=pose_msg(T2), buttons=buttons,
                               stale=False, device_seq=seq)

    key = key_for(OperatorCommand, R)
    for i in range(50):
        bus.publish(key, cmd(i, 0.02 * i, 0.0))
    bus.publish(key, cmd(0, 1.0, 0.01))  # the bridge restarted: seq back to 0
    for i in range(1, 60):
        bus.publish(key, cmd(i, 1.0 + 0.02 * i, 0.01))
    sps = [m for m in seen if isinstance(m, Setpoint)]
    assert node.counter("source_restarts") == 1
    assert sps[-1].answers_command_seq == 59
    assert abs(sps[-1].pose_des.position[0] - (T[0, 3] + 0.01)) < 1e-9  # follows the new stream


def test_simulator_refuses_future_answers_and_out_of_range_torques() -> None:
    bus = InMemoryBus()
    sim = SimulatorNode(NodeConfig("simulator"), bus, SimNodeConfig(scenario="hold"))
    key = key_for(TorqueCommand, R)
    sim._publish_state(sim._state, sim._wrench, "ok")  # state 0 is out
    bus.publish(key, TorqueCommand(seq=9, stamp=0.0, tau=(0.0,) * 6, answers_state_seq=10**6))
    assert sim._cmd is None and sim.counter("commands_future") == 1
    huge = (1e6, 0.0, 0.0, 0.0, 0.0, 0.0)
    bus.publish(key, TorqueCommand(seq=10, stamp=0.0, tau=huge, answers_state_seq=0))
    assert sim._cmd is None and sim.counter("rejected.out_of_range") == 1
    bus.publish(key, TorqueCommand(seq=0, stamp=0.0, tau=(1.0,) * 6, answers_state_seq=0))
    assert sim._cmd is not None and sim._cmd.answers_state_seq == 0  # honest answer accepted


def test_simulator_clips_over_limit_torques_held_at_start_contract_counters() -> None:
    """Driver contract: counters present at 0 before any step, state 0 held (not ok), a
    torque between the limit and 10x the limit applied clipped and counted, beyond rejected."""
    bus = InMemoryBus()
    sim = SimulatorNode(NodeConfig("simulator"), bus, SimNodeConfig(scenario="hold"))
    counters = sim.counters()
    assert {k: counters.get(k) for k in CONTRACT_COUNTERS} == dict.fromkeys(CONTRACT_COUNTERS, 0)
    seen = collect(bus)
    sim._publish_state(sim._state, sim._wrench, sim._status(sim._state.status.value))
    assert [m.status for m in seen if isinstance(m, JointState)] == ["safe_hold"]
    key = key_for(TorqueCommand, R)
    lim = float(indy7.TORQUE_LIMITS[5])
    beyond = (0.0,) * 5 + (10.5 * lim,)
    bus.publish(key, TorqueCommand(seq=0, stamp=0.0, tau=beyond, answers_state_seq=0))
    assert sim._cmd is None and sim.counters()["rejected_commands"] == 1
    tau = (0.0,) * 5 + (-1.5 * lim,)
    bus.publish(key, TorqueCommand(seq=1, stamp=0.0, tau=tau, answers_state_seq=0))
    assert sim._cmd is not None and sim._cmd.tau == tau
    sim._step(sim._cmd.tau, hold=False)
    assert sim._state.tau_measured[5] == -lim
    assert sim._status(sim._state.status.value) == "ok"
    after = sim.counters()
    assert after["torque_clipped_steps"] == 1 and after["steps"] == 1, after
    assert after["rejected_commands"] == 1 and after["safe_hold_steps"] == 0, after


def test_controller_refuses_a_setpoint_beyond_reach() -> None:
    bus = InMemoryBus()
    node = ControllerNode(NodeConfig("controller"), bus, ControllerNodeConfig(tick_every=20))
    T = np.eye(4)
    T[:3, 3] = (50.0, 0.0, 0.0)
    bus.publish(key_for(Setpoint, R), setpoint(0.0, T))
    assert node.counter("rejected.out_of_range") == 1 and node.counter("setpoints") == 0
