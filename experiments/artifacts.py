"""Per-run files: the TCP pose + wrench CSV (the `screwrail identify` format), the operator
command stream (the bridge's recording format) and a Rerun recording made by the telemetry
core (services.telemetry), fed the run's messages in order.

The recording is written after the run from its Trajectory (simulated time is the stamp),
with the 1 kHz streams at 100 Hz and the 50 Hz streams in full; the fixture's ground-truth
path is the telemetry's reference, so the recording shows the deviation from it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import se3
from experiments.lockstep import Trajectory
from schemas import (
    Buttons,
    ConstraintEstimate,
    Message,
    OperatorCommand,
    Pose,
    SafetyEvent,
    Setpoint,
    TcpState,
    Wrench,
)
from schemas.convert import floats
from schemas.supervision import SafetyEventKind
from services.identifier.stage import estimate_msg
from services.operator_bridge.recording import CommandWriter
from services.telemetry.core import Telemetry
from services.telemetry.sinks import open_recording

CSV_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw", "fx", "fy", "fz", "mx", "my", "mz")
RRD_DECIMATION = 10  # 1 kHz -> 100 Hz in the recording
SAFETY_KINDS: dict[str, SafetyEventKind] = {
    "haptic_warning": "haptic_warning", "protective_stop": "protective_stop",
    "re_enabled": "re_enabled",
}


def trajectory_table(traj: Trajectory) -> np.ndarray:
    """(n, 14) rows t, position, quaternion (x, y, z, w), wrench (f, n) of every state."""
    p = traj.pose[:, :3, 3]
    q = se3.matrix_to_quat(traj.pose[:, :3, :3])
    return np.column_stack([traj.t, p, q, traj.wrench])


def write_csv(traj: Trajectory, path: Path) -> Path:
    """The run's TCP pose + wrench trajectory, columns t,x,y,z,qx,qy,qz,qw,fx,fy,fz,mx,my,mz."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, trajectory_table(traj), delimiter=",", header=",".join(CSV_COLUMNS),
               comments="", fmt="%.9g")
    return path


def write_commands(traj: Trajectory, path: Path) -> Path:
    """The run's operator command stream in the bridge's recording format (replayable with
    services.operator_bridge.recording.read_commands -> experiments.lockstep.ReplaySource)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        writer = CommandWriter(f, {"run": traj.label, "scene": traj.scene,
                                   "controller": traj.controller, "seed": traj.seed})
        for c in traj.commands:
            writer.write(c)
    return path


def write_rrd(
    traj: Trajectory, path: Path, reference: se3.ConstraintLine | None = None
) -> Path:
    """One Rerun recording of the run through the telemetry core (see module docstring)."""
    stream = open_recording(record=path, recording_id=traj.label)
    messages = list(_messages(traj))
    messages.sort(key=lambda km: km[1].stamp)
    with Telemetry(stream, reference=reference) as tel:
        for key, msg in messages:
            tel.handle(key, msg, msg.stamp)
    return path


def _poses(T: np.ndarray) -> list[Pose]:
    """(n, 4, 4) -> wire Poses (one batched quaternion conversion)."""
    q = se3.matrix_to_quat(T[:, :3, :3])
    return [Pose(position=floats(T[i, :3, 3]), quaternion_xyzw=floats(q[i])) for i in range(len(T))]


def _messages(traj: Trajectory) -> list[tuple[str, Message]]:
    out: list[tuple[str, Message]] = []
    ks = range(0, len(traj.t), RRD_DECIMATION)
    tcp = _poses(traj.pose[::RRD_DECIMATION])
    cmd = _poses(traj.command_pose)
    sp = _poses(traj.setpoint_pose)
    for i, k in enumerate(ks):
        t = float(traj.t[k])
        out.append(("state/tcp", TcpState(seq=i, stamp=t, pose=tcp[i],
                                           twist=floats(np.zeros(6)), answers_state_seq=k)))
        w = traj.wrench[k]
        out.append(("state/wrench", Wrench(seq=i, stamp=t, force=floats(w[:3]),
                                            torque=floats(w[3:]), state_seq=k)))
    for j, t in enumerate(traj.tick_t):
        out.append(("operator/command", OperatorCommand(
            seq=j, stamp=float(t), pose=cmd[j],
            buttons=Buttons(enable=bool(traj.command_engaged[j]), clutch=False,
                            identify=bool(traj.identifying[j]), constrained=False),
            stale=False, device_seq=j)))
        out.append(("reshaper/setpoint", Setpoint(
            seq=j, stamp=float(t), t0=sp[j], lambda_des=floats(np.zeros(6)),
            pose_des=sp[j], constrained=bool(traj.setpoint_constrained[j]), alpha=0.0,
            answers_command_seq=j)))
    n_safety = 0
    for ev in traj.events:
        kind = SAFETY_KINDS.get(ev.kind)
        if kind is not None:
            out.append(("events/safety", SafetyEvent(
                seq=n_safety, stamp=float(ev.t), kind=kind, source="experiments",
                detail=ev.detail[:1024], values={})))
            n_safety += 1
    for s, est in enumerate(traj.estimates):
        msg: ConstraintEstimate = estimate_msg(est, s, float(est.t_last or 0.0))
        out.append(("identifier/constraint", msg))
    return out
