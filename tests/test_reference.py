"""The packaged reference data (`screwrail/data/paper_table1.json`) equals its source.

The source is Table I ("Identification results for various constraint parameters") of
Kim, Lee, Choi, "Lie Group-Based User Motion Refinement Control for Teleoperation of a
Constrained Robot Arm", IEEE RA-L 2024,
written out below as printed: S_id and S_gt as unit vectors in the robot base frame,
r (= ||q||) and h in cm; the prismatic row prints no r and h.
"""

from __future__ import annotations

import math

import pytest

from screwrail.reference import PAPER_TABLE1_PATH, paper_table1

# (id, type, S_id, S_gt, r_id, r_gt, h_id, h_gt): the paper's Table I, row by row.
Vec = tuple[float, float, float]
Row = tuple[int, str, Vec, Vec, float | None, float | None, float | None, float | None]
PAPER_TABLE_I: tuple[Row, ...] = (
    (1, "prismatic", (-0.9999, 0.0067, 0.0051), (-1.0, 0.0, 0.0), None, None, None, None),
    (2, "revolute", (0.0085, 0.0018, 0.9999), (0.0, 0.0, 1.0), 25.09, 25, 0.95, 0.00),
    (3, "revolute", (0.0075, 0.0013, 0.9999), (0.0, 0.0, 1.0), 30.18, 30, 1.10, 0.00),
    (4, "revolute", (0.0081, 0.0015, 0.9999), (0.0, 0.0, 1.0), 35.09, 35, 1.21, 0.00),
    (5, "helical", (-0.0013, -0.0021, -0.9999), (0.0, 0.0, -1.0), 7.72, 7.7, 2.58, 3.0),
    (6, "helical", (-0.0073, -0.0013, -0.9999), (0.0, 0.0, -1.0), 7.73, 7.7, 14.64, 15.0),
    (7, "helical", (-0.0021, -0.0027, -0.9999), (0.0, 0.0, -1.0), 10.47, 10.5, 2.39, 3.0),
    (8, "helical", (-0.0069, 0.0034, -0.9999), (0.0, 0.0, -1.0), 10.48, 10.5, 14.69, 15.0),
)


def test_paper_table1_is_read_from_the_package() -> None:
    assert PAPER_TABLE1_PATH.name == "paper_table1.json"
    assert PAPER_TABLE1_PATH.parent.parent.name == "screwrail"
    assert PAPER_TABLE1_PATH.is_file()


def test_paper_table1_has_the_eight_rows() -> None:
    rows = paper_table1()["rows"]
    assert [r["id"] for r in rows] == list(range(1, 9))
    assert {r["type"] for r in rows} == {"prismatic", "revolute", "helical"}


@pytest.mark.parametrize("row", PAPER_TABLE_I, ids=lambda r: f"row{r[0]}")
def test_packaged_row_equals_the_papers_table_i(row: Row) -> None:
    rid, kind, s_id, s_gt, r_id, r_gt, h_id, h_gt = row
    stored = {r["id"]: r for r in paper_table1()["rows"]}[rid]
    assert stored["type"] == kind
    assert stored["S_id"] == pytest.approx(list(s_id), abs=0.0)
    assert stored["S_gt"] == pytest.approx(list(s_gt), abs=0.0)
    printed = {"r_id": r_id, "r_gt": r_gt, "h_id": h_id, "h_gt": h_gt}
    for key, value in printed.items():
        if value is None:
            assert key not in stored, f"row {rid}: the paper prints no {key}"
        else:
            assert stored[key] == pytest.approx(value, abs=0.0), f"row {rid} {key}"


def test_the_stored_error_summary_follows_from_the_table() -> None:
    """The summary's worst errors are the ones the printed rows give (2 decimals)."""
    angle, radius, pitch, spurious = [], [], [], []
    for _, kind, s_id, s_gt, r_id, r_gt, h_id, h_gt in PAPER_TABLE_I:
        cos = sum(a * b for a, b in zip(s_id, s_gt, strict=True)) / math.hypot(*s_id)
        angle.append(math.degrees(math.acos(min(1.0, cos))))
        if r_id is not None and r_gt is not None:
            radius.append(abs(r_id - r_gt))
        if kind == "helical" and h_id is not None and h_gt is not None:
            pitch.append(abs(h_id - h_gt))
        if kind == "revolute" and h_id is not None:
            spurious.append(abs(h_id))
    summary = paper_table1()["paper_errors_summary"]
    assert summary["axis_angle_error_deg_max"] == pytest.approx(max(angle), abs=0.005)
    assert summary["radius_error_cm_max"] == pytest.approx(max(radius), abs=0.005)
    assert summary["pitch_error_cm_max"] == pytest.approx(max(pitch), abs=0.005)
    assert summary["revolute_spurious_pitch_cm_max"] == pytest.approx(max(spurious), abs=0.005)
