"""Pinocchio and MuJoCo models of the arm agree; limits and home are sound."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots import indy7
from robots.description import Payload
from robots.mujoco_conventions import site_jacobian_world, site_pose

FRAMES = ("flange", "ft_sensor", "tcp")
TOL = 1e-6


@pytest.fixture(scope="module")
def models() -> tuple[mujoco.MjModel, mujoco.MjData, pin.Model, pin.Data]:
    m = indy7.mjcf_spec().compile()
    pm = indy7.pinocchio_model()
    return m, mujoco.MjData(m), pm, pm.createData()


def _random_qs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lim = indy7.POSITION_LIMITS
    return rng.uniform(lim[:, 0], lim[:, 1], size=(n, 6))


def _mj_at(m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray) -> None:
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)


def test_fk_and_jacobians_agree(models) -> None:  # type: ignore[no-untyped-def]
    m, d, pm, pd = models
    for q in _random_qs(20, seed=1):
        _mj_at(m, d, q)
        pin.computeJointJacobians(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        for frame in FRAMES:
            fid = pm.getFrameId(frame)
            T_mj = site_pose(m, d, frame)
            assert np.abs(T_mj - pd.oMf[fid].homogeneous).max() < TOL, frame
            J_world = site_jacobian_world(m, d, frame)
            J_pin = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            assert np.abs(J_world - J_pin).max() < TOL, frame
            # LOCAL = the same twist expressed in the frame's own axes.
            R = T_mj[:3, :3]
            J_local_mj = np.vstack([R.T @ J_world[:3], R.T @ J_world[3:]])
            J_local = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL)
            assert np.abs(J_local_mj - J_local).max() < TOL, frame


def test_mass_matrix_and_gravity_agree(models) -> None:  # type: ignore[no-untyped-def]
    m, d, pm, pd = models
    for q in _random_qs(20, seed=2):
        _mj_at(m, d, q)
        M_mj = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, M_mj)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert np.abs(M_mj - M_pin).max() < TOL
        g_pin = pin.computeGeneralizedGravity(pm, pd, q)
        assert np.abs(d.qfrc_bias - g_pin).max() < TOL
        assert np.abs(g_pin).max() > 1.0  # gravity is really there


def test_coriolis_agrees(models) -> None:  # type: ignore[no-untyped-def]
    m, d, pm, pd = models
    rng = np.random.default_rng(3)
    for q in _random_qs(5, seed=3):
        v = rng.normal(size=6)
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
        nle = pin.nonLinearEffects(pm, pd, q, v)
        assert np.abs(d.qfrc_bias - nle).max() < TOL


def test_perturbed_models_agree() -> None:
    payload = Payload(mass=1.3, com_tool=(0.01, -0.02, 0.11))
    scale = (1.1, 0.9, 1.2, 1.0, 0.8, 1.05)
    m = indy7.mjcf_spec(payload=payload, link_scale=scale).compile()
    d = mujoco.MjData(m)
    pm = indy7.pinocchio_model(payload_error=payload, link_scale=scale)
    pd = pm.createData()
    nominal = indy7.pinocchio_model()
    nd = nominal.createData()
    for q in _random_qs(5, seed=4):
        _mj_at(m, d, q)
        g = pin.computeGeneralizedGravity(pm, pd, q)
        assert np.abs(d.qfrc_bias - g).max() < TOL
        assert np.abs(g - pin.computeGeneralizedGravity(nominal, nd, q)).max() > 0.5


def test_mjcf_xml_round_trips() -> None:
    xml = indy7.mjcf_xml()
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nv == 6 and m.nu == 6
    names = {m.site(i).name for i in range(m.nsite)}
    assert set(FRAMES) <= names


def test_torque_limits_hold_gravity_with_margin() -> None:
    pm = indy7.pinocchio_model(payload_error=Payload(mass=3.0))
    pd = pm.createData()
    G = np.array([pin.computeGeneralizedGravity(pm, pd, q) for q in _random_qs(3000, seed=5)])
    worst = np.abs(G).max(axis=0)
    assert np.all(1.5 * worst <= indy7.TORQUE_LIMITS), (worst, indy7.TORQUE_LIMITS)


def test_home_is_in_front_pointing_down_and_well_conditioned() -> None:
    robot = indy7.RobotModel()
    T = robot.fk(indy7.HOME_Q)
    assert np.allclose(T[:3, 3], indy7.HOME_TCP_POSITION, atol=1e-4)
    assert T[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999
    assert np.linalg.cond(robot.jacobian_local(indy7.HOME_Q)) < 20.0
    lim = indy7.POSITION_LIMITS
    assert np.all(indy7.HOME_Q - lim[:, 0] > 1.0) and np.all(lim[:, 1] - indy7.HOME_Q > 1.0)


def test_ik_recovers_a_reachable_pose() -> None:
    robot = indy7.RobotModel()
    q_true = indy7.HOME_Q + np.array([0.2, -0.1, 0.15, 0.3, -0.2, 0.5])
    q = robot.ik(robot.fk(q_true), indy7.HOME_Q)
    assert np.abs(robot.fk(q) - robot.fk(q_true)).max() < 1e-8


def test_unknown_frame_lists_choices() -> None:
    with pytest.raises(KeyError, match="available"):
        indy7.RobotModel().fk(indy7.HOME_Q, frame="nope")


def test_local_jacobian_matches_finite_differences_on_the_manifold() -> None:
    robot = indy7.RobotModel()
    q = indy7.HOME_Q + 0.1
    J = robot.jacobian_local(q, "ft_sensor")
    T0 = pin.SE3(robot.fk(q, "ft_sensor"))
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        T1 = pin.SE3(robot.fk(q + dq, "ft_sensor"))
        col = pin.log6(T0.inverse() * T1).vector / eps
        assert np.abs(col - J[:, i]).max() < 1e-5
