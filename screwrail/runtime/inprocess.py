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
from screwrail.runtime.convert import constraint_line, floats, pose_matrix, pose_msg, vec
from screwrail.runtime.emulated_operator import (
    EMULATOR_MAPPING,
    clocked_frame,
    make_operator,
    start_anchor,
)
from screwrail.runtime.scenarios import get_scenario
from se3 import ConstraintLine
from services.controller.controller import make_controller
from services.controller.node import DT, control_setpoint
from services.controller.records import ControlSetpoint, RobotSample
from services.identifier.node import DemoRecorder, Sample, estimate_msg, fit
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
    constraint_steps: tuple[int, ...]  # ticks whose command ended a demonstration
    constraints: tuple[ConstraintLine, ...]  # the identified lines, in order
    setpoints: tuple[Setpoint, ...]  # the reshaper's setpoints, one per tick


def run_inprocess(
    scenario: str,
    steps: int,
    seed: int = 0,
    tick_every: int = 20,
    mode: str | None = None,
    sample_every: int = 10,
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
    recorder = DemoRecorder()
    line: ConstraintLine | None = None
    identify_prev = False
    lines: list[ConstraintLine] = []
    line_steps: list[int] = []
    sp_msgs: list[Setpoint] = []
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
        if k % sample_every == 0:  # the identifier's sample of this state
            recorder.add(Sample(k, tcp.stamp, pose_matrix(tcp.pose), vec(floats(wrench.wrench))))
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
            if op.buttons.identify and not identify_prev:
                recorder.start(op.stamp)
            out = reshaper.update(op.stamp, operator_input(op), line)
            if out is None:
                raise RuntimeError(f"reshaper produced no setpoint at step {k}")
            sp: Setpoint = setpoint_msg(out, sp_seq, op.stamp)
            sp_seq += 1
            sp_msgs.append(sp)
            setpoint = control_setpoint(sp, line)
            sp_steps.append(k)
            if identify_prev and not op.buttons.identify:  # the identifier's final fit
                samples = recorder.stop(op.stamp)
                est = fit(samples, samples[-1].stamp)
                line = constraint_line(estimate_msg(est, len(lines), op.stamp))
                lines.append(line)
                line_steps.append(k)
            identify_prev = op.buttons.identify
        sample = RobotSample(q=q, dq=dq, wrench=vec(floats(wrench.wrench)))
        result = ctl.step(sample, setpoint, mode=None, dt=DT)
        tau = vec(floats(result.tau))
        taus.append(tau)
        state, wrench = sim.step(tau)
    return Trajectory(np.array(qs), np.array(dqs), np.array(taus), tuple(sp_steps),
                      tuple(line_steps), tuple(lines), tuple(sp_msgs))
