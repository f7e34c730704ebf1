"""Messages of the 1 kHz robot loop: joint state, wrist wrench, TCP state, torque command."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import (
    ForceVec,
    JointPositions,
    JointTorques,
    JointVelocities,
    Message,
    MomentVec,
    Pose,
    SeqNo,
    TwistVec,
)

RobotStatus = Literal["ok", "safe_hold", "protective_stop", "fault"]


class JointState(Message):
    """Joint state of an n-joint arm, published by the simulator or a real robot driver.

    q, dq and tau_measured carry n values each, n = the robot's joint count (1..12), base to
    tool in the robot's joint order.
    """

    type: Literal["joint_state"] = "joint_state"
    q: JointPositions = Field(description=(
        "Joint positions [rad], base to tool: n values, n = the robot's joint count (1..12); "
        "the same n in q, dq and tau_measured (checked by the codec; JSON Schema cannot "
        "express it)."))
    dq: JointVelocities = Field(description="Joint velocities [rad/s] (n values).")
    tau_measured: JointTorques = Field(
        description="Measured (applied) joint torques [Nm] (n values).")
    status: RobotStatus = Field(
        description=(
            "Robot status: ok (following torque commands), safe_hold (gravity compensation "
            "+ joint damping after a watchdog trip), protective_stop, fault."
        )
    )
    sim_step: SeqNo = Field(
        description=(
            "The robot's own step counter (1 kHz ticks). The watchdog counts these steps "
            "since the last fresh command."
        )
    )


class Wrench(Message):
    """Wrist force/torque: the wrench the environment exerts on the tool.

    At the F/T sensor's origin, in the sensor frame, bias- and tool-weight-compensated.
    """

    type: Literal["wrench"] = "wrench"
    force: ForceVec = Field(
        description="Force f [N] exerted by the environment on the tool, F/T sensor frame."
    )
    torque: MomentVec = Field(
        description="Moment n [Nm] about the F/T sensor origin, F/T sensor frame."
    )
    state_seq: SeqNo = Field(description="JointState.seq of the sample this wrench belongs to.")


class TcpState(Message):
    """TCP pose and body twist, computed by the controller from the shared robot model."""

    type: Literal["tcp_state"] = "tcp_state"
    pose: Pose = Field(description="TCP pose in the robot base frame (T_base_tcp).")
    twist: TwistVec = Field(
        description=(
            "Body twist (v [m/s], ω [rad/s]) of the TCP, expressed in the TCP frame "
            "(Pinocchio LOCAL)."
        )
    )
    answers_state_seq: SeqNo = Field(description="JointState.seq this was computed from.")


class TorqueCommand(Message):
    """Joint torque command from the controller to the robot.

    The full torque to apply, gravity included: a driver whose robot adds gravity itself
    (libfranka does) subtracts its own model's gravity.
    """

    type: Literal["torque_command"] = "torque_command"
    tau: JointTorques = Field(description=(
        "Joint torques to apply [Nm], gravity included, base to tool: n values, n = the "
        "robot's joint count (1..12); a receiver refuses a command whose n is not its "
        "robot's."))
    answers_state_seq: SeqNo = Field(
        description=(
            "JointState.seq this command answers; the robot judges freshness by it "
            "(paced lock-step: it steps when the answer to its previous state arrives)."
        )
    )
