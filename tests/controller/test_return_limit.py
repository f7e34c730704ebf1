"""Return limiter: bounded approach after a hold, exact pass-through once caught up, and the
controller node using it after a safety hold (real core, in-memory bus)."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from schemas import JointState, Setpoint, TcpState, TorqueCommand, Wrench, key_for
from schemas.convert import pose_matrix, pose_msg
from screwrail.bus import InMemoryBus
from screwrail.runtime.config import NodeConfig
from screwrail.runtime.scenarios import get_scenario
from services.controller.controller import make_controller
from services.controller.node import ControllerNode, ControllerNodeConfig
from services.controller.records import ControllerError, ControlSetpoint, RobotSample
from services.controller.return_limit import (
    MAX_RATE,
    MAX_SPEED,
    ReturnLimiter,
    ReturnLimits,
    pose_distance,
)

DT = 1e-3
R = "indy7"


def _pose(p: list[float], w: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = se3.so3_exp(np.array(w))
    T[:3, 3] = p
    return T


def _run(lim: ReturnLimiter, sp: ControlSetpoint, start: np.ndarray, n: int) -> list[np.ndarray]:
    poses, prev = [], start
    for _ in range(n):
        out = lim.apply(sp, DT)
        dp, dth = pose_distance(prev, out.pose_des)
        assert dp <= MAX_SPEED * DT * (1 + 1e-9) and dth <= MAX_RATE * DT * (1 + 1e-9), (dp, dth)
        poses.append(out.pose_des)
        prev = out.pose_des
        if out is sp:
            break
    return poses


def test_limited_from_the_held_pose_on_a_straight_path_then_passed_through() -> None:
    held = _pose([0.4, 0.1, 0.5], [0.0, 0.0, 0.0])
    target = _pose([0.4, -0.2, 0.3], [0.3, -0.2, 0.4])
    sp = ControlSetpoint(pose_des=target)
    lim = ReturnLimiter()
    lim.engage(held)
    poses = _run(lim, sp, held, 10_000)
    dp, dth = pose_distance(held, target)
    want = int(np.ceil(max(dp / MAX_SPEED, dth / MAX_RATE) / DT))
    assert want - 1 <= len(poses) <= want + 1
    assert not lim.active and lim.apply(sp, DT) is sp  # released: the same object
    # position on the segment, orientation on the geodesic, the same fraction for both
    d = target[:3, 3] - held[:3, 3]
    w = se3.so3_log(held[:3, :3].T @ target[:3, :3])
    for T in poses[:-1]:
        s = float((T[:3, 3] - held[:3, 3]) @ d / (d @ d))
        np.testing.assert_allclose(T[:3, 3], held[:3, 3] + s * d, atol=1e-12)
        np.testing.assert_allclose(se3.so3_log(held[:3, :3].T @ T[:3, :3]), s * w, atol=1e-9)
    np.testing.assert_array_equal(poses[-1], target)


def test_a_setpoint_within_one_step_passes_unchanged() -> None:
    held = _pose([0.4, 0.1, 0.5], [0.1, 0.0, 0.0])
    near = held.copy()
    near[0, 3] += 0.5 * MAX_SPEED * DT
    sp = ControlSetpoint(pose_des=near)
    lim = ReturnLimiter()
    lim.engage(held)
    assert lim.apply(sp, DT) is sp and not lim.active and lim.limited_steps == 0


def test_lambda_setpoint_approached_along_the_constraint_line() -> None:
    """A door-like screw line: held on the line at α = 0, target at α = 1; every limited
    setpoint lies on the line (λ coordinates interpolated), within the speed bounds."""
    T0 = _pose([0.5, 0.0, 0.4], [0.0, 0.0, 0.0])
    line = se3.ConstraintLine(T0, np.array([0.0, 0.3, 0.0, 0.0, 0.0, 1.0]), np.zeros(6), 0.3)
    target = line.pose_at(1.0)
    lam_t = se3.log(se3.inverse(T0) @ target)
    sp = ControlSetpoint(pose_des=target, t0=T0, lambda_des=lam_t, constraint=line,
                         constrained=True)
    lim = ReturnLimiter()
    held = line.pose_at(0.0)
    lim.engage(held)
    prev = held
    for _ in range(10_000):
        out = lim.apply(sp, DT)
        if out is sp:
            break
        assert not out.constrained and out.constraint is line
        assert out.lambda_des is not None
        lam = out.lambda_des
        np.testing.assert_allclose(line.project(lam), lam, atol=1e-9)  # on the line
        np.testing.assert_allclose(T0 @ se3.exp(lam), out.pose_des, atol=1e-12)
        dp, dth = pose_distance(prev, out.pose_des)
        assert dp <= MAX_SPEED * DT * (1 + 1e-9) and dth <= MAX_RATE * DT * (1 + 1e-9)
        prev = out.pose_des
    else:
        pytest.fail("never caught up")
    dp, dth = pose_distance(held, target)  # the screw's arc is longer than this chord
    assert lim.limited_steps >= int(max(dp / MAX_SPEED, dth / MAX_RATE) / DT) - 1


def test_limits_must_be_positive() -> None:
    with pytest.raises(ControllerError):
        ReturnLimits(max_speed=0.0)
    with pytest.raises(ControllerError):
        ReturnLimits(max_rate=float("nan"))


def _state(seq: int, q: tuple[float, ...], status: str) -> tuple[Wrench, JointState]:
    w = Wrench(seq=seq, stamp=seq * DT, force=(0.0,) * 3, torque=(0.0,) * 3, state_seq=seq)
    js = JointState(seq=seq, stamp=seq * DT, q=q, dq=(0.0,) * 6, tau_measured=(0.0,) * 6,
                    status=status, sim_step=seq)  # type: ignore[arg-type]
    return w, js


def test_node_after_a_safety_hold_does_not_jump_to_a_far_setpoint() -> None:
    """Lock-step, tick every 20: the robot is in safe hold while the operator's setpoint
    moved 0.2 m away; at the first ok state the node's torque is that of holding the
    measured pose (up to one limited step), not the pull toward the far setpoint."""
    bus = InMemoryBus()
    node = ControllerNode(NodeConfig("controller"), bus, ControllerNodeConfig(tick_every=20))
    tcp: list[TcpState] = []
    cmds: list[TorqueCommand] = []
    bus.subscribe(key_for(TcpState, R), lambda k, m: tcp.append(m))  # type: ignore[arg-type]
    bus.subscribe(key_for(TorqueCommand, R),
                  lambda k, m: cmds.append(m))  # type: ignore[arg-type]
    q0 = tuple(float(v) for v in get_scenario("hold").get_scene().start_q)
    far_T = None
    for k in range(41):
        status = "safe_hold" if 1 <= k < 40 else "ok"
        w, js = _state(k, q0, status)
        bus.publish(key_for(Wrench, R), w)
        bus.publish(key_for(JointState, R), js)
        if k % 20 == 0:
            T = pose_matrix(tcp[-1].pose)
            if k == 0:
                held_T, sp_T = T, T  # the operator starts at the measured pose
            else:
                far_T = held_T.copy()
                far_T[1, 3] += 0.2  # the operator moved on while the arm was held
                sp_T = far_T
            p = pose_msg(sp_T)
            bus.publish(key_for(Setpoint, R), Setpoint(
                seq=k, stamp=k * DT, t0=p, lambda_des=(0.0,) * 6, pose_des=p,
                constrained=False, alpha=0.0, answers_command_seq=k))
    assert [c.answers_state_seq for c in cmds] == list(range(41))
    assert far_T is not None
    tau = np.array(cmds[40].tau)
    sample = RobotSample(q=np.array(q0), dq=np.zeros(6), wrench=np.zeros(6))
    hold = make_controller("N1").step(sample, ControlSetpoint(pose_des=held_T), dt=DT).tau
    jump = make_controller("N1").step(sample, ControlSetpoint(pose_des=far_T), dt=DT).tau
    assert np.linalg.norm(jump - hold) > 100 * np.linalg.norm(tau - hold), (tau, hold, jump)
    counters = node.counters()
    assert counters["return_engagements"] >= 1 and counters["return_limited_steps"] >= 1
