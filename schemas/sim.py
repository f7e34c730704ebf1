"""Simulation-only ground truth. Evaluation reads it; nothing in the motion path does."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.base import CLOSED_MAPPING, Label, Message, Pose, SeqNo
from schemas.limits import FixtureJoint, PitchMPerRad


class SimGroundTruth(Message):
    """Ground truth from MuJoCo, published by the simulator next to each joint state."""

    type: Literal["sim_ground_truth"] = "sim_ground_truth"
    tcp_pose: Pose = Field(description="TCP pose from MuJoCo, robot base frame.")
    fixture_q: dict[Label, FixtureJoint] = Field(
        max_length=16,
        json_schema_extra=CLOSED_MAPPING,
        description="Fixture joint positions by joint name: slide [m], hinge [rad].",
    )
    realised_pitch: PitchMPerRad | None = Field(
        description=(
            "Realised helical pitch [m/rad] measured in the simulation (MuJoCo equalities are "
            "soft); null when the fixture is not helical."
        )
    )
    state_seq: SeqNo = Field(description="JointState.seq of the same simulator step.")
