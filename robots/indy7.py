"""Indy7-class arm: MJCF (MuJoCo) and Pinocchio models generated from one description.

The description is :func:`robots.description.load_description` (``robots/data/indy7.json``
plus the choices documented there: COM at the middle of each link's geometry, a wrist F/T
sensor housing between flange and tool, a 0.6 kg tool, the TCP 130 mm beyond the sensing
plane). Both generators below read only that description, and ``tests/robots`` checks that
FK, frame Jacobians, mass matrix and gravity torques agree to 1e-6.

Frames (Pinocchio frame names = MuJoCo site names): ``flange``, ``ft_sensor`` (origin at the
F/T sensor's sensing plane, z along the tool), ``tcp``.

Torque limits (:data:`TORQUE_LIMITS`, Nm): max |g(q)| over 20 000 uniformly sampled
configurations inside the position limits, with the nominal tool and a 3 kg payload at the
TCP, is about (0, 120, 51, 21, 17, 0) Nm (nominal tool only: (0, 85, 29, 9, 5, 0));
``tests/robots/test_indy7.py`` re-checks a 1.5x margin. The chosen limits
(250, 250, 120, 40, 40, 40) keep >= 1.9x margin on every joint that carries gravity, leave
room on the shoulder for the protective limit's force (100 N at 0.8 m = 80 Nm), and are in
the range of a real arm of this size. The public ROS description's 60/50/40/30/20/10 Nm
cannot hold the arm (joint1 needs ~85 Nm with the bare tool).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from robots.description import (
    JOINT_NAMES,
    N_JOINTS,
    ArmDescription,
    BodySpec,
    Payload,
    load_description,
    rpy_to_matrix,
)
from robots.mujoco_conventions import quat_from_matrix_wxyz

Array = NDArray[np.float64]

__all__ = [
    "HOME_Q",
    "JOINT_NAMES",
    "POSITION_LIMITS",
    "TORQUE_LIMITS",
    "VELOCITY_LIMITS",
    "Payload",
    "RobotModel",
    "VisualPrimitive",
    "mjcf_spec",
    "mjcf_xml",
    "pinocchio_model",
    "visual_primitives",
]

_DESC: ArmDescription = load_description()

TORQUE_LIMITS: Array = np.array(_DESC.torque_limits)  # [Nm] (6,)
VELOCITY_LIMITS: Array = np.array(_DESC.velocity_limits)  # [rad/s] (6,)
POSITION_LIMITS: Array = np.array(_DESC.position_limits)  # [rad] (6, 2): lower, upper
ARMATURE: Array = np.array(_DESC.armature)  # [kg m^2] (6,)

# Home (found by IK, see tests): TCP at (0.50, 0.00, 0.30) m in the base frame, tool pointing
# down (tcp z = -z_base, tcp x = -x_base), elbow up; TCP Jacobian condition number ~10.5,
# smallest singular value 0.18, every joint > 1.6 rad from its limit.
HOME_Q: Array = np.array([0.382245, -0.261486, -1.427291, 0.0, -1.452816, 0.382245])
HOME_TCP_POSITION: Array = np.array([0.50, 0.0, 0.30])  # [m] base frame, for reference

ARM_CONTYPE = 1  # arm geoms collide with conaffinity-1 geoms (fixtures, floor), not each other
ARM_CONAFFINITY = 0


def _scaled(body: BodySpec, scale: float) -> tuple[float, Array]:
    return body.mass * scale, np.array(body.inertia) * scale


def _check_scale(link_scale: Sequence[float] | None) -> Array:
    if link_scale is None:
        return np.ones(N_JOINTS)
    s = np.asarray(link_scale, dtype=float)
    if s.shape != (N_JOINTS,) or np.any(s <= 0):
        raise ValueError(f"link_scale must be 6 positive factors for link1..link6, got {s}")
    return s


def _set_inertial(body: mujoco.MjsBody, mass: float, com: Sequence[float], inertia: Array) -> None:
    body.explicitinertial = True
    body.mass = mass
    body.ipos = list(com)
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.fullinertia = [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]


@dataclass(frozen=True)
class VisualPrimitive:
    """One primitive of the arm's geometry, in the frame of the Pinocchio frame ``frame``.

    ``shape`` is ``capsule``, ``cylinder`` or ``sphere``; ``segment`` its axis (from, to) [m]
    (both ends equal for a sphere); ``radius`` [m]; ``rgba`` in 0..1. The MJCF uses the same
    primitives (`mjcf_spec`), so what a viewer draws is what MuJoCo collides with.
    """

    name: str
    frame: str
    shape: str
    segment: tuple[tuple[float, float, float], tuple[float, float, float]]
    radius: float
    rgba: tuple[float, float, float, float]


_GREY_RGBA = (0.75, 0.75, 0.78, 1.0)
_BLUE_RGBA = (0.25, 0.45, 0.85, 1.0)
_HOUSING_RGBA = (0.2, 0.2, 0.2, 1.0)
_TOOL_RGBA = (0.9, 0.5, 0.1, 1.0)


def _shape(spec: BodySpec) -> str:
    a, b = np.array(spec.segment[0]), np.array(spec.segment[1])
    if np.linalg.norm(b - a) < 1e-6:
        return "sphere"
    return "cylinder" if spec.name in ("ft_housing", "tool") else "capsule"


def visual_primitives() -> tuple[VisualPrimitive, ...]:
    """The arm's geometry: a primitive per link (frame ``link0..link6``), the F/T housing
    and the tool (frame ``ft_sensor``); colours as in the MJCF."""
    d = _DESC
    out = [VisualPrimitive(body.name, body.name, _shape(body), body.segment, body.radius,
                           _GREY_RGBA if k == 0 or k % 2 else _BLUE_RGBA)
           for k, body in enumerate(d.links)]
    for body, rgba in ((d.ft_housing, _HOUSING_RGBA), (d.tool, _TOOL_RGBA)):
        out.append(VisualPrimitive(body.name, "ft_sensor", _shape(body), body.segment,
                                   body.radius, rgba))
    return tuple(out)


def _add_geom(body: mujoco.MjsBody, spec: BodySpec, rgba: Sequence[float]) -> None:
    a, b = np.array(spec.segment[0]), np.array(spec.segment[1])
    gtype = mujoco.mjtGeom.mjGEOM_CAPSULE
    if spec.name in ("ft_housing", "tool"):
        gtype = mujoco.mjtGeom.mjGEOM_CYLINDER
    if np.linalg.norm(b - a) < 1e-6:
        gtype = mujoco.mjtGeom.mjGEOM_SPHERE
        b = a
    g = body.add_geom(
        name=f"{spec.name}_geom",
        type=gtype,
        size=[spec.radius, 0.0, 0.0],
        rgba=list(rgba),
        contype=ARM_CONTYPE,
        conaffinity=ARM_CONAFFINITY,
    )
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        g.pos = list(a)
    else:
        g.fromto = [*a, *b]


def mjcf_spec(
    payload: Payload | None = None,
    link_scale: Sequence[float] | None = None,
    prefix: str = "",
) -> mujoco.MjSpec:
    """The arm as a ``mujoco.MjSpec`` (base fixed at the world origin), ready to add a scene to.

    Bodies ``link0..link6``, ``ft_housing``, ``tool`` (+ ``payload`` if given); joints
    ``joint0..joint5`` (hinge about local z, armature and range from the description); motor
    actuators ``motor0..motor5`` (gear 1, unclamped: the simulator clips and counts); sites
    ``flange``, ``ft_sensor`` (in ``tool``, at the sensing plane), ``tcp``; sensors
    ``ft_force``/``ft_torque`` on ``ft_sensor`` (MuJoCo convention: parent-on-child, site
    frame, includes the tool's weight). ``link_scale`` scales mass and inertia of link1..6.
    """
    d = _DESC
    scale = _check_scale(link_scale)
    spec = mujoco.MjSpec()
    spec.modelname = "indy7"
    spec.compiler.degree = False
    spec.option.timestep = 0.001
    grey, blue = (0.75, 0.75, 0.78, 1.0), (0.25, 0.45, 0.85, 1.0)

    parent = spec.worldbody.add_body(name=f"{prefix}link0")
    _set_inertial(parent, d.links[0].mass, d.links[0].com, np.array(d.links[0].inertia))
    _add_geom(parent, d.links[0], grey)
    for k, joint in enumerate(d.joints):
        link = d.links[k + 1]
        R = rpy_to_matrix(joint.rpy)
        body = parent.add_body(name=f"{prefix}{link.name}", pos=list(joint.xyz))
        body.quat = list(quat_from_matrix_wxyz(R))
        mass, inertia = _scaled(link, float(scale[k]))
        _set_inertial(body, mass, link.com, inertia)
        _add_geom(body, link, blue if k % 2 else grey)
        body.add_joint(
            name=f"{prefix}{joint.name}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            armature=d.armature[k],
            range=list(d.position_limits[k]),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        parent = body
    link6 = parent
    link6.add_site(name=f"{prefix}flange", pos=list(d.flange_in_link6), size=[0.005, 0, 0])
    housing = link6.add_body(name=f"{prefix}ft_housing", pos=list(d.ft_in_link6))
    _set_inertial(housing, d.ft_housing.mass, d.ft_housing.com, np.array(d.ft_housing.inertia))
    _add_geom(housing, d.ft_housing, (0.2, 0.2, 0.2, 1.0))
    tool = housing.add_body(name=f"{prefix}tool", pos=[0.0, 0.0, 0.0])
    _set_inertial(tool, d.tool.mass, d.tool.com, np.array(d.tool.inertia))
    _add_geom(tool, d.tool, (0.9, 0.5, 0.1, 1.0))
    tool.add_site(name=f"{prefix}ft_sensor", pos=[0.0, 0.0, 0.0], size=[0.006, 0, 0])
    tool.add_site(name=f"{prefix}tcp", pos=list(d.tcp_in_tool), size=[0.008, 0, 0])
    if payload is not None:
        pl = tool.add_body(name=f"{prefix}payload", pos=[0.0, 0.0, 0.0])
        _set_inertial(pl, payload.mass, payload.com_tool, np.diag(payload.inertia_diag))
    spec.add_sensor(
        name=f"{prefix}ft_force",
        type=mujoco.mjtSensor.mjSENS_FORCE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=f"{prefix}ft_sensor",
    )
    spec.add_sensor(
        name=f"{prefix}ft_torque",
        type=mujoco.mjtSensor.mjSENS_TORQUE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=f"{prefix}ft_sensor",
    )
    for k, name in enumerate(JOINT_NAMES):
        act = spec.add_actuator(name=f"{prefix}motor{k}", target=f"{prefix}{name}")
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def mjcf_xml(payload: Payload | None = None, link_scale: Sequence[float] | None = None) -> str:
    """The arm alone as an MJCF string (see :func:`mjcf_spec`), for composing scenes."""
    spec = mjcf_spec(payload=payload, link_scale=link_scale)
    spec.compile()
    return str(spec.to_xml())


def _inertia(mass: float, com: Sequence[float], inertia: Array) -> pin.Inertia:
    return pin.Inertia(mass, np.array(com, dtype=float), np.array(inertia, dtype=float))


def pinocchio_model(
    payload_error: Payload | None = None, link_scale: Sequence[float] | None = None
) -> pin.Model:
    """The nominal Pinocchio model (frames ``flange``, ``ft_sensor``, ``tcp``, ``link0..6``).

    ``payload_error`` adds a payload at the tool the nominal model does (or does not) know;
    ``link_scale`` scales mass and inertia of link1..6 (a link-inertia error). Armature,
    position/velocity/effort limits are set from the description; gravity is -9.81 z.
    """
    d = _DESC
    scale = _check_scale(link_scale)
    model = pin.Model()
    model.name = "indy7"
    parent_joint = 0
    prev_frame = model.addFrame(pin.Frame("link0", 0, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    for k, joint in enumerate(d.joints):
        placement = pin.SE3(rpy_to_matrix(joint.rpy), np.array(joint.xyz, dtype=float))
        jid = model.addJoint(
            parent_joint,
            pin.JointModelRZ(),
            placement,
            joint.name,
            np.array([d.torque_limits[k]]),
            np.array([d.velocity_limits[k]]),
            np.array([d.position_limits[k][0]]),
            np.array([d.position_limits[k][1]]),
        )
        link = d.links[k + 1]
        mass, inertia = _scaled(link, float(scale[k]))
        model.appendBodyToJoint(jid, _inertia(mass, link.com, inertia), pin.SE3.Identity())
        jframe = model.addJointFrame(jid, prev_frame)
        prev_frame = model.addBodyFrame(link.name, jid, pin.SE3.Identity(), jframe)
        parent_joint = jid
    j6 = parent_joint
    flange = pin.SE3(np.eye(3), np.array(d.flange_in_link6, dtype=float))
    ft = pin.SE3(np.eye(3), np.array(d.ft_in_link6, dtype=float))
    tcp = ft * pin.SE3(np.eye(3), np.array(d.tcp_in_tool, dtype=float))
    for body in (d.ft_housing, d.tool):
        model.appendBodyToJoint(j6, _inertia(body.mass, body.com, np.array(body.inertia)), ft)
    if payload_error is not None:
        pl = _inertia(
            payload_error.mass, payload_error.com_tool, np.diag(payload_error.inertia_diag)
        )
        model.appendBodyToJoint(j6, pl, ft)
    for name, placement in (("flange", flange), ("ft_sensor", ft), ("tcp", tcp)):
        model.addFrame(pin.Frame(name, j6, prev_frame, placement, pin.FrameType.OP_FRAME))
    model.armature = np.array(d.armature, dtype=float)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    return model


@dataclass(frozen=True)
class FrameJacobian:
    """A frame's pose and LOCAL (body) Jacobian: rows (v, ω), columns joints."""

    T_base_frame: Array  # (4, 4)
    J_local: Array  # (6, 6)


class RobotModel:
    """Small convenience wrapper around a ``pin.Model`` (``.model``, ``.data`` stay public).

    Methods are not thread-safe (they share one ``pin.Data``).
    """

    def __init__(self, model: pin.Model | None = None) -> None:
        self.model: pin.Model = model if model is not None else pinocchio_model()
        self.data: pin.Data = self.model.createData()

    def frame_id(self, frame: str) -> int:
        """Index of ``frame``; errors list the valid frame names."""
        if not self.model.existFrame(frame):
            names = [f.name for f in self.model.frames]
            raise KeyError(f"frame {frame!r} not in model; available: {names}")
        return int(self.model.getFrameId(frame))

    def fk(self, q: Array, frame: str = "tcp") -> Array:
        """T_base_frame (4, 4) at joint positions ``q`` (6,)."""
        fid = self.frame_id(frame)
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return np.array(pin.updateFramePlacement(self.model, self.data, fid).homogeneous)

    def jacobian_local(self, q: Array, frame: str = "tcp") -> Array:
        """LOCAL (body) Jacobian (6, 6) of ``frame``, rows (v, ω) in the frame's own axes."""
        fid = self.frame_id(frame)
        qa = np.asarray(q, dtype=float)
        return np.array(
            pin.computeFrameJacobian(self.model, self.data, qa, fid, pin.ReferenceFrame.LOCAL)
        )

    def gravity(self, q: Array) -> Array:
        """Gravity torques g(q) (6,) [Nm]."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)))

    def mass_matrix(self, q: Array) -> Array:
        """Joint-space mass matrix M(q) (6, 6), armature included."""
        M = pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.array(np.triu(M) + np.triu(M, 1).T)

    def ik(
        self,
        T_base_target: Array,
        q0: Array,
        frame: str = "tcp",
        tol: float = 1e-10,
        max_iter: int = 200,
    ) -> Array:
        """Joint positions placing ``frame`` at ``T_base_target`` (damped Newton on log6).

        Raises ``ValueError`` (with the residual) if it does not converge or leaves the limits.
        """
        q = np.asarray(q0, dtype=float).copy()
        target = pin.SE3(np.asarray(T_base_target, dtype=float))
        err = np.full(6, np.inf)
        for _ in range(max_iter):
            err = pin.log6(pin.SE3(self.fk(q, frame)).inverse() * target).vector
            if np.linalg.norm(err) < tol:
                break
            J = self.jacobian_local(q, frame)
            q = q + np.linalg.solve(J.T @ J + 1e-9 * np.eye(6), J.T @ err)
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        if np.linalg.norm(err) >= tol or np.any(q < lo) or np.any(q > hi):
            raise ValueError(
                f"IK for {frame!r} failed: residual {np.linalg.norm(err):.3g}, q = {q.round(4)}"
            )
        return q
