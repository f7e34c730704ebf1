"""A robot's YAML sidecar: what its URDF lacks, each value with the rule that derived it.

A URDF names links, joints, inertias and limits. The stack needs more: the frames it works in
(``flange``, ``ft_sensor``: the F/T sensing plane, ``tcp``), bodies a bare arm lacks (an F/T
sensor housing, a tool), the F/T offset, the torque limits the controller clips to, the bound
c of the energy flow, the NRIC bandwidth and nominal joint inertia, armature (URDF has no
element for it), the home configuration and where fixtures are placed.

Every value is a mapping ``{value: ..., rule: "..."}``: the rule says how the value was
derived, and it is written before any run with that robot (a value chosen after seeing runs
is tuning). :func:`parse_sidecar` refuses a value without a rule. The file's layout is in
``docs/robots.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

VALUES = ("ft_offset", "torque_limits", "bound_c", "nric_bandwidth", "nominal_inertia",
          "armature", "home_q", "fixture_side")
"""The ruled values every sidecar carries."""
PER_JOINT = ("torque_limits", "bound_c", "nominal_inertia", "armature", "home_q")
FRAMES = ("flange", "ft_sensor", "tcp")
"""The frames every robot must have (from a URDF link, or placed by the sidecar)."""
URDF_SOURCES = ("generated", "example-robot-data")


class SidecarError(ValueError):
    """A sidecar that is not well formed; the message names the file and the key."""


@dataclass(frozen=True)
class Ruled:
    """A value and the rule that derived it."""

    value: Any
    rule: str


@dataclass(frozen=True)
class FrameSpec:
    """A frame: an existing URDF link (``link``), or placed in ``parent`` (a URDF link or an
    earlier frame) at ``xyz`` [m], ``rpy`` [rad] (URDF fixed-axis roll-pitch-yaw)."""

    name: str
    rule: str
    link: str | None = None
    parent: str | None = None
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CylinderBody:
    """A solid cylinder rigidly attached to frame ``frame``: axis along the frame's z from
    ``start`` [m] over ``length`` [m]; COM at its middle; uniform density."""

    name: str
    frame: str
    mass: float  # [kg]
    radius: float  # [m]
    length: float  # [m]
    start: tuple[float, float, float]
    rule: str

    @property
    def com(self) -> tuple[float, float, float]:
        s = self.start
        return (s[0], s[1], s[2] + self.length / 2.0)

    @property
    def inertia(self) -> tuple[tuple[float, float, float], ...]:
        """About the COM, frame axes [kg m^2] (the solid-cylinder formula)."""
        ixx = self.mass * (3 * self.radius**2 + self.length**2) / 12.0
        izz = self.mass * self.radius**2 / 2.0
        return ((ixx, 0.0, 0.0), (0.0, ixx, 0.0), (0.0, 0.0, izz))


@dataclass(frozen=True)
class Sidecar:
    """A parsed sidecar (see the module docstring)."""

    name: str
    summary: str
    urdf_source: str  # "generated" or "example-robot-data"
    urdf_path: str  # for example-robot-data: the path inside its robots folder
    urdf_rule: str
    joints: tuple[str, ...]  # actuated joints, in order
    locked: Mapping[str, float]  # other movable URDF joints, held at these positions
    locked_rule: str
    frames: tuple[FrameSpec, ...]
    bodies: tuple[CylinderBody, ...]
    values: Mapping[str, Ruled]
    indy7_roles: tuple[int, ...] = ()
    """The indy7 joint (0..5) whose role each joint has (``bound_c.indy7_roles``): what the
    rules carried over from indy7 by role use (c, the driver's safe-hold damping)."""

    def value(self, key: str) -> Any:
        return self.values[key].value

    def rule(self, key: str) -> str:
        return self.values[key].rule

    @property
    def n_joints(self) -> int:
        return len(self.joints)


def _need(raw: Any, key: str, where: str) -> Any:
    if not isinstance(raw, Mapping):
        raise SidecarError(f"{where}: expected a mapping with {key!r}, got {raw!r}")
    if key not in raw:
        raise SidecarError(f"{where}: missing {key!r}")
    return raw[key]


def _float(raw: Any, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise SidecarError(f"{where}: expected a number, got {raw!r}")
    if not math.isfinite(raw):
        raise SidecarError(f"{where}: expected a finite number, got {raw!r}")
    return float(raw)


def _name(raw: Any, where: str) -> str:
    if not isinstance(raw, str) or not raw:
        raise SidecarError(f"{where}: expected a name, got {raw!r}")
    return raw


def _rule(raw: Any, where: str) -> str:
    if not isinstance(raw, Mapping):
        raise SidecarError(f"{where}: expected a mapping with a 'rule', got {raw!r}")
    rule = raw.get("rule")
    if not isinstance(rule, str) or not rule.strip():
        raise SidecarError(f"{where}: every value needs a non-empty 'rule' (how it was derived)")
    return " ".join(rule.split())


def _floats(raw: Any, n: int | None, where: str) -> tuple[float, ...]:
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise SidecarError(f"{where}: expected a list of numbers, got {raw!r}")
    out = tuple(_float(v, where) for v in raw)
    if n is not None and len(out) != n:
        raise SidecarError(f"{where}: expected {n} numbers, got {len(out)}")
    return out


def _vec3(raw: Any, where: str) -> tuple[float, float, float]:
    a, b, c = _floats(raw, 3, where)
    return (a, b, c)


def _frame(name: str, raw: Any, where: str) -> FrameSpec:
    rule = _rule(raw, where)
    if "link" in raw:
        if "parent" in raw:
            raise SidecarError(f"{where}: give either 'link' or 'parent', not both")
        return FrameSpec(name, rule, link=_name(raw["link"], f"{where}.link"))
    return FrameSpec(name, rule, parent=_name(_need(raw, "parent", where), f"{where}.parent"),
                     xyz=_vec3(raw.get("xyz", (0, 0, 0)), f"{where}.xyz"),
                     rpy=_vec3(raw.get("rpy", (0, 0, 0)), f"{where}.rpy"))


def _body(raw: Any, where: str) -> CylinderBody:
    rule = _rule(raw, where)
    cyl = _need(raw, "solid_cylinder", where)
    w = f"{where}.solid_cylinder"
    body = CylinderBody(
        name=_name(_need(raw, "name", where), f"{where}.name"),
        frame=_name(_need(raw, "frame", where), f"{where}.frame"),
        mass=_float(_need(cyl, "mass", w), f"{w}.mass"),
        radius=_float(_need(cyl, "radius", w), f"{w}.radius"),
        length=_float(_need(cyl, "length", w), f"{w}.length"),
        start=_vec3(_need(cyl, "start", w), f"{w}.start"), rule=rule)
    if body.mass <= 0 or body.radius <= 0 or body.length <= 0:
        raise SidecarError(f"{w}: mass, radius and length must be positive")
    return body


def parse_sidecar(text: str, where: str = "<sidecar>") -> Sidecar:
    """Parse and check a sidecar's YAML text; ``where`` names it in errors."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SidecarError(f"{where}: not YAML: {e}") from e
    if not isinstance(raw, Mapping):
        raise SidecarError(f"{where}: expected a mapping at the top")
    urdf = _need(raw, "urdf", where)
    urdf_rule = _rule(urdf, f"{where}: urdf")
    source = _need(urdf, "source", f"{where}: urdf")
    if source not in URDF_SOURCES:
        raise SidecarError(f"{where}: urdf.source must be one of {URDF_SOURCES}, got {source!r}")
    path = urdf.get("path", "")
    if not isinstance(path, str) or (source == "example-robot-data" and not path):
        raise SidecarError(f"{where}: urdf.path (a path) is needed for source {source!r}")
    joints_raw = _need(raw, "joints", where)
    if not isinstance(joints_raw, list):
        raise SidecarError(f"{where}: joints must be a list of joint names, got {joints_raw!r}")
    joints = tuple(_name(j, f"{where}: joints") for j in joints_raw)
    if not joints or len(set(joints)) != len(joints):
        raise SidecarError(f"{where}: joints must be distinct joint names, got {joints}")
    n = len(joints)
    locked_raw = raw.get("locked_joints") or {}
    locked: dict[str, float] = {}
    locked_rule = ""
    if locked_raw:
        locked_rule = _rule(locked_raw, f"{where}: locked_joints")
        value = _need(locked_raw, "value", f"{where}: locked_joints")
        if not isinstance(value, Mapping):
            raise SidecarError(f"{where}: locked_joints.value must map joints to positions")
        for k, v in value.items():
            locked[_name(k, f"{where}: locked_joints")] = _float(v, f"{where}: locked_joints.{k}")
    frames_raw = _need(raw, "frames", where)
    if not isinstance(frames_raw, Mapping):
        raise SidecarError(f"{where}: frames must map frame names to frames")
    frames = tuple(_frame(_name(k, f"{where}: frames"), v, f"{where}: frames.{k}")
                   for k, v in frames_raw.items())
    missing = [f for f in FRAMES if f not in {fr.name for fr in frames}]
    if missing:
        raise SidecarError(f"{where}: frames {missing} are missing (every robot needs {FRAMES})")
    bodies_raw = raw.get("bodies") or []
    if not isinstance(bodies_raw, list):
        raise SidecarError(f"{where}: bodies must be a list")
    bodies = tuple(_body(b, f"{where}: bodies[{i}]") for i, b in enumerate(bodies_raw))
    values: dict[str, Ruled] = {}
    for key in VALUES:
        entry = _need(raw, key, where)
        w = f"{where}: {key}"
        rule = _rule(entry, w)
        v = _need(entry, "value", w)
        if key in PER_JOINT:
            values[key] = Ruled(_floats(v, n, w), rule)
        elif key in ("ft_offset", "fixture_side"):
            values[key] = Ruled(_vec3(v, w), rule)
        else:
            values[key] = Ruled(_float(v, w), rule)
    for key in ("torque_limits", "nric_bandwidth", "nominal_inertia"):
        vals = values[key].value
        if any(x <= 0 for x in (vals if isinstance(vals, tuple) else (vals,))):
            raise SidecarError(f"{where}: {key} must be positive")
    for key in ("bound_c", "armature"):
        if any(x < 0 for x in values[key].value):
            raise SidecarError(f"{where}: {key} must not be negative")
    roles = _roles(raw["bound_c"].get("indy7_roles"), n, f"{where}: bound_c.indy7_roles")
    return Sidecar(
        name=_name(_need(raw, "name", where), f"{where}: name"),
        summary=str(raw.get("summary", "")),
        urdf_source=source, urdf_path=path, urdf_rule=urdf_rule, joints=joints, locked=locked,
        locked_rule=locked_rule, frames=frames, bodies=bodies, values=values,
        indy7_roles=roles)


INDY7_JOINTS = 6


def _roles(raw: Any, n: int, where: str) -> tuple[int, ...]:
    """Optional: n indices of indy7 joints (0..5), one per joint."""
    if raw is None:
        return ()
    if not isinstance(raw, list) or len(raw) != n or any(
            isinstance(r, bool) or not isinstance(r, int) or not 0 <= r < INDY7_JOINTS
            for r in raw):
        raise SidecarError(f"{where}: expected {n} indy7 joint indices 0..{INDY7_JOINTS - 1}, "
                           f"got {raw!r}")
    return tuple(raw)


def load_sidecar(path: Path) -> Sidecar:
    """Read and parse the sidecar at ``path``."""
    return parse_sidecar(Path(path).read_text(), where=str(path))
