"""Constraint lines for the reshaper tests: the paper's Table I kinds, ground truth from
screws (services.metrics.constraint_line_from_screw), plus an identified-like line with an
offset lam_bar and a slightly wrong direction."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.metrics import constraint_line_from_screw

T0 = se3.pose_from_pq([0.45, -0.1, 0.35], se3.matrix_to_quat(se3.so3_exp([0.3, -2.0, 0.4])))
AXIS = np.array([0.2, -0.3, 0.93])


def _lines() -> dict[str, se3.ConstraintLine]:
    axis = AXIS / np.linalg.norm(AXIS)
    side = np.cross(axis, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    p0 = T0[:3, 3]
    gt = {
        "prismatic": constraint_line_from_screw(T0, [0.6, 0.0, -0.8], None, 0.0),
        "door_r30": constraint_line_from_screw(T0, axis, p0 + 0.30 * side, 0.0),
        "valve_r77_h3": constraint_line_from_screw(T0, axis, p0 + 0.077 * side, 0.03),
        "valve_r105_h15": constraint_line_from_screw(T0, axis, p0 + 0.105 * side, -0.15),
        "pure_rotation": constraint_line_from_screw(T0, axis, p0, 0.0),
    }
    rng = np.random.default_rng(7)
    v = gt["valve_r77_h3"]
    gt["identified_valve"] = se3.ConstraintLine(
        T0, v.line + rng.normal(scale=0.02, size=6), rng.normal(scale=0.003, size=6), v.rho
    )
    return gt


LINES = _lines()


@pytest.fixture(params=sorted(LINES))
def line(request: pytest.FixtureRequest) -> se3.ConstraintLine:
    """Each constraint line in turn."""
    return LINES[request.param]


@pytest.fixture(params=["door_r30", "valve_r77_h3", "valve_r105_h15", "pure_rotation"])
def turning_line(request: pytest.FixtureRequest) -> se3.ConstraintLine:
    """Ground-truth lines that rotate (lam_bar = 0, so re-anchoring is exact)."""
    return LINES[request.param]


@pytest.fixture
def lines() -> dict[str, se3.ConstraintLine]:
    return LINES
