"""One Python description of an Indy7-class arm: the source of the MJCF and the Pinocchio model.

Kinematics, masses and inertias come from ``robots/data/indy7.json`` (the public
figures of the Indy7 data sheet). What the source does not give is chosen here, once:

- **Centres of mass.** The source gives none. Each link's geometry is a capsule from the link
  frame's origin to the next joint's origin (link6: to the flange), and its COM is placed at the
  **middle of that segment**. The F/T sensor housing and the tool are cylinders whose COM is at
  the middle of their geometry too.
- **Wrist stack.** The json's ``tcp`` entry (link6, +0.06 m on z) is taken as the *flange*.
  Flange -> F/T sensor housing (35 mm, 0.30 kg) -> sensing plane = origin of the frame
  ``ft_sensor`` -> tool body (0.60 kg, 140 mm long) -> ``tcp`` 130 mm beyond the sensing plane.
  Frames ``flange``, ``ft_sensor`` and ``tcp`` all have z along the tool axis.
- **Armature** (reflected rotor inertia, kg m^2) is part of the description and of both models.
- **Torque limits**: see :data:`TORQUE_LIMITS_NM` and ``docs`` in ``robots/indy7.py``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

N_JOINTS = 6
JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(N_JOINTS))
LINK_NAMES: tuple[str, ...] = tuple(f"link{i}" for i in range(N_JOINTS + 1))

FLANGE_OFFSET_LINK6 = (0.0, 0.0, 0.06)  # [m] json "tcp" entry, used as the flange
FT_HOUSING_LENGTH = 0.035  # [m] flange -> sensing plane
FT_HOUSING_RADIUS = 0.040  # [m]
FT_HOUSING_MASS = 0.30  # [kg]
TOOL_LENGTH = 0.14  # [m] sensing plane -> fingertips
TOOL_RADIUS = 0.035  # [m]
TOOL_MASS = 0.60  # [kg]
TCP_OFFSET_TOOL = (0.0, 0.0, 0.13)  # [m] tcp in the tool / ft_sensor frame
LINK_RADII = (0.07, 0.065, 0.06, 0.05, 0.045, 0.045, 0.04)  # [m] capsule radius per link

# Reflected rotor inertia per joint [kg m^2] (harmonic-drive arm of this size: order 0.1-1).
ARMATURE = (0.40, 0.40, 0.20, 0.08, 0.08, 0.08)

# Chosen torque limits [Nm]; derivation in robots/indy7.py (gravity over the workspace).
TORQUE_LIMITS_NM = (250.0, 250.0, 120.0, 40.0, 40.0, 40.0)
VELOCITY_LIMIT_RAD_S = 3.0


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint about its local z axis; ``xyz``/``rpy`` place it in the parent link."""

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]  # [m]
    rpy: tuple[float, float, float]  # [rad] URDF fixed-axis roll-pitch-yaw


@dataclass(frozen=True)
class BodySpec:
    """Rigid-body inertia of a link, tool or sensor, in that body's frame.

    ``inertia`` is about the COM, expressed in the body frame [kg m^2]; ``com`` in [m].
    ``segment`` is the capsule/cylinder axis (from, to) [m] of its primitive geometry.
    """

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    segment: tuple[tuple[float, float, float], tuple[float, float, float]]
    radius: float


@dataclass(frozen=True)
class Payload:
    """A point-ish mass rigidly attached to the tool (plant payload, or a model error).

    ``com_tool``: its COM in the ``ft_sensor``/tool frame [m]; ``inertia_diag`` about its COM.
    """

    mass: float
    com_tool: tuple[float, float, float] = TCP_OFFSET_TOOL
    inertia_diag: tuple[float, float, float] = (1e-4, 1e-4, 1e-4)


@dataclass(frozen=True)
class ArmDescription:
    """Everything both simulators need: joints, link/tool bodies, limits, armature."""

    joints: tuple[JointSpec, ...]
    links: tuple[BodySpec, ...]  # link0 .. link6
    ft_housing: BodySpec  # in the frame 'ft_sensor' (origin = sensing plane)
    tool: BodySpec  # in the frame 'ft_sensor'
    flange_in_link6: tuple[float, float, float]
    ft_in_link6: tuple[float, float, float]
    tcp_in_tool: tuple[float, float, float]
    position_limits: tuple[tuple[float, float], ...]  # [rad]
    velocity_limits: tuple[float, ...]  # [rad/s]
    torque_limits: tuple[float, ...]  # [Nm]
    armature: tuple[float, ...]  # [kg m^2]


def rpy_to_matrix(rpy: tuple[float, float, float] | Array) -> Array:
    """URDF fixed-axis roll-pitch-yaw -> rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _cylinder_inertia(
    mass: float, radius: float, length: float
) -> tuple[tuple[float, float, float], ...]:
    """Solid cylinder along z about its COM [kg m^2]."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    izz = mass * radius**2 / 2.0
    return ((ixx, 0.0, 0.0), (0.0, ixx, 0.0), (0.0, 0.0, izz))


def _inertia_from_json(i: dict[str, float]) -> tuple[tuple[float, float, float], ...]:
    return (
        (i["ixx"], i["ixy"], i["ixz"]),
        (i["ixy"], i["iyy"], i["iyz"]),
        (i["ixz"], i["iyz"], i["izz"]),
    )


@cache
def load_description() -> ArmDescription:
    """Read ``robots/data/indy7.json`` and complete it with the choices of this module."""
    text = resources.files("robots").joinpath("data/indy7.json").read_text()
    raw = json.loads(text)
    joints = tuple(
        JointSpec(
            name=name,
            parent=raw["joints"][name]["parent"],
            child=raw["joints"][name]["child"],
            xyz=tuple(raw["joints"][name]["xyz"]),
            rpy=tuple(raw["joints"][name]["rpy"]),
        )
        for name in JOINT_NAMES
    )
    # segment end of link i = origin of joint i (child link i+1) expressed in link i.
    ends: list[tuple[float, float, float]] = [j.xyz for j in joints] + [FLANGE_OFFSET_LINK6]
    links = []
    for k, lname in enumerate(LINK_NAMES):
        end = ends[k]
        links.append(
            BodySpec(
                name=lname,
                mass=float(raw["links"][lname]["mass"]),
                com=(end[0] / 2, end[1] / 2, end[2] / 2),  # middle of the link's geometry
                inertia=_inertia_from_json(raw["links"][lname]["inertia"]),
                segment=((0.0, 0.0, 0.0), end),
                radius=LINK_RADII[k],
            )
        )
    housing = BodySpec(
        name="ft_housing",
        mass=FT_HOUSING_MASS,
        com=(0.0, 0.0, -FT_HOUSING_LENGTH / 2),
        inertia=_cylinder_inertia(FT_HOUSING_MASS, FT_HOUSING_RADIUS, FT_HOUSING_LENGTH),
        segment=((0.0, 0.0, -FT_HOUSING_LENGTH), (0.0, 0.0, 0.0)),
        radius=FT_HOUSING_RADIUS,
    )
    tool = BodySpec(
        name="tool",
        mass=TOOL_MASS,
        com=(0.0, 0.0, TOOL_LENGTH / 2),
        inertia=_cylinder_inertia(TOOL_MASS, TOOL_RADIUS, TOOL_LENGTH),
        segment=((0.0, 0.0, 0.0), (0.0, 0.0, TOOL_LENGTH)),
        radius=TOOL_RADIUS,
    )
    fl = FLANGE_OFFSET_LINK6
    lim = [tuple(np.deg2rad(v)) for v in raw["position_limits_deg"]]
    return ArmDescription(
        joints=joints,
        links=tuple(links),
        ft_housing=housing,
        tool=tool,
        flange_in_link6=fl,
        ft_in_link6=(fl[0], fl[1], fl[2] + FT_HOUSING_LENGTH),
        tcp_in_tool=TCP_OFFSET_TOOL,
        position_limits=tuple((float(a), float(b)) for a, b in lim),
        velocity_limits=tuple(float(v) for v in raw["velocity_limits_rad_s"]),
        torque_limits=TORQUE_LIMITS_NM,
        armature=ARMATURE,
    )
