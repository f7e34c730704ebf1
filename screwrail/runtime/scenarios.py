"""Named scenarios of the distributed runtime: which scene the simulator loads, which task
the emulated operator performs (with which profile and seed), which controller mode runs.

`screwrail up --scenario NAME` passes NAME to every service (env SCREWRAIL_SCENARIO); each
looks up what it needs here, so the services cannot disagree about the scenario.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from robots import indy7
from services.operator_bridge.emulated_operator import (
    PERFECT,
    PROFILES,
    EmulatedOperator,
    OperatorProfile,
    OperatorSample,
)
from services.operator_bridge.tasks import TaskParams, door_task, drawer_task, valve_task
from services.simulator.scenes import Scene, get_scene

Array = NDArray[np.float64]


def _profile(p: str | OperatorProfile) -> OperatorProfile:
    return p if isinstance(p, OperatorProfile) else PROFILES[p]


@dataclass(frozen=True)
class FollowUp:
    """The second part of a whole task: `gap` [s] after the first task is finished (its
    closing identify press over), the operator performs `task` (built from the first task:
    it starts where that one ended) with `profile`; the controller switches to `mode` when
    the identified constraint arrives (the estimate of the first part's demonstration)."""

    task: Callable[[TaskParams], TaskParams]
    profile: str | OperatorProfile
    mode: str
    gap: float = 1.0


@dataclass(frozen=True)
class Scenario:
    """One runnable scenario.

    scene: simulator scene name (services.simulator.scenes).
    task: builds the operator's task from the TCP start pose; None = the operator holds still.
    profile: emulated operator profile: a name in
        services.operator_bridge.emulated_operator.PROFILES, or a profile.
    mode: initial controller configuration.
    follow_up: a second part after the first task (a whole task: demonstrate, identify,
        then teleoperate constrained), or None.
    end_s: [s] simulated time at which the scenario ends (the simulator stops and the stack
        shuts down); 0 = runs until stopped.
    """

    name: str
    scene: str
    task: Callable[[Array], TaskParams] | None
    profile: str | OperatorProfile
    mode: str
    description: str
    follow_up: FollowUp | None = None
    end_s: float = 0.0

    def end_steps(self, dt: float = 1e-3) -> int:
        """Simulator steps of the scenario (0 = no end)."""
        return int(round(self.end_s / dt)) if self.end_s > 0 else 0

    def make_operator(self, seed: int) -> EmulatedOperator | TaskSequence | None:
        """The scenario's emulated operator core (None: no task, the operator holds)."""
        task = self.make_task()
        if task is None:
            return None
        first = EmulatedOperator(task, self.operator_profile(), seed=seed)
        if self.follow_up is None:
            return first
        return TaskSequence(first, self.follow_up, seed + 1)

    def get_scene(self) -> Scene:
        return get_scene(self.scene)

    def start_pose(self) -> Array:
        """T_base_tcp at the scene's start configuration, from the shared robot model."""
        return _start_pose(tuple(float(v) for v in self.get_scene().start_q))

    def make_task(self) -> TaskParams | None:
        return None if self.task is None else self.task(self.start_pose())

    def operator_profile(self) -> OperatorProfile:
        return _profile(self.profile)


class TaskSequence:
    """Operator core of a whole task: the first task's operator, then (`FollowUp.gap` after
    it finished) the follow-up's operator from the first task's end pose. Same interface as
    `EmulatedOperator` (step with non-decreasing simulated times, on_haptic)."""

    def __init__(self, first: EmulatedOperator, follow_up: FollowUp, seed: int) -> None:
        self.first = first
        self.follow_up = follow_up
        self.seed = seed
        self.second: EmulatedOperator | None = None
        self._switch_at: float | None = None

    @property
    def active(self) -> EmulatedOperator:
        return self.first if self.second is None else self.second

    @property
    def task(self) -> TaskParams:
        """The first task: where the operator grabs the dead-man (the clutch-in anchor)."""
        return self.first.task

    def step(self, t: float) -> OperatorSample:
        if self.second is None and self.first.finished:
            if self._switch_at is None:
                self._switch_at = t + self.follow_up.gap
            if t >= self._switch_at:
                task = self.follow_up.task(self.first.task)
                self.second = EmulatedOperator(task, _profile(self.follow_up.profile),
                                               seed=self.seed)
        return self.active.step(t)

    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None:
        self.active.on_haptic(t, strength, reason)

    @property
    def finished(self) -> bool:
        return self.second is not None and self.second.finished

    @property
    def haptics_received(self) -> int:
        return self.first.haptics_received + (self.second.haptics_received
                                              if self.second is not None else 0)

    @property
    def haptic_stops(self) -> int:
        return self.first.haptic_stops + (self.second.haptic_stops
                                          if self.second is not None else 0)


@lru_cache(maxsize=16)
def _start_pose(q: tuple[float, ...]) -> Array:
    from services.controller.kinematics import ModelEvaluator

    T, _ = ModelEvaluator(indy7.pinocchio_model()).tcp_state(np.array(q), np.zeros(6))
    return T


def _short_door(T: Array) -> TaskParams:
    return door_task(T, radius=0.30, travel=math.radians(20.0), duration=2.0, name="door_short")


PERFECT_IDENTIFY = replace(PERFECT, name="perfect_identify", identify=True, constrain=True,
                           lead_in=0.5)
"""A perfect operator who presses identify (and constrain) when starting and identify again
when done: one short demonstration, then constrained motion."""

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("hold", "door_free", None, "perfect", "N1",
                 "free arm; the operator holds the dead-man and stands still"),
        Scenario("door_short", "door_free", _short_door, "perfect", "N1",
                 "free arm; the operator opens a 30 cm door by 20 degrees in 2 s (N1)"),
        Scenario("door_identify", "door_free", _short_door, PERFECT_IDENTIFY, "N2",
                 "free arm; a 20 degree door demonstration with identification, then the "
                 "identified constraint in force (N2: PD + virtual fixture)"),
        Scenario("door_free", "door_free", lambda T: door_task(T, radius=0.30), "careful", "N1",
                 "free arm; a careful operator opens a 30 cm door by 60 degrees (N1)"),
        Scenario("drawer", "door_free", lambda T: drawer_task(T), "careful", "N1",
                 "free arm; a careful operator pulls a drawer by 25 cm (N1)"),
        Scenario("valve", "door_free", lambda T: valve_task(T, travel=math.pi), "careful",
                 "N1", "free arm; a careful operator turns a valve by half a turn "
                 "(r 7.7 cm, lead 3 cm/rev)"),
    )
}


def get_scenario(name: str) -> Scenario:
    """A named scenario; the error lists the valid names."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; available: {sorted(SCENARIOS)}") from None


# ---- the demo (screwrail/demo.py): the Table I door r = 30 cm, robot ATTACHED --------------
DEMO_DOOR_TRAVEL = math.radians(40.0)  # [rad] opened toward the robot (reach: -84 deg)


def _demo_door(duration: float) -> Callable[[Array], TaskParams]:
    """The revolute_r30 fixture's door as an operator task: hinge 30 cm to the robot's left
    (+y) of the handle, axis -z (opening toward the robot, the fixture's demo direction)."""

    def make(T: Array) -> TaskParams:
        return door_task(T, radius=0.30, axis=(0.0, 0.0, -1.0), travel=DEMO_DOOR_TRAVEL,
                         duration=duration, name="demo_door")

    return make


CARELESS_CONSTRAINED = replace(PROFILES["careless"], name="careless_constrained",
                               constrain=True)
"""The careless operator who presses `constrain` when starting to move (C4 projects)."""

SCENARIOS.update({
    s.name: s
    for s in (
        Scenario("demo_identify", "revolute_r30", _demo_door(3.0), "careful", "IDENT",
                 "attached door r 30 cm; a careful operator opens it by 40 degrees with "
                 "identify pressed (modified admittance, eq. 24 gains)"),
        Scenario("demo_careless", "revolute_r30", _demo_door(2.5), CARELESS_CONSTRAINED, "C4",
                 "attached door r 30 cm; a careless operator (constrain pressed) opens it by "
                 "40 degrees; C4 by default, the demo replays the stream under C3"),
    )
})


# ---- the whole door task (the default): demonstrate, identify, teleoperate constrained ------
DOOR_CLOSE_TRAVEL = math.radians(30.0)  # [rad] back toward closed, short of the start


def _close_door(opened: TaskParams) -> TaskParams:
    """The door closed back along the same hinge, from where the demonstration left it."""
    assert opened.point is not None
    return TaskParams("door_close", -opened.axis, opened.point, 0.0,
                      opened.pose_at(opened.travel), DOOR_CLOSE_TRAVEL, 2.5)


SCENARIOS["door_task"] = Scenario(
    "door_task", "revolute_r30", _demo_door(3.0), "careful", "IDENT",
    "attached door r 30 cm, the whole task by the emulated operator alone: a careful "
    "operator opens it by 40 degrees with identify pressed (IDENT); once the identified "
    "constraint is in force the controller runs C4 and a careless operator (constrain "
    "pressed) closes it by 30 degrees; ends at 14 s simulated",
    follow_up=FollowUp(_close_door, CARELESS_CONSTRAINED, "C4", gap=1.0),
    end_s=14.0,
)
DEFAULT_SCENARIO = "door_task"
