"""Virtual fixture: tracked closest point equals the bracketed search; wrench toward the path."""

from __future__ import annotations

import numpy as np

import se3
from services.controller.configs import D_VF_EQ25, K_VF_EQ25
from services.controller.virtual_fixture import VirtualFixture
from services.metrics import constraint_line_from_screw


def _helix() -> se3.ConstraintLine:
    T0 = se3.pose_from_pq([0.5, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0])
    return constraint_line_from_screw(T0, [0, 0, -1.0], [0.5, 0.077, 0.3], 0.15 / (2 * np.pi))


def test_tracked_alpha_follows_the_bracketed_search_over_two_turns() -> None:
    line = _helix()
    vf = VirtualFixture(K_VF_EQ25, D_VF_EQ25, search_period=10_000)  # tracking only
    rng = np.random.default_rng(0)
    alphas = np.linspace(0.0, 4 * np.pi / np.linalg.norm(line.line[3:]), 4000)  # 2 turns
    ref = 0.0
    for a in alphas:
        T = line.pose_at(a) @ se3.exp(np.concatenate([rng.normal(0, 0.0002, 3), np.zeros(3)]))
        line_copy = se3.ConstraintLine(line.T0.copy(), line.line.copy(), line.lambda_bar, line.rho)
        pt = vf.closest(line_copy, T)  # a new (equal) object per call: tracking kept
        ref = line.closest_alpha(T[:3, 3], ref, 0.2)
        d_tracked = np.linalg.norm(pt.T_base_path[:3, 3] - T[:3, 3])
        d_ref = np.linalg.norm(line.pose_at(ref)[:3, 3] - T[:3, 3])
        assert d_tracked < d_ref + 1e-6, (a, d_tracked, d_ref)
        assert abs(pt.alpha - ref) < 1e-2, (a, pt.alpha, ref)
    assert pt.alpha > 0.9 * alphas[-1]  # followed both turns, no jump to another minimum


def test_wrench_pulls_toward_the_path_and_damps_only_off_path_motion() -> None:
    line = _helix()
    vf = VirtualFixture(K_VF_EQ25, D_VF_EQ25)
    on = line.pose_at(0.3)
    off = on.copy()
    off[:3, 3] += np.array([0.004, -0.003, 0.0])
    F = vf.wrench(line, off, np.zeros(6))
    f_world = off[:3, :3] @ F[:3]
    pt = vf.closest(line, off)
    tangent_world = pt.T_base_path[:3, :3] @ pt.tangent_body[:3]
    assert f_world @ (on[:3, 3] - off[:3, 3]) > 0  # toward the path
    t_hat = tangent_world / np.linalg.norm(tangent_world)
    assert abs(f_world @ t_hat) < 1e-5 * np.linalg.norm(f_world)  # not along it
    np.testing.assert_allclose(  # K_vf times the offset to the closest point
        f_world, K_VF_EQ25[0] * (pt.T_base_path[:3, 3] - off[:3, 3]), rtol=1e-2
    )
    vf.reset()
    tangent = se3.dexp(-line.lambda_at(np.float64(0.3))) @ line.line
    F_along = vf.wrench(line, on, 0.1 * tangent)
    np.testing.assert_allclose(F_along, 0.0, atol=1e-6)  # moving along the path: no force
    vf.reset()
    F_across = vf.wrench(line, on, np.array([0.0, 0.0, 0.1, 0, 0, 0]))
    assert np.linalg.norm(F_across) > 1.0
