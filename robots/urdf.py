"""The Indy7-class description (:mod:`robots.description`) written as a URDF.

The URDF carries what URDF can say: the kinematic tree, the inertias, the joint limits
(position, velocity, effort = the chosen torque limits) and the geometry. Armature (reflected
rotor inertia) has no URDF element; it travels in the robot's YAML sidecar
(``robots/data/indy7.yaml``, :mod:`robots.sidecar`).

Tree: ``link0`` -revolute ``joint0..joint5``- ``link1..link6``; then fixed joints
``flange_joint`` (link6 -> ``flange``), ``ft_housing_joint`` (link6 -> ``ft_housing``, the
housing's inertia, at the sensing plane), ``ft_sensor_joint`` (ft_housing -> ``ft_sensor``,
identity), ``tool_joint`` (ft_sensor -> ``tool``, identity, the tool's inertia) and
``tcp_joint`` (tool -> ``tcp``). Pinocchio's URDF reader gives a frame per link, so the frames
``flange``, ``ft_sensor`` and ``tcp`` have the names of :func:`robots.indy7.pinocchio_model`.

Geometry: URDF has no capsule, so each link's capsule is written as a cylinder between its two
end points plus a sphere at each end (same visual and collision); the housing and the tool are
cylinders. Geometry does not enter FK or dynamics. Floats are written with :func:`repr`
(shortest text that reads back as the same double).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING
from xml.etree import ElementTree as ET

import numpy as np
from numpy.typing import NDArray

from robots.description import ArmDescription, BodySpec, load_description

if TYPE_CHECKING:
    import mujoco
    import pinocchio as pin

Array = NDArray[np.float64]

ROBOT_NAME = "indy7"
FIXED_FRAMES = ("flange", "ft_housing", "ft_sensor", "tool", "tcp")
"""Links the URDF adds after link6 with fixed joints (joint name: link name + ``_joint``)."""


def _f(x: float) -> str:
    return repr(float(x))


def _vec(v: Sequence[float]) -> str:
    return " ".join(_f(x) for x in v)


def _rpy_z_to(d: Array) -> tuple[float, float, float]:
    """Roll-pitch-yaw of a rotation taking +z to the unit vector ``d`` (R = Rz(y) Ry(p))."""
    yaw = float(np.arctan2(d[1], d[0]))
    pitch = float(np.arctan2(np.hypot(d[0], d[1]), d[2]))
    return (0.0, pitch, yaw)


def _origin(parent: ET.Element, xyz: Sequence[float], rpy: Sequence[float]) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(xyz), rpy=_vec(rpy))


def _inertial(link: ET.Element, mass: float, com: Sequence[float], inertia: Array) -> None:
    el = ET.SubElement(link, "inertial")
    _origin(el, com, (0.0, 0.0, 0.0))
    ET.SubElement(el, "mass", value=_f(mass))
    ET.SubElement(
        el, "inertia",
        ixx=_f(inertia[0, 0]), ixy=_f(inertia[0, 1]), ixz=_f(inertia[0, 2]),
        iyy=_f(inertia[1, 1]), iyz=_f(inertia[1, 2]), izz=_f(inertia[2, 2]),
    )


def _primitive(link: ET.Element, tag: str, name: str, xyz: Sequence[float],
               rpy: Sequence[float], shape: str, radius: float, length: float = 0.0) -> None:
    el = ET.SubElement(link, tag, name=name)
    _origin(el, xyz, rpy)
    geom = ET.SubElement(el, "geometry")
    if shape == "sphere":
        ET.SubElement(geom, "sphere", radius=_f(radius))
    else:
        ET.SubElement(geom, "cylinder", radius=_f(radius), length=_f(length))


def _geometry(link: ET.Element, body: BodySpec, capsule: bool) -> None:
    """The body's primitive as URDF visuals + collisions: a cylinder (and end spheres)."""
    a, b = np.array(body.segment[0], dtype=float), np.array(body.segment[1], dtype=float)
    length = float(np.linalg.norm(b - a))
    parts: list[tuple[str, tuple[float, ...], tuple[float, float, float], str, float]] = []
    if length < 1e-6:
        parts.append(("sphere", tuple(a), (0.0, 0.0, 0.0), "sphere", 0.0))
    else:
        rpy = _rpy_z_to((b - a) / length)
        parts.append(("cylinder", tuple((a + b) / 2), rpy, "cylinder", length))
        if capsule:
            parts.append(("end0", tuple(a), (0.0, 0.0, 0.0), "sphere", 0.0))
            parts.append(("end1", tuple(b), (0.0, 0.0, 0.0), "sphere", 0.0))
    for tag in ("visual", "collision"):
        for part, xyz, rpy, shape, ln in parts:
            _primitive(link, tag, f"{body.name}_{part}", xyz, rpy, shape, body.radius, ln)


def _link(robot: ET.Element, name: str) -> ET.Element:
    return ET.SubElement(robot, "link", name=name)


def _fixed(robot: ET.Element, child: str, parent: str, xyz: Sequence[float]) -> None:
    j = ET.SubElement(robot, "joint", name=f"{child}_joint", type="fixed")
    _origin(j, xyz, (0.0, 0.0, 0.0))
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)


def urdf_element(desc: ArmDescription | None = None) -> ET.Element:
    """The description as a URDF ``<robot>`` element (see the module docstring)."""
    d = load_description() if desc is None else desc
    robot = ET.Element("robot", name=ROBOT_NAME)
    for k, body in enumerate(d.links):
        link = _link(robot, body.name)
        _inertial(link, body.mass, body.com, np.array(body.inertia, dtype=float))
        _geometry(link, body, capsule=True)
        if k == 0:
            continue
        joint = d.joints[k - 1]
        j = ET.SubElement(robot, "joint", name=joint.name, type="revolute")
        _origin(j, joint.xyz, joint.rpy)
        ET.SubElement(j, "parent", link=joint.parent)
        ET.SubElement(j, "child", link=joint.child)
        ET.SubElement(j, "axis", xyz="0 0 1")
        lo, hi = d.position_limits[k - 1]
        ET.SubElement(j, "limit", lower=_f(lo), upper=_f(hi),
                      effort=_f(d.torque_limits[k - 1]), velocity=_f(d.velocity_limits[k - 1]))
    _link(robot, "flange")
    _fixed(robot, "flange", "link6", d.flange_in_link6)
    housing = _link(robot, "ft_housing")
    _inertial(housing, d.ft_housing.mass, d.ft_housing.com,
              np.array(d.ft_housing.inertia, dtype=float))
    _geometry(housing, d.ft_housing, capsule=False)
    _fixed(robot, "ft_housing", "link6", d.ft_in_link6)
    _link(robot, "ft_sensor")
    _fixed(robot, "ft_sensor", "ft_housing", (0.0, 0.0, 0.0))
    tool = _link(robot, "tool")
    _inertial(tool, d.tool.mass, d.tool.com, np.array(d.tool.inertia, dtype=float))
    _geometry(tool, d.tool, capsule=False)
    _fixed(robot, "tool", "ft_sensor", (0.0, 0.0, 0.0))
    _link(robot, "tcp")
    _fixed(robot, "tcp", "tool", d.tcp_in_tool)
    return robot


def indy7_urdf() -> str:
    """The Indy7-class arm as URDF text (UTF-8, with an XML declaration)."""
    root = urdf_element()
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + body + "\n"


MUJOCO_COMPILER = {"fusestatic": "false", "discardvisual": "true", "strippath": "false",
                   "balanceinertia": "false", "autolimits": "true"}
"""MuJoCo's URDF options: keep every fixed-joint link as a body (the frames stay bodies of
their own names) and collide with the URDF's collision geometry only."""


def with_mujoco_compiler(urdf_text: str, meshdir: str | None = None) -> str:
    """``urdf_text`` with a ``<mujoco><compiler .../></mujoco>`` element (replacing one that is
    there): :data:`MUJOCO_COMPILER`, and ``meshdir`` if given."""
    root = ET.fromstring(urdf_text)
    for old in root.findall("mujoco"):
        root.remove(old)
    ext = ET.Element("mujoco")
    attrs = dict(MUJOCO_COMPILER)
    if meshdir is not None:
        attrs["meshdir"] = meshdir
    ET.SubElement(ext, "compiler", attrs)
    root.insert(0, ext)
    return ET.tostring(root, encoding="unicode")


def mujoco_spec_from_urdf(urdf_text: str, armature: Sequence[float] | None = None,
                          meshdir: str | None = None) -> mujoco.MjSpec:
    """MuJoCo's own URDF import of ``urdf_text`` as an ``MjSpec`` (base welded to the world).

    Every link is a body of the same name; joints keep their names. ``armature`` (one value
    per actuated joint, in the URDF's order), which URDF cannot carry, is set on the joints.
    """
    import mujoco

    spec = mujoco.MjSpec.from_string(with_mujoco_compiler(urdf_text, meshdir))
    if armature is not None:
        joints = [j for j in spec.joints if j.type != mujoco.mjtJoint.mjJNT_FREE]
        if len(joints) != len(armature):
            raise ValueError(f"{len(armature)} armature values for {len(joints)} joints")
        for joint, a in zip(joints, armature, strict=True):
            joint.armature = float(a)
    return spec


def pinocchio_model_from_urdf(urdf_text: str, armature: Sequence[float] | None = None,
                              gravity: Sequence[float] = (0.0, 0.0, -9.81)) -> pin.Model:
    """Pinocchio's URDF reader on ``urdf_text`` (fixed base), with ``armature`` set."""
    import pinocchio as pin

    model = pin.buildModelFromXML(urdf_text)
    if armature is not None:
        a = np.asarray(armature, dtype=float)
        if a.shape != (model.nv,):
            raise ValueError(f"{a.shape[0]} armature values for {model.nv} joints")
        model.armature = a
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    return model
