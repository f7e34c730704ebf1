"""Simulator core: wrench convention (push the tool), safety, clipping, determinism, truth."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots import indy7
from services.simulator.core import SimConfig, Simulator
from services.simulator.mismatch import DEFAULT, IDEAL, FTSensorConfig
from services.simulator.safety import EventKind, ProtectiveLimits, RobotStatus

NO_STOP = SimConfig(limits=ProtectiveLimits(1e9, 1e9))
KP, KD = 400.0, 30.0


def _hold_pd(sim: Simulator, robot: indy7.RobotModel) -> np.ndarray:
    st = sim.joint_state()
    q0 = np.asarray(sim.scene.start_q)
    return robot.gravity(st.q) + KP * (q0 - st.q) - KD * st.dq


def _settle_with_push(sim: Simulator, push_world: np.ndarray, steps: int = 1500):  # type: ignore[no-untyped-def]
    robot = indy7.RobotModel()
    sim.data.xfrc_applied[sim.index.tool_body] = push_world
    w = sim.last_wrench()
    for _ in range(steps):
        _, w = sim.step(_hold_pd(sim, robot))
    return w


def test_pushing_the_tool_reads_the_push_in_the_sensor_frame() -> None:
    """Environment pushes the tool with F at the tool COM: we must read +F (not -F), n = c x F."""
    sim = Simulator("door_free", IDEAL, NO_STOP)
    F = np.array([12.0, -5.0, -8.0])
    w = _settle_with_push(sim, np.array([*F, 0.0, 0.0, 0.0]))
    mujoco.mj_kinematics(sim.model, sim.data)
    R = sim.data.site_xmat[sim.index.ft_site].reshape(3, 3)
    c_world = sim.data.xipos[sim.index.tool_body] - sim.data.site_xpos[sim.index.ft_site]
    f_s = R.T @ F
    n_s = R.T @ np.cross(c_world, F)
    assert np.abs(w.wrench[:3] - f_s).max() < 0.02 * np.linalg.norm(F)
    assert np.abs(w.wrench[3:] - n_s).max() < 0.02 * np.linalg.norm(n_s) + 1e-3
    assert sim.joint_state().status is RobotStatus.OK


def test_wrench_maps_to_joints_with_the_sensor_body_jacobian() -> None:
    """J_body(ft_sensor)^T w equals the joint torque MuJoCo gets from the same push."""
    sim = Simulator("door_free", IDEAL, NO_STOP)
    push = np.array([6.0, 9.0, -4.0, 0.3, -0.2, 0.5])
    w = _settle_with_push(sim, push)
    q = sim.joint_state().q
    J = indy7.RobotModel().jacobian_local(q, "ft_sensor")
    mujoco.mj_kinematics(sim.model, sim.data)
    mujoco.mj_comPos(sim.model, sim.data)
    qfrc = np.zeros(sim.model.nv)
    b = sim.index.tool_body
    mujoco.mj_applyFT(sim.model, sim.data, push[:3], push[3:], sim.data.xipos[b], b, qfrc)
    tau_true = qfrc[sim.index.arm_dof]
    assert np.abs(J.T @ w.wrench - tau_true).max() < 0.02 * np.abs(tau_true).max()


def test_tool_weight_is_compensated_in_any_orientation() -> None:
    """No contact: the wrench is ~0 at rest although MuJoCo's sensor reads the tool weight."""
    sim = Simulator("door_free", IDEAL, NO_STOP)
    robot = indy7.RobotModel()
    q_target = np.asarray(sim.scene.start_q) + np.array([0.3, -0.2, 0.4, 1.0, 0.8, -1.2])
    for _ in range(2500):
        st = sim.joint_state()
        sim.step(robot.gravity(st.q) + KP * (q_target - st.q) - KD * st.dq)
    raw = sim.data.sensordata[sim.index.force_adr : sim.index.force_adr + 3]
    assert np.linalg.norm(raw) > 5.0  # MuJoCo's raw reading includes ~0.9 kg of tool
    assert np.abs(sim.last_wrench().wrench).max() < 0.02  # residual: still settling


def test_protective_stop_latches_safe_hold_and_needs_re_enable() -> None:
    sim = Simulator("door_free", IDEAL, SimConfig(limits=ProtectiveLimits(50.0, 30.0)))
    robot = indy7.RobotModel()
    sim.data.xfrc_applied[sim.index.tool_body, :3] = [0.0, 0.0, -80.0]
    st, _ = sim.step(_hold_pd(sim, robot))
    for _ in range(5):
        st, _ = sim.step(_hold_pd(sim, robot))
    events = sim.drain_events()
    assert [e.kind for e in events] == [EventKind.PROTECTIVE_STOP]
    assert events[0].values["force_norm_N"] > 50.0
    assert st.status is RobotStatus.PROTECTIVE_STOP
    # the applied torque is the safe hold, not the command
    hold = robot.gravity(st.q) - np.asarray(sim.config.hold_damping) * st.dq
    st, _ = sim.step(_hold_pd(sim, robot))
    assert not np.allclose(st.tau_measured, _hold_pd(sim, robot), atol=1.0)
    assert np.abs(st.tau_measured - hold).max() < 5.0
    assert not sim.re_enable()  # still pushing
    sim.data.xfrc_applied[:] = 0.0
    for _ in range(300):
        sim.step(None)
    assert sim.re_enable()
    assert [e.kind for e in sim.drain_events()] == [EventKind.RE_ENABLED]
    st, _ = sim.step(_hold_pd(sim, robot))
    assert st.status is RobotStatus.OK
    assert sim.counters.protective_stops == 1


def test_torques_are_clipped_and_counted() -> None:
    sim = Simulator("door_free", IDEAL, NO_STOP)
    st, _ = sim.step(np.full(6, 1e4))
    assert np.allclose(np.abs(st.tau_measured), indy7.TORQUE_LIMITS)
    assert sim.counters.torque_clipped_steps == 1
    st, _ = sim.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    assert sim.counters.rejected_commands == 1
    assert st.status is RobotStatus.SAFE_HOLD


def test_safe_hold_holds_the_ideal_plant_and_damps_the_real_one() -> None:
    ideal = Simulator("door_free", IDEAL, NO_STOP)
    for _ in range(500):
        st, _ = ideal.step(None)
    assert np.abs(st.q - np.asarray(ideal.scene.start_q)).max() < 1e-9
    assert st.status is RobotStatus.SAFE_HOLD
    real = Simulator("door_free", DEFAULT, NO_STOP)
    for _ in range(1000):
        st, _ = real.step(None)
    # unknown payload and inertia errors: it sags slowly, it does not fall
    assert np.abs(st.dq).max() < 0.2
    assert np.abs(st.q - np.asarray(real.scene.start_q)).max() < 0.2


def test_same_seed_same_run_and_noise_differs_by_seed() -> None:
    def run(seed: int) -> np.ndarray:
        sim = Simulator("revolute_r30", DEFAULT, dataclasses.replace(NO_STOP, seed=seed))
        robot = indy7.RobotModel()
        out = []
        for _ in range(200):
            st, w = sim.step(_hold_pd(sim, robot))
            out.append(np.concatenate([st.q, w.wrench]))
        return np.array(out)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 6:], c[:, 6:])


def test_ground_truth_pose_matches_the_nominal_kinematics() -> None:
    sim = Simulator("revolute_r30", DEFAULT, NO_STOP)
    robot = indy7.RobotModel()
    for _ in range(50):
        st, _ = sim.step(_hold_pd(sim, robot) + 3.0)
    gt = sim.ground_truth()
    assert gt.state_seq == st.seq == 50
    assert gt.t == pytest.approx(st.t)
    assert np.abs(gt.T_base_tcp - robot.fk(st.q)).max() < 1e-9
    assert gt.attached and set(gt.fixture_q) == {"fx_hinge"}


def test_joint_state_and_wrench_are_numbered_and_timed() -> None:
    sim = Simulator("door_free", IDEAL, NO_STOP)
    first = sim.joint_state()
    assert first.seq == 0 and first.t == 0.0
    st, w = sim.step(None)
    assert st.seq == 1 and st.t == pytest.approx(0.001)
    assert w.state_seq == 1 and w.t == pytest.approx(0.0)


def test_sensor_model_is_applied() -> None:
    mm = dataclasses.replace(IDEAL, ft=FTSensorConfig(bias=(1.0, 0, 0, 0, 0, 0.1)))
    sim = Simulator("door_free", mm, NO_STOP)
    _, w = sim.step(None)
    assert w.wrench[0] == pytest.approx(1.0, abs=1e-6)
    assert w.wrench[5] == pytest.approx(0.1, abs=1e-6)
    assert np.abs(sim.ground_truth().wrench_true).max() < 1e-6


def test_plant_differs_from_the_nominal_model() -> None:
    sim = Simulator("door_free", DEFAULT, NO_STOP)
    q = np.asarray(sim.scene.start_q)
    sim.data.qpos[sim.index.arm_qpos] = q
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    nominal = indy7.pinocchio_model()
    g_nom = pin.computeGeneralizedGravity(nominal, nominal.createData(), q)
    assert np.abs(sim.data.qfrc_bias[sim.index.arm_dof] - g_nom).max() > 0.5
    assert sim.model.dof_frictionloss[sim.index.arm_dof].max() > 0


def test_a_passive_arm_yields_in_the_direction_the_sensor_reports() -> None:
    """Gravity comp only (zero stiffness): a push moves the TCP the way the wrench says."""
    sim = Simulator("door_free", IDEAL, NO_STOP)
    robot = indy7.RobotModel()
    p0 = sim.ground_truth().T_base_tcp[:3, 3]
    push = np.array([0.0, 10.0, 0.0])
    sim.data.xfrc_applied[sim.index.tool_body, :3] = push
    for _ in range(150):
        st = sim.joint_state()
        _, w = sim.step(robot.gravity(st.q) - 2.0 * st.dq)
    gt = sim.ground_truth()
    moved = gt.T_base_tcp[:3, 3] - p0
    R = robot.fk(sim.joint_state().q, "ft_sensor")[:3, :3]
    f_world = R @ w.wrench[:3]
    assert moved @ push > 0 and np.linalg.norm(moved) > 1e-3
    assert f_world @ push / 10.0 > 5.0  # mostly the push (the rest accelerates the tool)
    # admittance-style sign check: J^T w drives the nominal model the way the plant moved
    J = robot.jacobian_local(sim.joint_state().q, "ft_sensor")
    M = robot.mass_matrix(sim.joint_state().q)
    qdd = np.linalg.solve(M, J.T @ w.wrench)
    v_world = (
        robot.fk(sim.joint_state().q)[:3, :3]
        @ (robot.jacobian_local(sim.joint_state().q) @ qdd)[:3]
    )
    assert v_world @ push > 0
