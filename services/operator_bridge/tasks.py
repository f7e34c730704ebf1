"""Task parameters for the emulated operator: drawer (prismatic), door (revolute), valve (helical).

A task is a screw motion of the grasped handle, in the robot base frame:

    T(theta) = exp([S] theta) T_start,   S = twist_from_screw(axis, point, pitch)  (eq. 3)

with theta in metres (prismatic) or radians (revolute, helical). In T_start's body frame this
is the straight line lambda(theta) = theta * Ad(T_start^-1) S of the paper (a line in se(3)).
Pitch h is in m/rad (lead = 2 pi h per revolution). The paper's printed h has no stated
unit; like the simulator's scenes, we read it as the lead per revolution (3 cm/rev =
4.77 mm/rad; the per-radian reading would advance a 7.7 cm valve 0.94 m per turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

import se3

Array = NDArray[np.float64]


class TaskError(ValueError):
    """Inconsistent task parameters."""


class TaskKind(StrEnum):
    PRISMATIC = "prismatic"
    REVOLUTE = "revolute"
    HELICAL = "helical"


@dataclass(frozen=True, eq=False)
class TaskParams:
    """One constrained task (all in the robot base frame).

    name: label, e.g. "door_r30".
    axis: (3,) unit screw axis S.
    point: (3,) a point on the axis [m]; None for prismatic.
    pitch: h [m/rad]; 0 for revolute; ignored (must be 0) for prismatic.
    T_start: (4, 4) TCP pose at the start of the task (grasping the handle).
    travel: how far the task goes: [m] prismatic, [rad] revolute / helical (may exceed pi).
    duration: nominal time the operator takes for the travel [s].
    """

    name: str
    axis: Array
    point: Array | None
    pitch: float
    T_start: Array
    travel: float
    duration: float
    twist: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        axis = np.asarray(self.axis, dtype=np.float64)
        if axis.shape != (3,) or not math.isclose(float(np.linalg.norm(axis)), 1.0, abs_tol=1e-9):
            raise TaskError(f"{self.name}: axis must be a unit (3,) vector, got {axis!r}")
        object.__setattr__(self, "axis", axis)
        if self.point is not None:
            point = np.asarray(self.point, dtype=np.float64)
            if point.shape != (3,) or not np.all(np.isfinite(point)):
                raise TaskError(f"{self.name}: point must be a finite (3,) vector")
            object.__setattr__(self, "point", point)
        elif self.pitch != 0.0:
            raise TaskError(f"{self.name}: a prismatic task (point None) has no pitch")
        T = np.asarray(self.T_start, dtype=np.float64)
        if not se3.is_rigid_transform(T):
            raise TaskError(f"{self.name}: T_start must be a (4, 4) rigid transform")
        object.__setattr__(self, "T_start", T)
        if not (math.isfinite(self.travel) and self.travel > 0):
            raise TaskError(f"{self.name}: travel must be > 0, got {self.travel!r}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise TaskError(f"{self.name}: duration must be > 0, got {self.duration!r}")
        object.__setattr__(self, "twist", se3.twist_from_screw(axis, self.point, self.pitch))

    @property
    def kind(self) -> TaskKind:
        if self.point is None:
            return TaskKind.PRISMATIC
        return TaskKind.REVOLUTE if self.pitch == 0.0 else TaskKind.HELICAL

    @property
    def radius(self) -> float | None:
        """Distance of the start TCP position from the axis [m] (None for prismatic)."""
        if self.point is None:
            return None
        d = self.T_start[:3, 3] - self.point
        return float(np.linalg.norm(d - (d @ self.axis) * self.axis))

    def pose_at(self, theta: float) -> Array:
        """Ground-truth TCP pose after moving theta along the task: exp([S] theta) T_start."""
        return se3.exp(self.twist * theta) @ self.T_start

    def body_line(self) -> Array:
        """The task's unit direction in T_start's body frame, l = Ad(T_start^-1) S (6,)."""
        return se3.Ad(se3.inverse(self.T_start)) @ self.twist

    def constraint_line(self, rho: float = se3.DEFAULT_RHO) -> se3.ConstraintLine:
        """Ground truth as the project's path function: T_start exp(alpha l), lambda_bar = 0.

        alpha is in ConstraintLine's W-normalised units, not theta; use `pose_at` for theta.
        """
        return se3.ConstraintLine(self.T_start, self.body_line(), np.zeros(6), rho)


def _unit(v: Array | tuple[float, ...]) -> Array:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def drawer_task(
    T_start: Array,
    direction: tuple[float, float, float] = (-1.0, 0.0, 0.0),
    travel: float = 0.25,
    duration: float = 6.0,
    name: str = "drawer",
) -> TaskParams:
    """Prismatic: the handle slides along `direction` (base frame) by `travel` [m]."""
    return TaskParams(name, _unit(direction), None, 0.0, T_start, travel, duration)


def door_task(
    T_start: Array,
    radius: float = 0.30,
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0),
    hinge_direction: tuple[float, float, float] = (0.0, 1.0, 0.0),
    travel: float = math.radians(60.0),
    duration: float = 8.0,
    name: str | None = None,
) -> TaskParams:
    """Revolute: hinge `axis` through the point `radius` [m] from the handle along
    `hinge_direction` (both base frame; the direction is made perpendicular to the axis)."""
    S = _unit(axis)
    u = np.asarray(hinge_direction, dtype=np.float64)
    u = _unit(u - (u @ S) * S)
    point = T_start[:3, 3] + radius * u
    label = name or f"door_r{round(radius * 100)}"
    return TaskParams(label, S, point, 0.0, T_start, travel, duration)


def valve_task(
    T_start: Array,
    radius: float = 0.077,
    pitch: float = 0.03 / (2 * math.pi),
    axis: tuple[float, float, float] = (0.0, 0.0, -1.0),
    center_direction: tuple[float, float, float] = (0.0, 1.0, 0.0),
    travel: float | None = None,
    duration: float = 10.0,
    max_advance: float = 0.15,
    name: str | None = None,
) -> TaskParams:
    """Helical: a screw valve turned at its rim, `radius` [m] from its axis, pitch [m/rad].

    travel [rad] defaults to 1.5 turns' worth of angle capped so the advance along the axis
    stays within `max_advance` [m] (an arm has finite reach).
    """
    S = _unit(axis)
    u = np.asarray(center_direction, dtype=np.float64)
    u = _unit(u - (u @ S) * S)
    point = T_start[:3, 3] + radius * u
    if travel is None:
        travel = min(3.0 * math.pi, max_advance / abs(pitch)) if pitch else 3.0 * math.pi
    label = name or f"valve_r{radius * 100:.1f}_h{pitch * 100:g}"
    return TaskParams(label, S, point, pitch, T_start, travel, duration)


def paper_table1_tasks(T_start: Array) -> tuple[TaskParams, ...]:
    """The eight constraints of the paper's Table I, axes as in its ground truth (base frame).

    The paper prints h in cm without a unit per angle; we read (7.7 cm, 3 cm) as
    r = 0.077 m and a lead of 3 cm/rev, h = 0.03 / 2 pi m/rad (as services.simulator.scenes).
    """
    per_rev = 1.0 / (2 * math.pi)
    return (
        drawer_task(T_start, direction=(-1.0, 0.0, 0.0), name="t1_prismatic"),
        door_task(T_start, radius=0.25, name="t2_revolute_r25"),
        door_task(T_start, radius=0.30, name="t3_revolute_r30"),
        door_task(T_start, radius=0.35, name="t4_revolute_r35"),
        valve_task(T_start, radius=0.077, pitch=0.03 * per_rev, name="t5_helical_r7.7_h3"),
        valve_task(T_start, radius=0.077, pitch=0.15 * per_rev, name="t6_helical_r7.7_h15"),
        valve_task(T_start, radius=0.105, pitch=0.03 * per_rev, name="t7_helical_r10.5_h3"),
        valve_task(T_start, radius=0.105, pitch=0.15 * per_rev, name="t8_helical_r10.5_h15"),
    )
