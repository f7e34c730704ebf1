"""Screw extraction (eqs. 10-12) and the constraint path (eqs. 13-16)."""

from __future__ import annotations

import numpy as np
import pytest

import se3


def test_prismatic_screw() -> None:
    s = se3.screw_from_line(se3.twist_from_screw([1.0, 2.0, 2.0]))
    assert s.kind is se3.ScrewKind.PRISMATIC
    np.testing.assert_allclose(s.axis, np.array([1, 2, 2]) / 3)
    assert s.point is None and s.pitch is None


@pytest.mark.parametrize("h", [0.0, 0.005, -0.02, 0.15])
def test_rotational_screw_round_trip(h: float) -> None:
    S = np.array([0.0, 0.6, -0.8])
    q = np.array([0.3, 0.2, 0.15])
    q_nearest = q - (q @ S) * S
    line = 2.5 * se3.twist_from_screw(S, q, h)  # any scale
    s = se3.screw_from_line(line)
    assert s.kind is se3.ScrewKind.ROTATIONAL
    np.testing.assert_allclose(s.axis, S, atol=1e-12)
    np.testing.assert_allclose(s.point, q_nearest, atol=1e-12)
    assert s.pitch == pytest.approx(h, abs=1e-12)
    assert s.radius == pytest.approx(np.linalg.norm(q_nearest))


def test_helix_pitch_is_translation_per_radian() -> None:
    S, q, h = np.array([0, 0, 1.0]), np.array([0.1, 0, 0]), 0.03
    T = se3.exp(np.pi / 2 * se3.twist_from_screw(S, q, h))
    # A quarter turn about an axis through q advances h * pi/2 along S.
    assert T[2, 3] == pytest.approx(h * np.pi / 2)


def test_screw_frame_conversion_round_trip() -> None:
    T = se3.exp(np.array([0.4, -0.3, 0.2, 0.3, -0.2, 0.9]))
    s = se3.screw_from_line(se3.twist_from_screw([0, 0, 1.0], [0.2, 0.1, 0], 0.01))
    back = se3.screw_to_frame(se3.screw_to_base(s, T), T)
    np.testing.assert_allclose(back.axis, s.axis, atol=1e-12)
    assert back.point is not None and s.point is not None
    np.testing.assert_allclose(back.point, s.point, atol=1e-12)


def make_door(radius: float = 0.3, rho: float = 0.1) -> se3.ConstraintLine:
    T0 = se3.exp(np.array([0.5, 0.1, 0.4, 0.0, 0.3, 0.2]))
    line = se3.twist_from_screw([0, 0, 1.0], [radius, 0, 0], 0.0)
    return se3.ConstraintLine(T0, line, np.zeros(6), rho)


def test_projection_lies_on_line_is_idempotent_and_keeps_the_line_component() -> None:
    c = make_door()
    rng = np.random.default_rng(1)
    lam = rng.normal(size=(50, 6)) * 0.3
    proj = c.project(lam)
    P = c.projector()
    np.testing.assert_allclose(c.project(proj), proj, atol=1e-12)  # idempotent
    # on the line: the residual to lam_perp is parallel to l
    resid = proj - c.lambda_perp
    cross = resid - np.outer(resid @ (se3.metric(c.rho) * c.line), c.line)
    np.testing.assert_allclose(cross, 0, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(c.alpha_of(proj), c.alpha_of(lam), atol=1e-12)


def test_metric_keeps_a_lagging_orientation_from_pulling_the_projection() -> None:
    """A command on the door's arc with its orientation lagging projects nearer with rho."""
    door = make_door(radius=0.3, rho=0.3)
    target = door.pose_at(1.0)
    lagging = target.copy()
    lagging[:3, :3] = door.pose_at(0.5)[:3, :3]  # position right, orientation behind
    proj = door.project_pose(lagging)
    assert np.linalg.norm(proj[:3, 3] - target[:3, 3]) < np.linalg.norm(
        door.pose_at(0.5)[:3, 3] - target[:3, 3]
    )


def test_closest_alpha_finds_points_of_the_path_and_stays_in_its_bracket() -> None:
    c = make_door()
    for alpha in [-1.5, 0.0, 0.7, 2.4]:
        p = c.pose_at(alpha)[:3, 3]
        got = c.closest_alpha(p, alpha_guess=alpha + 0.4, half_width=1.0)
        assert got == pytest.approx(alpha, abs=1e-6)
        dist, _ = c.distance(p + 0.01 * c.T0[:3, 2], alpha_guess=alpha)  # along the hinge
        assert dist == pytest.approx(0.01, abs=1e-6)
    helix = se3.ConstraintLine(np.eye(4), se3.twist_from_screw([0, 0, 1.0], [0.08, 0, 0], 0.002),
                               np.zeros(6), 0.1)
    turn = float(helix.alpha_of(2 * np.pi * helix.line / np.linalg.norm(helix.line[3:])))
    p = helix.pose_at(turn)[:3, 3]  # one full turn: 12.6 mm above the start
    assert helix.closest_alpha(p, alpha_guess=turn * 0.95, half_width=turn * 0.2) == pytest.approx(
        turn, rel=1e-6)


@pytest.mark.parametrize("degrees", [200, 720])
def test_reanchoring_follows_a_valve_beyond_half_a_turn(degrees: float) -> None:
    """Re-anchoring T0 before |rotation| nears pi keeps every pose of a long helix on the path."""
    truth = se3.twist_from_screw([0, 0, -1.0], [0.077, 0, 0], 0.005)
    T0 = se3.exp(np.array([0.5, 0.0, 0.3, np.pi, 0, 0]))
    c = se3.ConstraintLine(T0, truth, np.zeros(6), 0.1)
    per_rad = 1.0 / np.linalg.norm(c.line[3:])
    alpha = 0.0
    for angle in np.radians(np.arange(0, degrees + 1, 5)):
        T_true = T0 @ se3.exp(angle * truth)
        lam = c.lambda_of_pose(T_true)
        alpha = float(c.alpha_of(lam))
        np.testing.assert_allclose(c.pose_at(alpha), T_true, atol=1e-9)
        if c.rotation_at(alpha) > np.radians(90):
            c = c.reanchored(alpha)
    assert np.degrees(alpha / per_rad) < 95
