"""Named scenes: the eight constraints of the paper's Table I and the free-motion door.

All fixtures are placed so that the arm at :data:`robots.indy7.HOME_Q` holds the handle:
the handle's grasp frame is the TCP pose at the scene's start configuration (TCP at
(0.50, 0, 0.30) m, tool pointing down). Rotational axes pass at distance r to the robot's
left (+y) of the handle.

**Pitch unit.** The paper prints h = 3 and 15 "cm" without saying per radian or per
revolution. We read them as the **lead per revolution** (3 cm/rev and 15 cm/rev, i.e.
h = 0.03/2pi = 4.77 mm/rad and 0.15/2pi = 23.9 mm/rad): a 7.7 cm valve advancing 0.94 m per
turn (the per-radian reading) is a slide, not a screw. ``pitch_convention="per_rad"`` builds
the other reading; every scene's description states which one it uses. The project's h is
always in m/rad.

**Demonstration range** (``Scene.demo_range``): a fixture-coordinate interval the arm follows
from HOME_Q with IK converging and cond(J_tcp) < 100 (``tests/simulator/test_scenes.py``).
Measured reach from HOME_Q: prismatic -0.21..+0.30 m; door r = 25/30/35 cm:
-96/-84/-78 deg (opening toward the robot) .. +54/+42/+36 deg; valves -210..+126 deg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from robots import indy7
from robots.mujoco_conventions import quat_from_matrix_wxyz, quat_wxyz_to_xyzw
from services.simulator.fixtures import FixtureKind, FixtureSpec

Vec6 = tuple[float, float, float, float, float, float]


class PitchConvention(StrEnum):
    LEAD_PER_REV = "lead_per_rev"  # paper's h is the advance per revolution [m/rev]
    PER_RAD = "per_rad"  # paper's h is already in m/rad


DEFAULT_PITCH_CONVENTION = PitchConvention.LEAD_PER_REV
LEFT = np.array([0.0, 1.0, 0.0])  # where rotational axes sit relative to the handle
DEMO_RANGES: dict[FixtureKind, tuple[float, float]] = {
    FixtureKind.PRISMATIC: (0.0, 0.20),  # [m] pull the drawer 20 cm toward the robot
    FixtureKind.REVOLUTE: (-1.05, 0.0),  # [rad] open the door 60 deg toward the robot
    FixtureKind.HELICAL: (-math.pi, 0.0),  # [rad] half a turn
}


def _home() -> Vec6:
    h = [float(v) for v in indy7.HOME_Q]
    return (h[0], h[1], h[2], h[3], h[4], h[5])


@dataclass(frozen=True)
class Scene:
    """A fixture, whether the tool starts welded to its handle, and the start configuration."""

    name: str
    fixture: FixtureSpec
    attached: bool
    start_q: Vec6
    description: str
    table1_id: int | None = None
    demo_range: tuple[float, float] = (0.0, 0.0)  # fixture coordinate [m or rad], see below


@dataclass(frozen=True)
class Table1Row:
    """Ground truth of one Table I constraint as printed (lengths in m, pitch as printed)."""

    id: int
    kind: FixtureKind
    axis: tuple[float, float, float]
    radius: float = 0.0  # [m]
    pitch_printed: float = 0.0  # [m] per radian or per revolution, see module docstring


TABLE1: tuple[Table1Row, ...] = (
    Table1Row(1, FixtureKind.PRISMATIC, (-1.0, 0.0, 0.0)),
    Table1Row(2, FixtureKind.REVOLUTE, (0.0, 0.0, 1.0), 0.25),
    Table1Row(3, FixtureKind.REVOLUTE, (0.0, 0.0, 1.0), 0.30),
    Table1Row(4, FixtureKind.REVOLUTE, (0.0, 0.0, 1.0), 0.35),
    Table1Row(5, FixtureKind.HELICAL, (0.0, 0.0, -1.0), 0.077, 0.03),
    Table1Row(6, FixtureKind.HELICAL, (0.0, 0.0, -1.0), 0.077, 0.15),
    Table1Row(7, FixtureKind.HELICAL, (0.0, 0.0, -1.0), 0.105, 0.03),
    Table1Row(8, FixtureKind.HELICAL, (0.0, 0.0, -1.0), 0.105, 0.15),
)


def pitch_m_per_rad(printed: float, convention: PitchConvention) -> float:
    """The paper's printed pitch [m] -> h [m/rad] under ``convention``."""
    if convention is PitchConvention.LEAD_PER_REV:
        return printed / (2.0 * math.pi)
    return printed


def _row_name(row: Table1Row) -> str:
    if row.kind is FixtureKind.PRISMATIC:
        return "prismatic"
    if row.kind is FixtureKind.REVOLUTE:
        return f"revolute_r{round(row.radius * 100)}"
    return f"helical_r{row.radius * 100:g}_h{row.pitch_printed * 100:g}".replace(".", "p")


def handle_pose_at(q: Vec6 | np.ndarray) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """TCP pose at ``q`` (nominal kinematics = plant kinematics) as (p, quat xyzw)."""
    T = indy7.RobotModel().fk(np.asarray(q, dtype=float))
    q_xyzw = quat_wxyz_to_xyzw(quat_from_matrix_wxyz(T[:3, :3]))
    p = T[:3, 3]
    return (float(p[0]), float(p[1]), float(p[2])), tuple(float(c) for c in q_xyzw)


def _fixture(
    kind: FixtureKind, axis: tuple[float, float, float], radius: float, pitch: float, q0: Vec6
) -> FixtureSpec:
    p, quat = handle_pose_at(q0)
    point = tuple(float(c) for c in np.asarray(p) + radius * LEFT)
    if kind is FixtureKind.PRISMATIC:
        rng: tuple[float, float] = (-0.10, 0.30)
    elif kind is FixtureKind.REVOLUTE:
        rng = (-1.75, 1.75)
    else:
        rng = (-3.0 * math.pi, 3.0 * math.pi)
    return FixtureSpec(
        kind=kind,
        axis=axis,
        point=(point[0], point[1], point[2]),
        handle_pose=(p, (quat[0], quat[1], quat[2], quat[3])),
        pitch=pitch,
        coord_range=rng,
    )


def table1_scene(
    row_id: int,
    pitch_convention: PitchConvention = DEFAULT_PITCH_CONVENTION,
    start_q: Vec6 | None = None,
) -> Scene:
    """Table I constraint ``row_id`` (1..8), the tool welded to the handle (attached)."""
    rows = {r.id: r for r in TABLE1}
    if row_id not in rows:
        raise KeyError(f"Table I has rows {sorted(rows)}, not {row_id}")
    row = rows[row_id]
    q0: Vec6 = start_q if start_q is not None else _home()
    h = pitch_m_per_rad(row.pitch_printed, pitch_convention) if row.pitch_printed else 0.0
    fx = _fixture(row.kind, row.axis, row.radius, h, q0)
    text = f"Table I #{row.id}: {row.kind} about {row.axis} (base frame)"
    if row.kind is not FixtureKind.PRISMATIC:
        text += f", r = {row.radius * 100:g} cm"
    if row.kind is FixtureKind.HELICAL:
        text += (
            f", printed h = {row.pitch_printed * 100:g} cm read as '{pitch_convention}'"
            f" -> h = {h * 1000:.3f} mm/rad (lead {2 * math.pi * h * 100:.2f} cm/rev)"
        )
    text += "; attached (tool welded to the handle at the start pose)."
    return Scene(_row_name(row), fx, True, q0, text, row.id, DEMO_RANGES[row.kind])


def door_free_scene(radius: float = 0.30, start_q: Vec6 | None = None) -> Scene:
    """The free-motion test's door: revolute about +z, r = 30 cm, robot detached."""
    q0: Vec6 = start_q if start_q is not None else _home()
    fx = _fixture(FixtureKind.REVOLUTE, (0.0, 0.0, 1.0), radius, 0.0, q0)
    text = (
        f"free-motion door: revolute about +z, r = {radius * 100:g} cm; detached (the arm "
        "moves freely, the door only defines the constraint path)."
    )
    return Scene("door_free", fx, False, q0, text, None, DEMO_RANGES[FixtureKind.REVOLUTE])


def scene_names() -> tuple[str, ...]:
    """All named scenes, Table I order first."""
    return (*(_row_name(r) for r in TABLE1), "door_free")


def get_scene(name: str, pitch_convention: PitchConvention = DEFAULT_PITCH_CONVENTION) -> Scene:
    """A named scene; the error lists the valid names."""
    if name == "door_free":
        return door_free_scene()
    for row in TABLE1:
        if _row_name(row) == name:
            return table1_scene(row.id, pitch_convention)
    raise KeyError(f"unknown scene {name!r}; available: {list(scene_names())}")


def with_fixture(scene: Scene, **changes: object) -> Scene:
    """The scene with fixture fields replaced (e.g. damping, frictionloss, eq_solref)."""
    return replace(scene, fixture=replace(scene.fixture, **changes))  # type: ignore[arg-type]
