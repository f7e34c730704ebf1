"""Metrics: ground-truth path from a screw, tracked deviation, wrench norms, event counts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import se3
from services.metrics import (
    HasKind,
    constraint_line_from_screw,
    count_events,
    count_protective_stops,
    count_status_onsets,
    deviation_report,
    path_deviation,
    track_closest_alphas,
    wrench_stats,
)

T0 = se3.pose_from_pq([0.5, 0.05, 0.3], se3.matrix_to_quat(se3.so3_exp([2.5, 0.4, -0.3])))
AXIS = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])


def _helix(r: float, h: float) -> tuple[se3.ConstraintLine, np.ndarray]:
    side = np.cross(AXIS, [1.0, 0, 0])
    side /= np.linalg.norm(side)
    q = T0[:3, 3] + r * side + 0.2 * AXIS  # any point of the axis
    return constraint_line_from_screw(T0, 3.0 * AXIS, q, h), q


@pytest.mark.parametrize(("r", "h"), [(0.25, 0.0), (0.077, 0.03), (0.105, -0.15)])
def test_screw_path_is_the_joint_motion(r: float, h: float) -> None:
    line, q = _helix(r, h)
    xi_s = se3.twist_from_screw(AXIS, q, h)  # spatial screw twist, eq. 3
    speed = float(np.linalg.norm(line.line[3:]))  # rad per unit alpha (line is W-normalised)
    for theta in (-1.0, 0.3, 2.0, 7.0):  # beyond pi too: exp has no branch
        np.testing.assert_allclose(line.pose_at(theta / speed), se3.exp(theta * xi_s) @ T0,
                                   atol=1e-12)
    screw = se3.screw_to_base(se3.screw_from_line(line.line), T0)
    np.testing.assert_allclose(screw.axis, AXIS, atol=1e-12)  # oriented along +S
    assert screw.pitch == pytest.approx(h, abs=1e-12)
    assert screw.point is not None
    off = screw.point - q
    np.testing.assert_allclose(off - (off @ AXIS) * AXIS, 0.0, atol=1e-12)  # on the axis


def test_prismatic_screw_path() -> None:
    line = constraint_line_from_screw(T0, [0.0, 2.0, 0.0], None, 0.123)
    np.testing.assert_allclose(line.pose_at(0.0), T0, atol=1e-15)
    step = line.pose_at(1.0)
    np.testing.assert_allclose(step[:3, :3], T0[:3, :3], atol=1e-15)
    np.testing.assert_allclose(step[:3, 3] - T0[:3, 3], [0.0, line.rho, 0.0], atol=1e-15)


def test_screw_path_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="axis_base"):
        constraint_line_from_screw(T0, [0.0, 0.0, 0.0], None, 0.0)
    with pytest.raises(ValueError, match="T0"):
        constraint_line_from_screw(np.eye(4) * 2, AXIS, None, 0.0)


def _radial_offsets(line: se3.ConstraintLine, q: np.ndarray, alphas: np.ndarray,
                    d: np.ndarray) -> np.ndarray:
    """Points at distance d from the helix, radially outward (perpendicular to it)."""
    p = line.pose_at(alphas)[:, :3, 3]
    radial = p - q
    radial -= np.outer(radial @ AXIS, AXIS)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    return p + d[:, None] * radial


def test_deviation_of_a_known_offset_over_two_turns() -> None:
    line, q = _helix(0.077, 0.03)
    speed = float(np.linalg.norm(line.line[3:]))
    alphas = np.linspace(0.0, 4 * np.pi, 400) / speed  # 720 degrees
    d = 0.004 * np.abs(np.sin(np.linspace(0.0, 9.0, 400)))  # up to 4 mm
    dev = path_deviation(line, _radial_offsets(line, q, alphas, d))
    np.testing.assert_allclose(dev.distances_mm, 1e3 * d, atol=1e-6)
    np.testing.assert_allclose(dev.alphas, alphas, atol=1e-6)  # tracked through both turns
    assert dev.max_mm == pytest.approx(1e3 * d.max(), abs=1e-6)
    assert dev.rms_mm == pytest.approx(1e3 * np.sqrt(np.mean(d**2)), abs=1e-6)


def test_tracking_follows_a_subsampled_trajectory_beyond_its_bracket() -> None:
    line, q = _helix(0.105, 0.15)
    speed = float(np.linalg.norm(line.line[3:]))
    alphas = np.linspace(0.0, 3 * np.pi, 7) / speed  # 90 degrees (~1.9 alpha) per sample
    dist, got = track_closest_alphas(line, line.pose_at(alphas)[:, :3, 3], half_width=0.5)
    np.testing.assert_allclose(got, alphas, atol=1e-6)
    np.testing.assert_allclose(dist, 0.0, atol=1e-9)


def test_deviation_from_an_identified_line_matches_a_dense_oracle() -> None:
    truth, q = _helix(0.077, 0.03)
    rng = np.random.default_rng(3)
    identified = se3.ConstraintLine(truth.T0, truth.line + rng.normal(scale=0.005, size=6),
                                    rng.normal(scale=0.0005, size=6), truth.rho)
    speed = float(np.linalg.norm(truth.line[3:]))
    alphas = np.linspace(0.0, 1.5 * np.pi, 60) / speed
    positions = truth.pose_at(alphas)[:, :3, 3]
    report = deviation_report(positions, truth, identified)
    assert report.ground_truth.max_mm < 1e-6
    assert report.identified is not None
    # Oracle: brute force over a dense grid of the identified path near the trajectory.
    grid = identified.pose_at(np.linspace(-3.0, alphas[-1] + 3.0, 300_001))[:, :3, 3]
    oracle = np.array([np.min(np.linalg.norm(grid - p, axis=1)) for p in positions]) * 1e3
    np.testing.assert_allclose(report.identified.distances_mm, oracle, atol=2e-3)
    assert report.identified.max_mm > 1.0  # the perturbed line is measurably off


def test_deviation_input_checks() -> None:
    line, _ = _helix(0.1, 0.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        path_deviation(line, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        path_deviation(line, np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="empty"):
        path_deviation(line, np.zeros((0, 3)))


def test_wrench_stats_in_f_n_order() -> None:
    rng = np.random.default_rng(1)
    n = 500
    f_mag = rng.uniform(0.0, 40.0, n)
    n_mag = rng.uniform(0.0, 3.0, n)
    dirs = rng.normal(size=(2, n, 3))
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    w = np.hstack([f_mag[:, None] * dirs[0], n_mag[:, None] * dirs[1]])
    s = wrench_stats(w)
    assert s.samples == n
    assert s.force_peak_N == pytest.approx(f_mag.max(), rel=1e-12)
    assert s.moment_peak_Nm == pytest.approx(n_mag.max(), rel=1e-12)
    assert s.force_rms_N == pytest.approx(np.sqrt(np.mean(f_mag**2)), rel=1e-12)
    assert s.moment_rms_Nm == pytest.approx(np.sqrt(np.mean(n_mag**2)), rel=1e-12)
    one = wrench_stats([[3.0, 4.0, 0.0, 0.0, 0.0, 2.0]])
    assert (one.force_peak_N, one.moment_peak_Nm) == (5.0, 2.0)
    with pytest.raises(ValueError, match="N>0, 6"):
        wrench_stats(np.zeros((3, 3)))


@dataclass(frozen=True)
class _Event:
    kind: str


def test_event_counts() -> None:
    events: list[HasKind | str] = [
        _Event("haptic_warning"), _Event("protective_stop"), "protective_stop",
        _Event("recovered"), _Event("protective_stop"),
    ]
    counts = count_events(events)
    assert counts.protective_stops == 3 == count_protective_stops(events)
    assert counts.count("haptic_warning") == 1 and counts.count("fault") == 0
    assert count_protective_stops([]) == 0
    statuses = ["ok", "protective_stop", "protective_stop", "ok", "protective_stop", "ok"]
    assert count_status_onsets(statuses) == 2
