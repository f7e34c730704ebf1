"""A synthetic, schema-valid message stream of a door opening, to exercise telemetry alone.

Used by the tests and to measure recording sizes without the stack:

    python -m services.telemetry.synthetic --duration 60 --record out/synthetic.rrd

The door turns about a vertical hinge; the TCP runs `offset_m` radially outside the true
circle (so the recorded deviation must read offset_m), one wrench sample carries a spike
(so the decimated force peak must keep it; with a safety event and a haptic request), and a
ConstraintEstimate of the true line is published part-way through. Every message type of the
key table appears. Receive times equal stamps plus a fixed per-stream delay.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import se3
from schemas import (
    Buttons,
    ConstraintEstimate,
    ControllerMode,
    HapticFeedback,
    JointState,
    Message,
    NodeStats,
    OperatorCommand,
    Pose,
    SafetyEvent,
    Setpoint,
    SimGroundTruth,
    TcpState,
    TorqueCommand,
    Uncertainty,
    Wrench,
    key_for,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DoorSession:
    """Parameters of the synthetic session (SI units)."""

    robot: str = "indy7"
    duration_s: float = 2.0
    rate_hz: int = 1000  # joint state / wrench / tcp / torque / ground truth
    command_every: int = 20  # operator command + setpoint every Nth step (50 Hz)
    radius_m: float = 0.3
    opening_rad: float = 1.2  # door angle at the end of the session
    hinge: tuple[float, float, float] = (0.4, -0.1, 0.5)  # a point of the vertical axis
    offset_m: float = 0.003  # TCP radial offset from the true path
    rho: float = 0.1
    spike_step: int = 777  # a wrench sample with a large force (not a multiple of 10)
    spike_force_N: float = 42.0
    constraint_at_s: float = 0.5  # when the ConstraintEstimate is published
    torque_delay_s: float = 0.0003  # receive delay of the answers after their state
    setpoint_delay_s: float = 0.002

    @property
    def steps(self) -> int:
        """Number of 1 kHz steps."""
        return int(round(self.duration_s * self.rate_hz))


def _pose(T: np.ndarray) -> Pose:
    p, q = se3.pq_from_pose(T)
    return Pose(position=tuple(float(x) for x in p), quaternion_xyzw=tuple(float(x) for x in q))


def door_t0(session: DoorSession) -> np.ndarray:
    """T0: the TCP start pose, radius_m from the hinge along +x, tool pointing down."""
    T0 = np.eye(4)
    T0[:3, :3] = np.diag([1.0, -1.0, -1.0])  # rotation by pi about x
    T0[:3, 3] = np.array(session.hinge) + np.array([session.radius_m, 0.0, 0.0])
    return T0


def door_line(session: DoorSession) -> se3.ConstraintLine:
    """The true path: T(theta) = exp(S theta) T0 = T0 exp(theta Ad(T0^-1) S)."""
    T0 = door_t0(session)
    screw = se3.twist_from_screw([0.0, 0.0, 1.0], session.hinge, 0.0)
    body = se3.Ad(se3.inverse(T0)) @ screw
    return se3.ConstraintLine(T0, body, 0.5 * session.opening_rad * body, session.rho)


def _angle(session: DoorSession, t: float) -> float:
    """Door angle [rad]: smooth cosine ramp from 0 to opening_rad."""
    s = min(max(t / session.duration_s, 0.0), 1.0)
    return 0.5 * session.opening_rad * (1.0 - math.cos(math.pi * s))


def _estimate(session: DoorSession, line: se3.ConstraintLine, seq: int, t: float) -> Message:
    T0 = line.T0
    hinge = np.array(session.hinge)
    hinge[2] = T0[2, 3]  # the axis point nearest T0's origin
    return ConstraintEstimate(
        seq=seq, stamp=t, t0=_pose(T0), line=tuple(float(x) for x in line.line),
        lambda_bar=tuple(float(x) for x in line.lambda_bar), rho=line.rho, kind="revolute",
        axis=(0.0, 0.0, 1.0), point=tuple(float(x) for x in hinge), pitch=0.0,
        radius=session.radius_m,
        uncertainty=Uncertainty(axis_deg=0.1, radius_m=0.001, pitch_m_per_rad=0.0005),
        med=0.002, samples_used=100, singular_value_ratio=0.01,
    )


def door_messages(session: DoorSession = DoorSession()) -> Iterator[tuple[str, Message, float]]:
    """(key, message, receive_time) in receive order, as a telemetry subscriber sees them."""
    robot = session.robot
    k_joint, k_wrench = key_for(JointState, robot), key_for(Wrench, robot)
    k_tcp, k_tau = key_for(TcpState, robot), key_for(TorqueCommand, robot)
    k_truth, k_cmd = key_for(SimGroundTruth, robot), key_for(OperatorCommand, robot)
    k_set, k_con = key_for(Setpoint, robot), key_for(ConstraintEstimate, robot)
    k_mode, k_safety = key_for(ControllerMode, robot), key_for(SafetyEvent, robot)
    k_haptic = key_for(HapticFeedback, robot)
    k_stats = key_for(NodeStats, robot, "controller")
    line = door_line(session)
    screw = se3.twist_from_screw([0.0, 0.0, 1.0], session.hinge, 0.0)
    T0 = line.T0
    hinge = np.array(session.hinge)
    dt = 1.0 / session.rate_hz
    constraint_step = int(round(session.constraint_at_s * session.rate_hz))
    published = False
    yield k_mode, ControllerMode(seq=0, stamp=0.0, mode="C4", enabled=True,
                                 requested_by="supervisor"), 0.0
    for k in range(session.steps):
        t = k * dt
        theta = _angle(session, t)
        T_true = se3.exp(screw * theta) @ T0
        radial = T_true[:3, 3] - hinge
        radial[2] = 0.0
        T_tcp = T_true.copy()
        T_tcp[:3, 3] += session.offset_m * radial / np.linalg.norm(radial)
        q = tuple(0.3 * math.sin(0.5 * t + i) for i in range(6))
        yield k_joint, JointState(seq=k, stamp=t, q=q, dq=(0.0,) * 6, tau_measured=q,
                                  status="ok", sim_step=k), t
        force = session.spike_force_N if k == session.spike_step else 2.0 + math.sin(t)
        yield k_wrench, Wrench(seq=k, stamp=t, force=(force, 0.0, 0.0),
                               torque=(0.0, 0.1, 0.0), state_seq=k), t
        yield k_truth, SimGroundTruth(seq=k, stamp=t, tcp_pose=_pose(T_true),
                                      fixture_q={"door_hinge": theta}, realised_pitch=None,
                                      state_seq=k), t
        yield k_tcp, TcpState(seq=k, stamp=t, pose=_pose(T_tcp), twist=(0.01, 0, 0, 0, 0, 0.1),
                              answers_state_seq=k), t + session.torque_delay_s
        yield k_tau, TorqueCommand(seq=k, stamp=t, tau=q, answers_state_seq=k), (
            t + session.torque_delay_s)
        if k == session.spike_step:
            yield k_safety, SafetyEvent(
                seq=0, stamp=t, kind="haptic_warning", source="controller",
                detail="force above the vibration threshold",
                values={"force_norm_N": force}), t + session.torque_delay_s
            yield k_haptic, HapticFeedback(seq=0, stamp=t, strength=0.8, duration_s=0.5,
                                           reason="wrench_warning"), t + session.torque_delay_s
        if k == constraint_step:
            yield k_con, _estimate(session, line, 0, t), t
            published = True
        if k % session.command_every == 0:
            j = k // session.command_every
            yield k_cmd, OperatorCommand(
                seq=j, stamp=t, pose=_pose(T_tcp), device_seq=j, stale=False,
                buttons=Buttons(enable=True, clutch=False, identify=not published,
                                constrained=published)), t
            alpha = float(line.alpha_of(line.lambda_of_pose(T_tcp)))
            lam = line.lambda_at(alpha) if published else line.lambda_of_pose(T_tcp)
            yield k_set, Setpoint(
                seq=j, stamp=t, t0=_pose(T0), lambda_des=tuple(float(x) for x in lam),
                pose_des=_pose(T0 @ se3.exp(lam)), constrained=published,
                alpha=alpha if published else 0.0, answers_command_seq=j,
            ), t + session.setpoint_delay_s
        if k % session.rate_hz == 0:
            yield k_stats, NodeStats(seq=k // session.rate_hz, stamp=t, service="controller",
                                     counters={"late_commands": k // 100,
                                               "rejected.wrong_type": 0}), t


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of the synthetic recording."""
    from services.telemetry.config import TelemetryConfig

    parser.add_argument("--duration", type=float, default=60.0, help="session length [s]")
    parser.add_argument("--decimation", type=int, default=TelemetryConfig.decimation,
                        help="log every Nth message of the 1 kHz streams (default %(default)s)")
    parser.add_argument("--record", type=Path, default=Path("out/synthetic.rrd"),
                        metavar="FILE.rrd", help="output file (default %(default)s)")
    parser.add_argument("--flush-every", type=float, metavar="S",
                        help="flush the recording every S seconds of session time, as a node "
                             "running in real time with flush_tick_s = S would")


def run_from_args(args: argparse.Namespace) -> int:
    """Write a synthetic session's recording and print its size as JSON."""
    from services.telemetry.config import TelemetryConfig
    from services.telemetry.core import Telemetry
    from services.telemetry.sinks import open_recording

    session = DoorSession(duration_s=args.duration)
    config = TelemetryConfig(decimation=args.decimation)
    n = 0
    next_flush = args.flush_every
    with Telemetry(open_recording(record=args.record, config=config), config) as telemetry:
        for key, msg, receive_time in door_messages(session):
            telemetry.handle(key, msg, receive_time)
            n += 1
            if next_flush is not None and msg.stamp >= next_flush:
                telemetry.stream.flush()
                next_flush += args.flush_every
    size = args.record.stat().st_size
    print(json.dumps({"duration_s": args.duration, "decimation": args.decimation,
                      "flush_every_s": args.flush_every, "messages": n, "file": str(args.record),
                      "bytes": size,
                      "bytes_per_s": round(size / args.duration)}))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m services.telemetry.synthetic``."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    add_arguments(parser)
    logging.basicConfig(level=logging.INFO)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
