"""Conversions between MuJoCo's conventions and ours, against MuJoCo itself."""

from __future__ import annotations

import mujoco
import numpy as np

from robots import indy7
from robots.mujoco_conventions import (
    matrix_from_quat_wxyz,
    quat_from_matrix_wxyz,
    quat_wxyz_to_xyzw,
    quat_xyzw_to_wxyz,
    site_jacobian_world,
    spatial_mj_to_ours,
    spatial_ours_to_mj,
)


def test_quat_orders_round_trip_and_stack() -> None:
    q_wxyz = np.array([[0.9, 0.1, -0.2, 0.3], [1.0, 0.0, 0.0, 0.0]])
    q_xyzw = quat_wxyz_to_xyzw(q_wxyz)
    assert np.allclose(q_xyzw[0], [0.1, -0.2, 0.3, 0.9])
    assert np.allclose(q_xyzw[1], [0.0, 0.0, 0.0, 1.0])
    assert np.allclose(quat_xyzw_to_wxyz(q_xyzw), q_wxyz)


def test_quat_matrix_against_rodrigues() -> None:
    angle, axis = 0.7, np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    q = quat_from_matrix_wxyz(R)
    assert np.allclose(q, [np.cos(angle / 2), *(np.sin(angle / 2) * axis)])
    assert np.allclose(matrix_from_quat_wxyz(q), R)


def test_spatial_order_against_mujoco_velocity() -> None:
    """mj_objectVelocity returns (ω, v); ours is (v, ω) and must match the site Jacobian."""
    m = indy7.mjcf_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:] = indy7.HOME_Q
    d.qvel[:] = np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2])
    mujoco.mj_forward(m, d)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    vel_mj = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, sid, vel_mj, 0)  # world axes
    ours = site_jacobian_world(m, d, "tcp") @ d.qvel
    assert np.allclose(spatial_mj_to_ours(vel_mj), ours)
    assert np.allclose(spatial_ours_to_mj(ours), vel_mj)
    assert not np.allclose(vel_mj, ours)  # the orders really differ
