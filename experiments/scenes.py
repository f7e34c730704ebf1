"""Tasks and ground-truth paths of the simulator's scenes, as the experiments use them.

The emulated operator's task is built from the scene's fixture (axis, point, pitch), so the
operator means exactly the constraint the plant realises. Its direction is the fixture's
demonstration range (``Scene.demo_range``: the drawer is pulled toward the robot, the door
opened toward the robot, the valve turned by half a turn), so the task axis is the fixture
axis oriented along the demonstrated motion; the identifier orients its line the same way
(docs/architecture.md, "Sign of l").

Ground truth: the path {exp(theta S) T_start} of the fixture's screw with the realised pitch
(MuJoCo's soft helical coupling realises a pitch slightly different from the commanded one;
``services.simulator.calibration`` measures it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

import se3
from robots import indy7
from services.controller.kinematics import ModelEvaluator
from services.metrics import constraint_line_from_screw
from services.operator_bridge.tasks import TaskParams
from services.simulator.calibration import measure_realised_pitch
from services.simulator.fixtures import FixtureKind
from services.simulator.mismatch import ModelMismatch
from services.simulator.scenes import Scene, get_scene

Array = NDArray[np.float64]

TASK_DURATION: dict[FixtureKind, float] = {
    FixtureKind.PRISMATIC: 6.0,  # [s] nominal time of the travel (a careful operator x 1.5)
    FixtureKind.REVOLUTE: 8.0,
    FixtureKind.HELICAL: 10.0,
}


def as_scene(scene: Scene | str) -> Scene:
    """A Scene from a name or itself."""
    return get_scene(scene) if isinstance(scene, str) else scene


@lru_cache(maxsize=32)
def _start_pose(q: tuple[float, ...]) -> Array:
    T, _ = ModelEvaluator(indy7.pinocchio_model()).tcp_state(np.array(q), np.zeros(6))
    return np.asarray(T)


def start_pose(scene: Scene | str) -> Array:
    """T_base_tcp at the scene's start configuration from the controller's nominal model."""
    return _start_pose(tuple(float(v) for v in as_scene(scene).start_q)).copy()


def motion_sign(scene: Scene | str) -> float:
    """+1 if the demonstration moves the fixture coordinate up, -1 if down."""
    lo, hi = as_scene(scene).demo_range
    return 1.0 if abs(hi) >= abs(lo) else -1.0


def task_axis(scene: Scene | str) -> Array:
    """The fixture axis (base frame) oriented along the demonstrated motion."""
    sc = as_scene(scene)
    return motion_sign(sc) * np.asarray(sc.fixture.axis, dtype=np.float64)


def task_for_scene(
    scene: Scene | str, duration: float | None = None, travel: float | None = None
) -> TaskParams:
    """The operator's task on the scene's fixture (travel [m or rad] = the demo range)."""
    sc = as_scene(scene)
    fx = sc.fixture
    lo, hi = sc.demo_range
    point = None if fx.kind is FixtureKind.PRISMATIC else np.asarray(fx.point, dtype=np.float64)
    return TaskParams(
        name=sc.name,
        axis=task_axis(sc),
        point=point,
        pitch=float(fx.pitch),
        T_start=start_pose(sc),
        travel=float(travel if travel is not None else max(abs(lo), abs(hi))),
        duration=float(duration if duration is not None else TASK_DURATION[fx.kind]),
    )


@dataclass(frozen=True)
class GroundTruth:
    """The fixture's screw as realised (base frame): what Table I calls ``gt``."""

    kind: FixtureKind
    axis: Array  # (3,) unit, oriented along the demonstrated motion
    point: Array | None  # (3,) axis point nearest the start TCP position; None if prismatic
    radius: float | None  # [m] distance of the start TCP position from the axis
    pitch_commanded: float | None  # [m/rad], along `axis`; 0 revolute; None prismatic
    pitch_realised: float | None  # [m/rad] measured (calibration); = commanded if not helical

    def line(self, T_start: Array, rho: float = se3.DEFAULT_RHO) -> se3.ConstraintLine:
        """The ground-truth path {exp(theta S) T_start} as a ConstraintLine (realised pitch)."""
        h = 0.0 if self.pitch_realised is None else self.pitch_realised
        return constraint_line_from_screw(T_start, self.axis, self.point, h, rho)


@lru_cache(maxsize=32)
def _realised_pitch(scene: Scene, mismatch: ModelMismatch) -> float:
    return float(measure_realised_pitch(scene, mismatch).realised)


def ground_truth(scene: Scene | str, mismatch: ModelMismatch) -> GroundTruth:
    """The scene's realised constraint (the helical pitch measured on the plant)."""
    sc = as_scene(scene)
    fx = sc.fixture
    if fx.kind is FixtureKind.PRISMATIC:
        return GroundTruth(fx.kind, task_axis(sc), None, None, None, None)
    axis = task_axis(sc)
    p0 = start_pose(sc)[:3, 3]
    o = np.asarray(fx.point, dtype=np.float64)
    point = o + ((p0 - o) @ axis) * axis
    radius = float(np.linalg.norm(p0 - point))
    if fx.kind is FixtureKind.REVOLUTE:
        return GroundTruth(fx.kind, axis, point, radius, 0.0, 0.0)
    # The pitch is a property of the screw (independent of the axis' orientation): the
    # fixture's slide/hinge ratio, measured on the plant with its mismatch.
    h_real = _realised_pitch(sc, mismatch)
    return GroundTruth(fx.kind, axis, point, radius, float(fx.pitch), h_real)
