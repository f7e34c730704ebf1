"""Constraint fixtures (``mujoco.MjSpec``): drawer (prismatic), door (revolute), valve (helical).

Every fixture is defined in the robot base frame by its screw: axis direction S, a point on
the axis (unused for prismatic) and the pitch h [m/rad] (helical: translation along S = h x
rotation about S). A handle body ``fx_handle`` sits at ``handle_pose`` when the fixture's
joints are at 0; its frame is the grasp frame (= the TCP frame at grasp), so +z of the handle
points away from the tool and all fixture geometry is placed beyond the tool's tip.

Helical = a slide and a hinge on the same body, coupled by a joint equality
``slide = h * hinge`` (``polycoef = (0, h, 0, 0, 0)``). MuJoCo equalities are soft: the
realised pitch is measured (``tests/simulator/test_fixtures.py``) and published as ground truth.
Fixture moving bodies are gravity-compensated (a real valve or drawer does not move on its own).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import mujoco
import numpy as np
from numpy.typing import NDArray

import se3
from robots.mujoco_conventions import quat_from_matrix_wxyz

Array = NDArray[np.float64]

FIXTURE_CONTYPE = 0  # fixture geoms collide with the arm (contype 1) but not with each other
FIXTURE_CONAFFINITY = 1
HANDLE_BODY = "fx_handle"
MOVING_BODY = "fx_moving"
BASE_BODY = "fx_base"
SLIDE_JOINT = "fx_slide"
HINGE_JOINT = "fx_hinge"
COUPLING_EQ = "fx_helix"
POST_LENGTH = 0.07  # [m] handle post, from the grip centre away from the tool


class FixtureKind(StrEnum):
    PRISMATIC = "prismatic"
    REVOLUTE = "revolute"
    HELICAL = "helical"


@dataclass(frozen=True)
class FixtureSpec:
    """A one-DoF constraint in the robot base frame.

    ``axis``: unit S; ``point``: a point on the screw axis [m] (ignored for prismatic);
    ``pitch``: h [m/rad] (helical only; 0 otherwise); ``handle_pose``: (position [m],
    quaternion xyzw) of the grasp frame at fixture coordinate 0. ``coord_range``: range of the
    primary coordinate (slide [m] for prismatic, hinge [rad] otherwise). ``damping``
    [N s/m or N m s/rad] and ``frictionloss`` [N or N m] act on the primary joint.
    ``eq_solref``/``eq_solimp``: softness of the helical coupling.
    """

    kind: FixtureKind
    axis: tuple[float, float, float]
    point: tuple[float, float, float]
    handle_pose: tuple[tuple[float, float, float], tuple[float, float, float, float]]
    pitch: float = 0.0
    coord_range: tuple[float, float] = (-1.75, 1.75)
    damping: float = 0.5
    frictionloss: float = 0.2
    moving_mass: float = 1.0  # [kg]
    eq_solref: tuple[float, float] = (0.002, 1.0)
    eq_solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.001, 0.5, 2.0)

    def __post_init__(self) -> None:
        s = np.asarray(self.axis, dtype=float)
        if abs(np.linalg.norm(s) - 1.0) > 1e-9:
            raise ValueError(f"fixture axis must be a unit vector, got {self.axis}")
        if self.kind is not FixtureKind.HELICAL and self.pitch != 0.0:
            raise ValueError(f"pitch {self.pitch} given for a {self.kind} fixture")
        if self.kind is FixtureKind.HELICAL and self.pitch == 0.0:
            raise ValueError("a helical fixture needs a non-zero pitch (use revolute)")
        if self.kind is not FixtureKind.PRISMATIC and self.radius < 1e-3:
            raise ValueError(f"handle is on the axis (radius {self.radius:.4f} m)")

    def twist_base(self) -> Array:
        """Unit screw twist (v, ω) (6,) of the fixture in the base frame (eq. 3).

        Prismatic: (S, 0); otherwise (-S x point + h S, S). The grasp frame moves as
        T(θ) = exp([twist] θ) T_base_handle0 for fixture coordinate θ (slide [m] or hinge [rad]).
        """
        s = np.asarray(self.axis, dtype=float)
        if self.kind is FixtureKind.PRISMATIC:
            return np.concatenate([s, np.zeros(3)])
        p = np.asarray(self.point, dtype=float)
        return np.concatenate([-np.cross(s, p) + self.pitch * s, s])

    def T_base_handle(self, coord: float) -> Array:
        """Grasp-frame pose (4, 4) at fixture coordinate ``coord`` (ideal, rigid fixture)."""
        return np.asarray(se3.exp(self.twist_base() * coord) @ self.T_base_handle0)

    @property
    def T_base_handle0(self) -> Array:
        """Grasp-frame pose at fixture coordinate 0 (4, 4)."""
        p, q = self.handle_pose
        return np.asarray(se3.pose_from_pq(np.asarray(p), np.asarray(q)))

    @property
    def radius(self) -> float:
        """Distance from the handle (grip centre) to the axis [m]; 0 for prismatic."""
        if self.kind is FixtureKind.PRISMATIC:
            return 0.0
        d = np.asarray(self.handle_pose[0]) - np.asarray(self.point)
        s = np.asarray(self.axis)
        return float(np.linalg.norm(d - (d @ s) * s))

    @property
    def T_base_axis(self) -> Array:
        """Fixture frame F (4, 4): z = S; origin on the axis nearest the handle; x toward it."""
        s = np.asarray(self.axis, dtype=float)
        p_h = np.asarray(self.handle_pose[0], dtype=float)
        if self.kind is FixtureKind.PRISMATIC:
            origin = p_h
            x = _any_perpendicular(s)
        else:
            o = np.asarray(self.point, dtype=float)
            origin = o + ((p_h - o) @ s) * s
            x = (p_h - origin) / np.linalg.norm(p_h - origin)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(s, x), s])
        T[:3, 3] = origin
        return T


def _any_perpendicular(s: Array) -> Array:
    a = np.array([0.0, 0.0, 1.0]) if abs(s[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(a, s)
    return x / np.linalg.norm(x)


def _pose_fields(T: Array) -> tuple[list[float], list[float]]:
    return list(T[:3, 3]), list(quat_from_matrix_wxyz(T[:3, :3]))


def _add_box(body: mujoco.MjsBody, name: str, T: Array, half: tuple[float, float, float]) -> None:
    pos, quat = _pose_fields(T)
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half),
        pos=pos,
        quat=quat,
        rgba=[0.55, 0.4, 0.25, 1.0],
        contype=FIXTURE_CONTYPE,
        conaffinity=FIXTURE_CONAFFINITY,
    )


@dataclass(frozen=True)
class GraspCompliance:
    """Compliance between the handle and the fixture (a real grasp is not rigid).

    Implemented as three slides and a ball joint at the grip centre, with springs
    (``stiffness``: N/m, N m/rad) and dampers (``damping``: N s/m, N m s/rad). The springs
    are integrated explicitly: with the 0.3 kg handle, 3e4 N/m / 300 N m/rad and damping
    (60, 0.6) are stable at dt = 1 ms; 1e5 N/m was not in every scene.
    """

    stiffness: tuple[float, float]
    damping: tuple[float, float]


GRASP_JOINTS = ("fx_grasp_x", "fx_grasp_y", "fx_grasp_z", "fx_grasp_ball")


def add_fixture(spec: mujoco.MjSpec, fx: FixtureSpec, grasp: GraspCompliance | None = None) -> None:
    """Add the fixture's bodies, joints and (helical) coupling equality to ``spec``.

    With ``grasp``, the handle is mounted on the moving body through a compliant 6-DoF joint.
    """
    T_bF = fx.T_base_axis
    T_bH = fx.T_base_handle0
    T_FH = np.linalg.inv(T_bF) @ T_bH  # handle in the moving body at coordinate 0
    pos, quat = _pose_fields(T_bF)
    base = spec.worldbody.add_body(name=BASE_BODY, pos=pos, quat=quat)
    moving = base.add_body(name=MOVING_BODY)
    moving.gravcomp = 1.0
    moving.explicitinertial = True
    moving.mass = fx.moving_mass
    moving.ipos = list(T_FH[:3, 3] / 2)
    moving.inertia = [0.02 * fx.moving_mass] * 3

    lo, hi = fx.coord_range
    if fx.kind is FixtureKind.PRISMATIC:
        moving.add_joint(
            name=SLIDE_JOINT,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, 0.0, 1.0],
            range=[lo, hi],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=[fx.damping, 0.0, 0.0],
            frictionloss=fx.frictionloss,
        )
    else:
        if fx.kind is FixtureKind.HELICAL:
            moving.add_joint(
                name=SLIDE_JOINT,
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[0.0, 0.0, 1.0],
                limited=mujoco.mjtLimited.mjLIMITED_FALSE,
            )
        moving.add_joint(
            name=HINGE_JOINT,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            range=[lo, hi],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=[fx.damping, 0.0, 0.0],
            frictionloss=fx.frictionloss,
        )
    _add_moving_geometry(base, moving, fx, T_FH)

    hpos, hquat = _pose_fields(T_FH)
    moving.add_site(name="fx_mount", pos=hpos, quat=hquat, size=[0.004, 0.0, 0.0])
    handle = moving.add_body(name=HANDLE_BODY, pos=hpos, quat=hquat)
    handle.explicitinertial = True
    handle.gravcomp = 1.0
    handle.mass = 0.3  # with the inertia below, keeps the grasp springs stable at dt = 1 ms
    handle.inertia = [3e-3, 3e-3, 3e-3]
    if grasp is not None:
        kt, kr = grasp.stiffness
        ct, cr = grasp.damping
        for name, axis in zip(GRASP_JOINTS[:3], np.eye(3), strict=True):
            handle.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=list(axis),
                stiffness=[kt, 0.0, 0.0],
                damping=[ct, 0.0, 0.0],
            )
        handle.add_joint(
            name=GRASP_JOINTS[3],
            type=mujoco.mjtJoint.mjJNT_BALL,
            stiffness=[kr, 0.0, 0.0],
            damping=[cr, 0.0, 0.0],
        )
    handle.add_geom(
        name="fx_handle_post",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[0.012, 0.0, 0.0],
        fromto=[0.0, 0.0, -0.03, 0.0, 0.0, POST_LENGTH],
        rgba=[0.8, 0.1, 0.1, 1.0],
        contype=FIXTURE_CONTYPE,
        conaffinity=FIXTURE_CONAFFINITY,
    )
    handle.add_site(name="fx_grip", size=[0.006, 0.0, 0.0])

    if fx.kind is FixtureKind.HELICAL:
        eq = spec.add_equality(
            name=COUPLING_EQ,
            type=mujoco.mjtEq.mjEQ_JOINT,
            name1=SLIDE_JOINT,
            name2=HINGE_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
        )
        eq.data[:5] = [0.0, fx.pitch, 0.0, 0.0, 0.0]  # slide = h * hinge
        eq.solref = list(fx.eq_solref)
        eq.solimp = list(fx.eq_solimp)


def _add_moving_geometry(
    base: mujoco.MjsBody, moving: mujoco.MjsBody, fx: FixtureSpec, T_FH: Array
) -> None:
    """Drawer box / door panel / valve wheel, beyond the handle post (away from the tool)."""
    a = T_FH[:3, 2]  # approach direction (handle +z) in F
    grip = T_FH[:3, 3]
    if fx.kind is FixtureKind.PRISMATIC:
        T = np.eye(4)
        T[:3, :3] = T_FH[:3, :3]
        T[:3, 3] = grip + (POST_LENGTH + 0.06) * a
        _add_box(moving, "fx_drawer", T, (0.12, 0.15, 0.06))
        return
    r = fx.radius
    along = 1.0 if a[2] >= 0 else -1.0  # which way along the axis is "beyond the tool"
    if abs(a[2]) < 0.5:  # tool approaches sideways: put the body beside the grip instead
        along = 0.0
    offset = along * (POST_LENGTH + 0.01)
    if fx.kind is FixtureKind.REVOLUTE:
        T = np.eye(4)
        T[:3, 3] = [(r + 0.08) / 2, 0.0, grip[2] + offset + along * 0.125]
        _add_box(moving, "fx_door", T, ((r + 0.08) / 2, 0.015, 0.125 if along else 0.02))
        stem_z = (grip[2] + offset - along * 0.05, grip[2] + offset + along * 0.30)
    else:
        moving.add_geom(
            name="fx_wheel",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r + 0.025, 0.01, 0.0],
            pos=[0.0, 0.0, grip[2] + offset + along * 0.01],
            rgba=[0.3, 0.5, 0.3, 1.0],
            contype=FIXTURE_CONTYPE,
            conaffinity=FIXTURE_CONAFFINITY,
        )
        stem_z = (grip[2] + offset + along * 0.02, grip[2] + offset + along * 0.30)
    base.add_geom(
        name="fx_axis_post",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.015, 0.0, 0.0],
        fromto=[0.0, 0.0, stem_z[0], 0.0, 0.0, stem_z[1]],
        rgba=[0.4, 0.4, 0.4, 1.0],
        contype=FIXTURE_CONTYPE,
        conaffinity=FIXTURE_CONAFFINITY,
    )
