"""What the two teleoperation experiments (free motion, interaction) share: the run spec of
one controller on one scene, with the fixture's true line when the controller uses one."""

from __future__ import annotations

import se3
from experiments.lockstep import ConstraintSource, EmulatedSource, ReplaySource, RunSpec
from experiments.scenes import as_scene, ground_truth, start_pose
from experiments.settings import Settings

TAIL = 1.0  # [s] after the operator finishes


def truth_line(scene: str, settings: Settings) -> se3.ConstraintLine:
    """The fixture's true constraint line from the scene's start pose."""
    sc = as_scene(scene)
    return ground_truth(sc, settings.mismatch).line(start_pose(sc))


def teleoperation_spec(
    scene: str, controller: str, source: EmulatedSource | ReplaySource, settings: Settings,
    line: se3.ConstraintLine, duration: float, uses_line: bool, name: str,
) -> RunSpec:
    """One run: `line` is the fixed constraint when `uses_line` (projection / fixture)."""
    return RunSpec(
        scene=scene, controller=controller, source=source, duration=duration,
        seed=settings.seed, mismatch=settings.mismatch,
        constraint_source=ConstraintSource.FIXED if uses_line else ConstraintSource.NONE,
        constraint=line if uses_line else None, tail=TAIL,
        re_enable_after=settings.re_enable_after, name=name,
        nric_bandwidth=settings.nric_bandwidth,
    )
