"""The edges between the cores of the lock-step composition: direct, or as on the wire.

`experiments.lockstep.run` composes the cores in one process. Where the distributed stack
sends a message between two services, the composition calls one method of an `Edges`:

- `Edges` (direct): the cores' own values are handed on (experiments);
- `WireEdges`: each value is turned into the message the sending node publishes and back
  into what the receiving node gives its core, through the stages' own functions (pose <->
  quaternion, float tuples, the identifier's 1e-12 rounding of estimates; the controller
  rebuilds its setpoint from the Setpoint message and the constraint it received itself).
  Every float crosses the wire as repr-precision JSON (exact, tests/runtime/test_bus.py),
  so a run with these edges equals the distributed lock-step stack bit for bit
  (tests/runtime/test_parity.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from schemas.convert import constraint_line, floats, pose_matrix, pose_msg, vec
from se3 import ConstraintLine
from services.controller.records import ControlSetpoint
from services.controller.stage import control_setpoint
from services.identifier.estimate import ConstraintEstimate
from services.identifier.stage import estimate_msg
from services.operator_bridge.mapping import BridgeCommand
from services.operator_bridge.stage import command_msg
from services.reshaper import OperatorInput, ReshapedSetpoint
from services.reshaper.stage import operator_input, setpoint_msg

Array = NDArray[np.float64]


class Edges:
    """Direct edges: the values go from core to core as they are."""

    wire = False

    def vector(self, values: Array) -> Array:
        """A joint-space or wrench vector (JointState, Wrench, TorqueCommand)."""
        return values

    def tcp_pose(self, T: Array) -> Array:
        """The controller's TCP pose as the bridge and the identifier see it (TcpState)."""
        return T

    def operator_input(self, cmd: BridgeCommand, constrained: bool) -> OperatorInput:
        """The bridge's command as the reshaper takes it; `constrained`: projection asked."""
        return OperatorInput(
            T_cmd=cmd.T_base_tcp,
            constrained=constrained,
            enable=cmd.buttons.enable and not cmd.buttons.clutch,
            seq=cmd.seq,
            stale=cmd.stale,
        )

    def control_setpoint(
        self, out: ReshapedSetpoint, stamp: float, line: ConstraintLine | None, fixture: bool
    ) -> ControlSetpoint:
        """The reshaper's setpoint as the controller takes it. `line`: the constraint in force;
        `fixture`: the configuration has a virtual fixture (which pulls toward `line`)."""
        if out.constrained:
            return ControlSetpoint(out.T_des, out.T0, out.lambda_des, out.line, constrained=True)
        vf = line if fixture else None
        return ControlSetpoint(out.T_des, out.T0, out.lambda_des, vf, constrained=False)

    def constraint(self, est: ConstraintEstimate, stamp: float) -> ConstraintLine:
        """An identifier estimate as the reshaper and the controller take it."""
        return est.constraint_line()


class WireEdges(Edges):
    """Every edge through the message of the distributed stack (see the module docstring)."""

    wire = True

    def __init__(self) -> None:
        self._cmd_seq = 0
        self._sp_seq = 0
        self._est_seq = 0

    def vector(self, values: Array) -> Array:
        return vec(floats(values))

    def tcp_pose(self, T: Array) -> Array:
        return pose_matrix(pose_msg(T))

    def operator_input(self, cmd: BridgeCommand, constrained: bool) -> OperatorInput:
        """As the bridge's stage publishes it and the reshaper's stage reads it; the
        projection request is the caller's (for the stack: the command's latch)."""
        msg = command_msg(cmd, self._cmd_seq)
        self._cmd_seq += 1
        if msg.buttons.constrained != constrained:
            buttons = msg.buttons.model_copy(update={"constrained": constrained})
            msg = msg.model_copy(update={"buttons": buttons})
        return operator_input(msg)

    def control_setpoint(
        self, out: ReshapedSetpoint, stamp: float, line: ConstraintLine | None, fixture: bool
    ) -> ControlSetpoint:
        """The Setpoint message carries no line: the controller node adds the constraint it
        received on the identifier's key, whatever its configuration."""
        sp = setpoint_msg(out, self._sp_seq, stamp)
        self._sp_seq += 1
        return control_setpoint(sp, line)

    def constraint(self, est: ConstraintEstimate, stamp: float) -> ConstraintLine:
        """The identifier node's message (T0, line, lambda_bar rounded to 1e-12)."""
        msg = estimate_msg(est, self._est_seq, stamp)
        self._est_seq += 1
        return constraint_line(msg)
