"""The one place where MuJoCo's conventions meet ours.

MuJoCo: quaternions (w, x, y, z); spatial vectors (cvel, cacc, cfrc_*, mj_jac* stacked as
jacr over jacp) in (ω, v) / (n, f) order. Ours: quaternions (x, y, z, w); twists (v, ω);
wrenches (f, n). All functions accept stacks (..., 4) / (..., 6).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def quat_wxyz_to_xyzw(q: ArrayLike) -> Array:
    """MuJoCo (w, x, y, z) -> ours (x, y, z, w)."""
    a = np.asarray(q, dtype=float)
    return np.concatenate([a[..., 1:4], a[..., 0:1]], axis=-1)


def quat_xyzw_to_wxyz(q: ArrayLike) -> Array:
    """Ours (x, y, z, w) -> MuJoCo (w, x, y, z)."""
    a = np.asarray(q, dtype=float)
    return np.concatenate([a[..., 3:4], a[..., 0:3]], axis=-1)


def spatial_mj_to_ours(x: ArrayLike) -> Array:
    """MuJoCo (angular, linear) -> ours (linear, angular): (ω, v) -> (v, ω), (n, f) -> (f, n)."""
    a = np.asarray(x, dtype=float)
    return np.concatenate([a[..., 3:6], a[..., 0:3]], axis=-1)


def spatial_ours_to_mj(x: ArrayLike) -> Array:
    """Ours (linear, angular) -> MuJoCo (angular, linear): (v, ω) -> (ω, v), (f, n) -> (n, f)."""
    a = np.asarray(x, dtype=float)
    return np.concatenate([a[..., 3:6], a[..., 0:3]], axis=-1)


def quat_from_matrix_wxyz(R: ArrayLike) -> Array:
    """Rotation matrix (3, 3) -> MuJoCo quaternion (w, x, y, z), w >= 0."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(np.asarray(R, dtype=float)).reshape(9))
    return -q if q[0] < 0 else q


def matrix_from_quat_wxyz(q: ArrayLike) -> Array:
    """MuJoCo quaternion (w, x, y, z) -> rotation matrix (3, 3)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def pose_from_xpos_xmat(xpos: ArrayLike, xmat: ArrayLike) -> Array:
    """MuJoCo (xpos (3,), xmat (9,) row-major) of a body/site -> T_world_frame (4, 4)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat, dtype=float).reshape(3, 3)
    T[:3, 3] = np.asarray(xpos, dtype=float)
    return T


def site_pose(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> Array:
    """T_world_site (4, 4) of a named site (after mj_kinematics / mj_forward)."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        names = [model.site(i).name for i in range(model.nsite)]
        raise KeyError(f"site {site!r} not in model; available: {names}")
    return pose_from_xpos_xmat(data.site_xpos[sid], data.site_xmat[sid])


def site_jacobian_world(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> Array:
    """Site Jacobian (6, nv), rows ours (v, ω), world axes at the site origin.

    This is Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian.
    """
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        raise KeyError(f"site {site!r} not in model")
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, sid)
    return np.vstack([jacp, jacr])
