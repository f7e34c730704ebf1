"""Clock 1: the same cores composed directly in one process, lock-step, no TCP, no Zenoh.

The reference of the parity test. It mirrors the distributed lock-step chain step by step:
per simulator step k the controller computes TcpState(k) from state k; at every tick
(k % tick_every == 0) the bridge's mapper gets that TCP pose, the emulated operator answers
the tick's clock with its frame for t = k·dt (validated by the bridge's FrameValidator), the
mapper's command goes through the reshaper, and the setpoint applies from step k on. Every
value crosses the same edge conversions as on the wire (the node modules' own functions:
quaternion <-> matrix, float tuples), so the two runs can agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robots import indy7
from schemas import Buttons, OperatorCommand, Setpoint, TcpState
from screwrail.runtime.convert import floats, pose_matrix, pose_msg, vec
from screwrail.runtime.emulated_operator import (
    EMULATOR_MAPPING,
    clocked_frame,
    make_operator,
    start_anchor,
)
from screwrail.runtime.scenarios import get_scenario
from services.controller.controller import make_controller
from services.controller.node import DT, control_setpoint
from services.controller.records import ControlSetpoint, RobotSample
from services.operator_bridge.mapping import ClutchMapper
from services.operator_bridge.node import mapping_config
from services.operator_bridge.protocol import encode_frame
from services.operator_bridge.validation import FrameLimits, FrameValidator, Rejection
from services.reshaper import Reshaper
from services.reshaper.node import operator_input, setpoint_msg
from services.simulator.core import SimConfig, Simulator

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Trajectory:
    """What a run produced, indexed by simulator step."""

    q: Array  # (steps + 1, 6) joint positions of states 0..steps
    dq: Array  # (steps + 1, 6)
    tau: Array  # (steps, 6) torque commands answering states 0..steps-1
    setpoint_steps: tuple[int, ...]  # steps at which a new setpoint took effect


def run_inprocess(
    scenario: str, steps: int, seed: int = 0, tick_every: int = 20, mode: str | None = None
) -> Trajectory:
    """Run `steps` simulator steps of `scenario` with every core in this process."""
    sc = get_scenario(scenario)
    sim = Simulator(sc.get_scene(), config=SimConfig(seed=seed))
    ctl = make_controller(mode or sc.mode, indy7.pinocchio_model())
    mapper = ClutchMapper(mapping_config("y_up"))
    validator = FrameValidator(FrameLimits())
    reshaper = Reshaper()
    operator = make_operator(scenario, seed)
    anchor = start_anchor(scenario)
    state, wrench = sim.joint_state(), sim.last_wrench()
    setpoint: ControlSetpoint | None = None
    qs, dqs, taus, sp_steps = [], [], [], []
    cmd_seq = sp_seq = 0
    for k in range(steps + 1):
        q, dq = vec(floats(state.q)), vec(floats(state.dq))
        qs.append(q)
        dqs.append(dq)
        if k == steps:
            break
        T, V = ctl.evaluator.tcp_state(q, dq)
        tcp = TcpState(seq=k, stamp=state.t, pose=pose_msg(T), twist=floats(V),
                       answers_state_seq=k)
        if tick_every > 0 and k % tick_every == 0:
            t = k * DT
            mapper.update_tcp_pose(pose_matrix(tcp.pose), t)
            frame = clocked_frame(operator, k // tick_every, t, anchor, EMULATOR_MAPPING)
            checked = validator.check(encode_frame(frame).rstrip(b"\n"))
            if isinstance(checked, Rejection):
                raise RuntimeError(f"emulated frame rejected at step {k}: {checked}")
            bc = mapper.on_frame(checked, t)
            if bc is None:
                raise RuntimeError(f"bridge mapper produced no command at step {k}")
            op = OperatorCommand(
                seq=cmd_seq, stamp=bc.t, pose=pose_msg(bc.T_base_tcp),
                buttons=Buttons(enable=bc.buttons.enable, clutch=bc.buttons.clutch,
                                identify=bc.identifying, constrained=bc.constrained),
                stale=bc.stale, device_seq=bc.device_seq or 0,
            )
            cmd_seq += 1
            out = reshaper.update(op.stamp, operator_input(op), None)
            if out is None:
                raise RuntimeError(f"reshaper produced no setpoint at step {k}")
            sp: Setpoint = setpoint_msg(out, sp_seq, op.stamp)
            sp_seq += 1
            setpoint = control_setpoint(sp, None)
            sp_steps.append(k)
        sample = RobotSample(q=q, dq=dq, wrench=vec(floats(wrench.wrench)))
        result = ctl.step(sample, setpoint, mode=None, dt=DT)
        tau = vec(floats(result.tau))
        taus.append(tau)
        state, wrench = sim.step(tau)
    return Trajectory(np.array(qs), np.array(dqs), np.array(taus), tuple(sp_steps))
