"""Demonstration files: tracker logs read directly, position-only rows, optional time stamps."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.identifier.demonstration import (
    DEFAULT_RATE,
    DemonstrationError,
    parse_demonstration,
)
from services.identifier.synthetic import BENCH_NOISE, make_truth, synthesize


def _door() -> tuple[np.ndarray, np.ndarray]:
    truth = make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40))
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(0), n=50)
    return se3.pq_from_pose(demo.poses)


def _columns(rows: np.ndarray) -> str:
    return "\n".join(" ".join(f"{v:.9f}" for v in r) for r in rows) + "\n"


def test_whitespace_pose_rows_with_extra_columns() -> None:
    p, q = _door()
    extra = np.tile([0.4, 0.12], (len(p), 1))
    text = "# a tracker log\n" + _columns(np.concatenate([p, q, extra], axis=1))
    demo = parse_demonstration(text, "log.txt")
    assert demo.has_orientation and not demo.has_time and demo.wrenches is None
    np.testing.assert_allclose(demo.poses[:, :3, 3], p, atol=1e-9)
    np.testing.assert_allclose(se3.pq_from_pose(demo.poses)[1] @ np.ones(4),
                               q @ np.ones(4), atol=1e-6)
    np.testing.assert_allclose(demo.t, np.arange(len(p)) / DEFAULT_RATE)
    assert demo.lines[0] == 2  # the comment is line 1


def test_position_only_rows_and_rate() -> None:
    p, _ = _door()
    demo = parse_demonstration(_columns(p), "xyz.txt", rate=10.0)
    assert not demo.has_orientation
    np.testing.assert_allclose(demo.t[-1], (len(p) - 1) / 10.0)
    np.testing.assert_allclose(demo.poses[:, :3, :3], np.broadcast_to(np.eye(3), (len(p), 3, 3)))


def test_csv_header_without_time_or_quaternion() -> None:
    p, _ = _door()
    text = "x,y,z\n" + "\n".join(",".join(str(v) for v in r) for r in p) + "\n"
    demo = parse_demonstration(text, "xyz.csv", rate=50.0)
    assert not demo.has_orientation and not demo.has_time
    np.testing.assert_allclose(demo.t[1], 0.02)


@pytest.mark.parametrize(("text", "needle"), [
    ("1 2 3 4\n" * 12, "4 columns; expected 3 (x y z) or at least 7"),
    ("1 2 3\n" * 5 + "1 2 3 4\n" + "1 2 3\n" * 6, "line 6: expected 3 fields, got 4"),
    ("1 2 3\n" * 4 + "1 nan 3\n" + "1 2 3\n" * 6, "line 5: column 'y' is NaN"),
    ("0 0 0 0 0 0 2\n" * 12, "line 1: quaternion norm 2.000000"),
    ("x,y,z,qx,qy\n" + "1,2,3,0,0\n" * 12, "missing column(s) qz,qw"),
    ("t,x,z\n" + "1,2,3\n" * 12, "missing column(s) y"),
    ("1 2 3\n" * 5, "only 5 data row(s)"),
    ("# only a comment\n\n", "empty"),
])
def test_bad_files_name_the_problem(text: str, needle: str) -> None:
    with pytest.raises(DemonstrationError, match=None) as info:
        parse_demonstration(text, "bad.txt")
    assert needle in str(info.value), str(info.value)


def test_rate_is_refused_for_a_timed_file_and_must_be_positive() -> None:
    p, q = _door()
    rows = "\n".join(",".join(str(v) for v in [i * 0.01, *pi, *qi])
                     for i, (pi, qi) in enumerate(zip(p, q, strict=True)))
    with pytest.raises(DemonstrationError, match="time column"):
        parse_demonstration("t,x,y,z,qx,qy,qz,qw\n" + rows, "timed.csv", rate=30.0)
    with pytest.raises(DemonstrationError, match="positive"):
        parse_demonstration(_columns(p), "xyz.txt", rate=0.0)
