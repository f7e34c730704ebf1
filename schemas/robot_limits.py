"""Magnitude checks at the node edge: values that decode but cannot be real are rejected
(counted as ``rejected.out_of_range``, logged) before they reach a core.

The schemas check types, shapes, finiteness and unit quaternions; they cannot know the
robot. These bounds are generous physical envelopes of an Indy7-class arm (0.8 m reach),
its F/T sensor and its torque limits (robots.indy7), not control limits.

Torque commands are the exception to "beyond the limit = rejected": the driver contract
(docs/driver-contract.md, "Torque command") has the driver clip each joint to its torque
limit and count the clipped step. Only a magnitude no controller could mean (more than
TORQUE_REJECT_FACTOR times a joint's limit: a unit or encoding error, or an attack) or a
non-finite value is rejected here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from robots import indy7
from schemas import (
    ConstraintEstimate,
    JointState,
    OperatorCommand,
    Setpoint,
    TcpState,
    TorqueCommand,
    Wrench,
)

MAX_POSITION_M = 2.0  # [m] any pose in the base frame (reach ~0.8 m)
MAX_JOINT_RAD = 2.0 * math.pi  # [rad]
MAX_JOINT_SPEED = 20.0  # [rad/s] (limit 3 rad/s)
MAX_FORCE_N = 2000.0  # [N] F/T sensor range envelope
MAX_MOMENT_NM = 200.0  # [Nm]
MAX_LAMBDA = 100.0  # exponential coordinates (m, rad): many turns, far beyond any task
TORQUE_LIMITS = tuple(float(v) for v in indy7.TORQUE_LIMITS)  # [N m]
TORQUE_REJECT_FACTOR = 10.0
"""|tau_i| above this multiple of joint i's torque limit is rejected; from the limit up to
it the command is applied clipped to the limit (the driver clips and counts)."""


def _norm(v: Iterable[float]) -> float:
    return math.sqrt(sum(x * x for x in v))


def _over(values: Iterable[float], bound: float) -> bool:
    return any(abs(x) > bound for x in values)


def check_joint_state(m: JointState) -> str | None:
    if _over(m.q, MAX_JOINT_RAD):
        return f"|q| above {MAX_JOINT_RAD:.2f} rad"
    if _over(m.dq, MAX_JOINT_SPEED):
        return f"|dq| above {MAX_JOINT_SPEED} rad/s"
    return None


def check_tcp(m: TcpState) -> str | None:
    if _norm(m.pose.position) > MAX_POSITION_M:
        return f"TCP farther than {MAX_POSITION_M} m from the base"
    if _norm(m.twist[:3]) > 20.0 or _norm(m.twist[3:]) > 50.0:
        return "TCP twist out of range"
    return None


def check_wrench(m: Wrench) -> str | None:
    if _norm(m.force) > MAX_FORCE_N:
        return f"|f| above {MAX_FORCE_N} N"
    if _norm(m.torque) > MAX_MOMENT_NM:
        return f"|n| above {MAX_MOMENT_NM} Nm"
    return None


def check_torque(m: TorqueCommand) -> str | None:
    """Reject non-finite torques and any |tau_i| > TORQUE_REJECT_FACTOR x limit_i; a torque
    between the limit and that bound passes (the driver applies it clipped, counted)."""
    for k, (t, lim) in enumerate(zip(m.tau, TORQUE_LIMITS, strict=True)):
        if not math.isfinite(t):
            return f"tau[{k}] = {t} Nm is not finite"
        if abs(t) > TORQUE_REJECT_FACTOR * lim:
            return (f"tau[{k}] = {t:.4g} Nm beyond {TORQUE_REJECT_FACTOR:g} x the joint's "
                    f"limit {lim} Nm")
    return None


def check_setpoint(m: Setpoint) -> str | None:
    if _norm(m.pose_des.position) > MAX_POSITION_M or _norm(m.t0.position) > MAX_POSITION_M:
        return f"pose farther than {MAX_POSITION_M} m from the base"
    if _over(m.lambda_des, MAX_LAMBDA) or abs(m.alpha) > 1e6:
        return "lambda_des / alpha out of range"
    return None


def check_operator_command(m: OperatorCommand) -> str | None:
    if _norm(m.pose.position) > MAX_POSITION_M:
        return f"pose farther than {MAX_POSITION_M} m from the base"
    return None


def check_constraint(m: ConstraintEstimate) -> str | None:
    if _norm(m.t0.position) > MAX_POSITION_M:
        return f"T0 farther than {MAX_POSITION_M} m from the base"
    if _over(m.lambda_bar, MAX_LAMBDA) or not 1e-3 <= m.rho <= 10.0:
        return "lambda_bar or rho out of range"
    if _norm(m.line) == 0.0:
        return "zero line direction"
    return None
