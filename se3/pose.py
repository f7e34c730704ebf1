"""Pose conventions: position + unit quaternion (x, y, z, w) <-> 4x4 transforms.

This is the one place that fixes the quaternion order of our API and wire format.
MuJoCo's (w, x, y, z) is converted in `robots.mujoco_conventions`, nowhere else.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from se3.so3 import matrix_to_quat, quat_to_matrix

Array = NDArray[np.float64]

UNIT_QUATERNION_TOLERANCE = 1e-6  # |‖q‖ - 1| accepted on the wire


def quat_normalize(q: ArrayLike) -> Array:
    """Scale a quaternion (x, y, z, w) to unit length; raises ValueError on a zero quaternion."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("quaternion of zero length cannot be normalised")
    return q / n


def pose_from_pq(p: ArrayLike, q_xyzw: ArrayLike) -> Array:
    """Position [m] + unit quaternion (x, y, z, w) -> 4x4 transform (stacks allowed)."""
    p = np.asarray(p, dtype=np.float64)
    R = quat_to_matrix(q_xyzw)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pq_from_pose(T: ArrayLike) -> tuple[Array, Array]:
    """4x4 transform -> (position [m], unit quaternion (x, y, z, w) with w >= 0)."""
    T = np.asarray(T, dtype=np.float64)
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


def is_rigid_transform(T: ArrayLike, tol: float = 1e-6) -> bool:
    """True when T is 4x4 with an orthonormal, right-handed rotation and a [0 0 0 1] last row."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0, 0, 0, 1], atol=tol)
    )
