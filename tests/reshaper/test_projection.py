"""Projection filter properties (eqs. 14-16, 18) and branch tracking beyond 180 degrees."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.metrics import path_deviation
from services.reshaper import Mode, OperatorInput, ReshapedSetpoint, Reshaper, ReshaperConfig

DT = 0.02  # [s] 50 Hz


def _perturbed(T: np.ndarray, rng: np.random.Generator, pos: float, rot: float) -> np.ndarray:
    return T @ se3.exp(np.concatenate([rng.normal(scale=pos, size=3),
                                       rng.normal(scale=rot, size=3)]))


def _check_output(out: ReshapedSetpoint | None) -> ReshapedSetpoint:
    assert out is not None
    for a in (out.T_des, out.T0, out.lambda_des):
        assert np.all(np.isfinite(a))
    assert np.isfinite(out.alpha) and np.isfinite(out.alpha_local)
    assert se3.is_rigid_transform(out.T_des, 1e-9) and se3.is_rigid_transform(out.T0, 1e-9)
    np.testing.assert_allclose(se3.log(se3.inverse(out.T0) @ out.T_des), out.lambda_des,
                               atol=1e-9)
    return out


def _oracle_projection(line: se3.ConstraintLine, T_cmd: np.ndarray) -> np.ndarray:
    """Eqs. 14-16 written out with the metric W (independent of ConstraintLine.project)."""
    W = np.diag([1 / line.rho**2] * 3 + [1.0] * 3)
    l = line.line
    P = np.outer(l, l) @ W / (l @ W @ l)
    lam = se3.log(se3.inverse(line.T0) @ T_cmd)
    lam_proj = P @ lam + (np.eye(6) - P) @ line.lambda_bar
    return line.T0 @ se3.exp(lam_proj)


def _project_once(line: se3.ConstraintLine, T_cmd: np.ndarray) -> ReshapedSetpoint:
    return _check_output(Reshaper().update(0.0, OperatorInput(T_cmd, True, True, 1), line))


def _random_commands(line: se3.ConstraintLine, seed: int, n: int) -> list[np.ndarray]:
    """Random commands near the path (|alpha| within +-60 deg of rotation) and far off it."""
    rng = np.random.default_rng(seed)
    speed = float(np.linalg.norm(line.line[3:]))  # rad per unit alpha
    a_max = 1.0 if speed < 1e-9 else np.deg2rad(60) / speed
    out = []
    for k in range(n):
        scale = (0.02, 0.2) if k % 2 else (0.3, 1.0)
        out.append(_perturbed(line.pose_at(rng.uniform(-a_max, a_max)), rng, *scale))
    return out


def test_projection_is_eqs_14_to_16_and_lies_on_the_line(line: se3.ConstraintLine) -> None:
    on_source = 0
    for T_cmd in _random_commands(line, seed=1, n=40):
        out = _project_once(line, T_cmd)
        assert out.mode is Mode.CONSTRAINED and not out.blending and not out.holding
        used = out.line
        assert used is not None
        if used is line:  # else: a far command was anchored on the line nearer to it
            on_source += 1
            assert out.alpha == out.alpha_local
        elif np.allclose(line.lambda_perp, 0.0):  # re-anchoring is exact on such lines
            np.testing.assert_allclose(used.T0, line.pose_at(out.alpha - out.alpha_local),
                                       atol=1e-9)
        np.testing.assert_allclose(out.T_des, _oracle_projection(used, T_cmd), atol=1e-9)
        # On the line, in the Lie algebra (eq. 15) and in the group (eq. 16).
        np.testing.assert_allclose(out.lambda_des, used.lambda_at(out.alpha_local), atol=1e-12)
        np.testing.assert_allclose(out.T_des, used.pose_at(out.alpha_local), atol=1e-12)
        # The command's component along the line (rho metric) is preserved.
        assert out.alpha_local == pytest.approx(
            float(used.alpha_of(used.lambda_of_pose(T_cmd))), abs=1e-12)
    assert on_source >= 20  # the near commands (every other one) need no re-anchor


def test_projection_is_idempotent(line: se3.ConstraintLine) -> None:
    for T_cmd in _random_commands(line, seed=2, n=20):
        r = Reshaper()
        once = _check_output(r.update(0.0, OperatorInput(T_cmd, True, True, 1), line))
        twice = _check_output(r.update(DT, OperatorInput(once.T_des, True, True, 2), line))
        assert twice.line is once.line and not twice.blending
        np.testing.assert_allclose(twice.T_des, once.T_des, atol=1e-9)
        assert twice.alpha == pytest.approx(once.alpha, abs=1e-9)


def test_projection_corners(line: se3.ConstraintLine) -> None:
    axis_perp = np.cross(line.line[3:] + [1e-3, 0, 0], [0.3, 0.5, -0.2])
    axis_perp /= np.linalg.norm(axis_perp)
    corners = [
        line.T0,  # exactly at the anchor
        line.T0 @ se3.exp(np.full(6, 1e-9)),  # near identity
        line.T0 @ se3.exp(np.concatenate([[0, 0, 0], (np.pi - 1e-6) * axis_perp])),  # near pi
        line.T0 @ se3.exp(np.array([2.0, -1.5, 1.0, 0.0, 0.0, 0.0])),  # 2.7 m away
        line.pose_at(1e-7),
    ]
    for T_cmd in corners:
        out = _project_once(line, T_cmd)
        assert out.line is not None
        np.testing.assert_allclose(out.lambda_des, out.line.lambda_at(out.alpha_local),
                                   atol=1e-9)
    # Metric corners: rho very small (rotation-dominated) and very large (position-dominated).
    for rho in (1e-3, 10.0):
        scaled = se3.ConstraintLine(line.T0, line.line, line.lambda_bar, rho)
        for T_cmd in _random_commands(scaled, seed=3, n=6):
            out = _project_once(scaled, T_cmd)
            assert out.line is not None and out.line.rho == rho
            np.testing.assert_allclose(out.lambda_des, out.line.lambda_at(out.alpha_local),
                                       atol=1e-9)
            assert np.linalg.norm(out.lambda_des[3:]) <= ReshaperConfig().reanchor_angle + 1e-9
            if out.line is scaled:
                np.testing.assert_allclose(out.T_des, _oracle_projection(scaled, T_cmd),
                                           atol=1e-8)


def test_passthrough_without_constraint_or_when_unconstrained_is_asked(
    lines: dict[str, se3.ConstraintLine],
) -> None:
    rng = np.random.default_rng(4)
    for constraint, constrained in ((None, True), (None, False), (lines["door_r30"], False)):
        r = Reshaper()
        for k in range(20):
            T_cmd = _perturbed(lines["door_r30"].T0, rng, 0.2, 1.0)
            out = _check_output(r.update(k * DT, OperatorInput(T_cmd, constrained, True, k),
                                         constraint))
            assert out.mode is Mode.PASSTHROUGH and out.line is None and out.alpha == 0.0
            np.testing.assert_allclose(out.T_des, T_cmd, atol=1e-12)
            assert np.linalg.norm(out.lambda_des[3:]) <= ReshaperConfig().reanchor_angle + 1e-9


def _turn(
    line: se3.ConstraintLine, degrees: float, off_path: bool, seed: int = 5
) -> tuple[list[ReshapedSetpoint], np.ndarray, list[np.ndarray]]:
    """Drive the reshaper along `degrees` of the line's rotation at 50 Hz, 2 deg per update."""
    speed = float(np.linalg.norm(line.line[3:]))  # rad per unit alpha
    steps = int(round(degrees / 2.0))
    alphas_true = np.deg2rad(np.linspace(0.0, degrees, steps + 1)) / speed
    rng = np.random.default_rng(seed)
    r = Reshaper()
    outs, cmds = [], []
    for k, a in enumerate(alphas_true):
        T = line.pose_at(a)
        T_cmd = _perturbed(T, rng, 0.01, np.deg2rad(5)) if off_path else T
        cmds.append(T_cmd)
        outs.append(_check_output(r.update(k * DT, OperatorInput(T_cmd, True, True, k), line)))
    return outs, alphas_true, cmds


@pytest.mark.parametrize("degrees", [200.0, 720.0])
def test_turning_beyond_half_a_turn_along_the_path(
    turning_line: se3.ConstraintLine, degrees: float
) -> None:
    outs, alphas_true, cmds = _turn(turning_line, degrees, off_path=False)
    reanchor = ReshaperConfig().reanchor_angle
    speed = float(np.linalg.norm(turning_line.line[3:]))  # rad per unit alpha
    for out, a, T_cmd in zip(outs, alphas_true, cmds, strict=True):
        assert not out.blending and out.mode is Mode.CONSTRAINED
        np.testing.assert_allclose(out.T_des, T_cmd, atol=1e-9)  # on-path command kept
        assert out.alpha == pytest.approx(a, abs=1e-9)  # continuous over the turns
        assert np.linalg.norm(out.lambda_des[3:]) <= reanchor + 1e-9  # principal branch
        # The rotation in lambda_des is the turn from the anchor in use to the command,
        # recomputed here from the rotation matrices (trace formula) and from the turn the
        # test drove: on this line (lam_bar = 0) the anchor sits at the path point
        # alpha - alpha_local, so the angle is |alpha_local| * speed, re-anchored or not.
        R_rel = out.T0[:3, :3].T @ T_cmd[:3, :3]
        angle = float(np.arccos(np.clip((np.trace(R_rel) - 1.0) / 2.0, -1.0, 1.0)))
        assert np.linalg.norm(out.lambda_des[3:]) == pytest.approx(angle, abs=1e-7)
        assert angle == pytest.approx(abs(out.alpha_local) * speed, abs=1e-7)
        np.testing.assert_allclose(out.T0, turning_line.pose_at(out.alpha - out.alpha_local),
                                   atol=1e-9)
    for a, b in zip(outs, outs[1:], strict=False):  # velocity on the line, also at re-anchors
        assert b.line is not None
        np.testing.assert_allclose(b.lambda_dot_des, (b.alpha - a.alpha) / DT * b.line.line,
                                   atol=1e-7)
    anchors = 1 + sum(o.anchor_changed for o in outs[1:])
    assert anchors >= int(degrees // np.rad2deg(reanchor))
    # The naive projection on the original anchor flips branch: this test can fail.
    naive = float(turning_line.alpha_of(turning_line.lambda_of_pose(cmds[-1])))
    assert abs(naive - alphas_true[-1]) * speed > np.pi / 2  # e.g. 200 -> -160 degrees


@pytest.mark.parametrize("degrees", [200.0, 720.0])
def test_turning_beyond_half_a_turn_off_the_path(
    turning_line: se3.ConstraintLine, degrees: float
) -> None:
    outs, alphas_true, _ = _turn(turning_line, degrees, off_path=True)
    speed = float(np.linalg.norm(turning_line.line[3:]))
    alphas = np.array([o.alpha for o in outs])
    # The projection of a command 1 cm / 5 deg off the path stays near its path point
    # (a branch flip would put it ~360 degrees or the far end of the turn away).
    err = np.abs(alphas - alphas_true) * speed
    assert err.max() < np.deg2rad(25)
    # Off-path commands project slightly differently from a new anchor: that step is blended
    # along the line (some updates are blending), so the setpoint never leaves the path.
    assert 0 < sum(o.blending for o in outs) < len(outs) // 2
    for out in outs:
        assert out.on_line
        # Exactly on the ground-truth path at the continuous alpha (the source line).
        np.testing.assert_allclose(out.T_des, turning_line.pose_at(out.alpha), atol=1e-9)
        assert np.linalg.norm(out.lambda_des[3:]) <= ReshaperConfig().reanchor_angle + 0.1
    positions = np.array([o.T_des[:3, 3] for o in outs])
    assert path_deviation(turning_line, positions).max_mm < 1e-6


def _step(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    return (float(np.linalg.norm(b[:3, 3] - a[:3, 3])),
            float(se3.rotation_angle(a[:3, :3].T @ b[:3, :3])))


@pytest.mark.parametrize("name", ["door_r30", "valve_r77_h3", "identified_valve"])
def test_reanchor_blend_adds_bounded_speed(lines: dict[str, se3.ConstraintLine],
                                           name: str) -> None:
    """Each step is at most the projected command's own step (on the anchor in force before
    or after) plus the hand-over speed limit (5 % slack: the blend is timed on the chord)."""
    cfg = ReshaperConfig()
    outs, _, cmds = _turn(lines[name], 720.0, off_path=True)
    assert sum(o.blending for o in outs) > 10
    for a, b, ca, cb in zip(outs, outs[1:], cmds, cmds[1:], strict=False):
        assert a.line is not None and b.line is not None
        own = [_step(L.project_pose(ca), L.project_pose(cb)) for L in (a.line, b.line)]
        dp, dth = _step(a.T_des, b.T_des)
        assert dp <= max(o[0] for o in own) + 1.05 * cfg.handover_linear_speed * DT + 1e-9
        assert dth <= max(o[1] for o in own) + 1.05 * cfg.handover_angular_speed * DT + 1e-9


def test_identified_line_with_offset_turns_twice_without_jumps(
    lines: dict[str, se3.ConstraintLine],
) -> None:
    line = lines["identified_valve"]
    outs, _, _ = _turn(line, 720.0, off_path=True)
    alphas = np.array([o.alpha for o in outs])
    speed = float(np.linalg.norm(line.line[3:]))
    assert np.max(np.abs(np.diff(alphas))) * speed < np.deg2rad(30)  # no branch flip
    assert alphas[-1] * speed == pytest.approx(4 * np.pi, abs=np.deg2rad(25))
    steps = [np.linalg.norm(b.T_des[:3, 3] - a.T_des[:3, 3]) for a, b in zip(outs, outs[1:],
                                                                                strict=False)]
    # Noisy commands (1 cm, 5 deg) jitter the projection by ~2 cm; a branch flip of this
    # valve (pitch 3 cm/rad) would jump ~19 cm.
    assert max(steps) < 0.05
    for out in outs:
        assert out.on_line  # re-anchoring blends along the line, even with lam_perp != 0
        assert np.linalg.norm(out.lambda_des[3:]) < np.pi - 0.5


def test_random_session_keeps_every_invariant(lines: dict[str, se3.ConstraintLine]) -> None:
    """Seeded random session: constraints come, change and go, the mode and enable toggle,
    commands wander along the line with noise, jump, and fall silent."""
    rng = np.random.default_rng(11)
    cfg = ReshaperConfig()
    choices = [None, lines["door_r30"], lines["valve_r77_h3"], lines["identified_valve"],
               lines["prismatic"]]
    r = Reshaper(cfg)
    r.seed(lines["door_r30"].T0, 0.0)
    constraint, constrained, enable, silent_until = choices[1], True, True, -1.0
    walk, seq = 0.0, 0
    prev: ReshapedSetpoint | None = None
    T_in_force: np.ndarray | None = None  # the last accepted command pose
    counts = {"on_line": 0, "passthrough": 0, "holding": 0, "blending": 0}
    for k in range(1, 1501):
        t = k * DT
        if rng.random() < 0.01:
            constraint = choices[int(rng.integers(len(choices)))]
        if rng.random() < (0.005 if constrained else 0.05):
            constrained = not constrained
        if rng.random() < (0.005 if enable else 0.1):
            enable = not enable
        if rng.random() < 0.005:
            silent_until = t + rng.uniform(0.1, 0.6)
        walk += rng.normal(scale=0.05)
        path = constraint or lines["door_r30"]
        T_cmd = _perturbed(path.pose_at(walk), rng, 0.005, 0.05)
        if rng.random() < 0.01:
            T_cmd = _perturbed(T_cmd, rng, 0.1, 0.5)  # a jump
        cmd = None
        if t >= silent_until:
            seq += 1
            cmd = OperatorInput(T_cmd, constrained, enable, seq)
            T_in_force = T_cmd
        out = _check_output(r.update(t, cmd, constraint))
        assert np.linalg.norm(out.lambda_des[3:]) < np.pi - 0.5
        if out.holding:
            counts["holding"] += 1
            assert prev is not None
            np.testing.assert_array_equal(out.T_des, prev.T_des)
        elif out.blending:
            counts["blending"] += 1
            if out.on_line:
                assert out.line is not None
                np.testing.assert_allclose(out.lambda_des,
                                           out.line.lambda_at(out.alpha_local), atol=1e-12)
        elif out.mode is Mode.PASSTHROUGH:
            counts["passthrough"] += 1
            assert T_in_force is not None
            np.testing.assert_allclose(out.T_des, T_in_force, atol=1e-12)
        else:
            counts["on_line"] += 1
            assert out.on_line
            used = out.line
            assert used is not None and T_in_force is not None
            np.testing.assert_allclose(out.lambda_des, used.lambda_at(out.alpha_local),
                                       atol=1e-12)
            along = float(used.alpha_of(used.lambda_of_pose(T_in_force)))
            if along != pytest.approx(out.alpha_local, abs=1e-9):
                # Only a command too far off the path to project within reanchor_angle.
                assert float(used.rotation_at(along)) > cfg.reanchor_angle
        if prev is not None:
            assert out.answers_seq >= prev.answers_seq
        prev = out
    assert min(counts.values()) > 20, counts
