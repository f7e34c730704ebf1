"""Edge conversions between numpy values of the cores and wire messages (no math beyond
copying floats: every float is converted with float(), so the JSON round trip is exact)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

import se3
from schemas import ConstraintEstimate, Pose

Array = NDArray[np.float64]


def floats(values: Iterable[float]) -> tuple[float, ...]:
    """A tuple of Python floats (what the schemas' vectors hold)."""
    return tuple(float(v) for v in values)


def pose_msg(T: Array) -> Pose:
    """4x4 pose -> wire Pose (position, quaternion (x, y, z, w) with w >= 0)."""
    p, q = se3.pq_from_pose(np.asarray(T, dtype=np.float64))
    return Pose(position=floats(p), quaternion_xyzw=floats(q))


def pose_matrix(pose: Pose) -> Array:
    """Wire Pose -> 4x4 pose."""
    return se3.pose_from_pq(np.asarray(pose.position), np.asarray(pose.quaternion_xyzw))


def vec(values: Iterable[float]) -> Array:
    """Wire vector -> float64 array."""
    return np.asarray(tuple(values), dtype=np.float64)


def constraint_line(msg: ConstraintEstimate) -> se3.ConstraintLine:
    """Wire ConstraintEstimate -> se3.ConstraintLine (the one path function)."""
    return se3.ConstraintLine(pose_matrix(msg.t0), vec(msg.line), vec(msg.lambda_bar), msg.rho)
