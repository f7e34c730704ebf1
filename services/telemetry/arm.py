"""The arm in the 3-D scene: its primitives logged once, the frame poses per joint state.

Each Pinocchio frame that carries geometry gets an entity ``robot/arm/<frame>`` (a sibling of
the others, so its Transform3D is the frame's pose in the base frame); its primitives are
static children (``robot/arm/<frame>/<primitive>``), placed in the frame's own axes. Forward
kinematics comes from the same robot model as the controller's (`robots.indy7.RobotModel`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import rerun as rr
from numpy.typing import NDArray

from robots import indy7
from services.telemetry import paths

Array = NDArray[np.float64]

ARM_ALPHA = 0.55
"""Opacity of the arm: the TCP trail, command and setpoint stay visible through it."""


def _rgba(rgba: Sequence[float]) -> tuple[int, int, int, int]:
    r, g, b, _ = (int(round(255 * c)) for c in rgba)
    return r, g, b, int(round(255 * ARM_ALPHA))


def _z_to(direction: Array) -> rr.Quaternion:
    """The rotation taking +z to `direction` (unit), as a Rerun quaternion (x, y, z, w)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s, c = float(np.linalg.norm(axis)), float(z @ direction)
    if s < 1e-12:
        return rr.Quaternion(xyzw=[0.0, 0.0, 0.0, 1.0] if c > 0 else [1.0, 0.0, 0.0, 0.0])
    half = 0.5 * np.arctan2(s, c)
    x, y, zz = axis / s * np.sin(half)
    return rr.Quaternion(xyzw=[x, y, zz, float(np.cos(half))])


def primitive_archetype(prim: indy7.VisualPrimitive) -> rr.Capsules3D | rr.Cylinders3D:
    """One primitive as a Rerun archetype in its frame's axes (a sphere: a capsule of length 0)."""
    a, b = np.array(prim.segment[0]), np.array(prim.segment[1])
    length = float(np.linalg.norm(b - a))
    direction = (b - a) / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    quat = _z_to(direction)
    color = _rgba(prim.rgba)
    if prim.shape == "cylinder":
        return rr.Cylinders3D(lengths=[length], radii=[prim.radius], centers=[0.5 * (a + b)],
                              quaternions=[quat], colors=[color], fill_mode="solid")
    return rr.Capsules3D(lengths=[length], radii=[prim.radius], translations=[a],
                         quaternions=[quat], colors=[color], fill_mode="solid")


class ArmDrawing:
    """Logs the arm: `log_static` once, `log_pose(q)` per (decimated) joint state."""

    def __init__(self, model: indy7.RobotModel | None = None) -> None:
        self.model = model or indy7.RobotModel()
        self.primitives = indy7.visual_primitives()
        self.frames = tuple(dict.fromkeys(p.frame for p in self.primitives))
        self._frame_ids = [self.model.frame_id(f) for f in self.frames]

    def log_static(self, stream: rr.RecordingStream) -> None:
        for prim in self.primitives:
            stream.log(f"{paths.ARM}/{prim.frame}/{prim.name}", primitive_archetype(prim),
                       static=True)

    def frame_poses(self, q: Sequence[float]) -> list[Array]:
        """T_base_frame (4, 4) of every frame that carries geometry, at joint positions q."""
        m, d = self.model.model, self.model.data
        pin.forwardKinematics(m, d, np.asarray(q, dtype=float))
        pin.updateFramePlacements(m, d)
        return [np.array(d.oMf[i].homogeneous) for i in self._frame_ids]

    def log_pose(self, stream: rr.RecordingStream, q: Sequence[float]) -> None:
        for frame, T in zip(self.frames, self.frame_poses(q), strict=True):
            stream.log(f"{paths.ARM}/{frame}", rr.Transform3D(translation=T[:3, 3],
                                                              mat3x3=T[:3, :3]))
