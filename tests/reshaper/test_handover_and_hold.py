"""Hand-over without setpoint jumps, hold on silence / enable release, input checks."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

import se3
from services.reshaper import (
    Mode,
    OperatorInput,
    ReshapedSetpoint,
    Reshaper,
    ReshaperConfig,
    ReshaperError,
)

DT = 0.02  # [s] 50 Hz
TOL = 1e-9


def _step(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(position step [m], rotation step [rad]) between two poses."""
    return (float(np.linalg.norm(b[:3, 3] - a[:3, 3])),
            float(se3.rotation_angle(a[:3, :3].T @ b[:3, :3])))


def _offset(T: np.ndarray, dp: float, dth: float) -> np.ndarray:
    return T @ se3.exp(np.array([dp, -dp, 0.5 * dp, dth, 0.5 * dth, -dth]))


Scenario = Callable[[float], tuple[OperatorInput | None, se3.ConstraintLine | None]]


def _scenario(lines: dict[str, se3.ConstraintLine], moving: bool) -> Scenario:
    """Every hand-over event in one run: constraint arrives / changes, mode toggles, enable
    released while the command jumps, commands stop and resume elsewhere, bridge-stale."""
    door, valve = lines["door_r30"], lines["valve_r77_h3"]

    def at(t: float) -> tuple[OperatorInput | None, se3.ConstraintLine | None]:
        wobble = 0.01 * math.sin(2.0 * t) if moving else 0.0
        base = door.pose_at(0.4 * math.sin(0.5 * t)) if moving else door.pose_at(0.2)
        T = _offset(base, 0.04 + wobble, 0.3 + 5 * wobble)
        if t >= 6.0:
            T = _offset(T, 0.1, 0.4)  # jumps while enable is released
        if t >= 9.0:
            T = _offset(T, -0.08, -0.5)  # moved while the commands were silent
        constraint = None if t < 1.0 else (door if t < 2.5 else valve)
        constrained = not 4.0 <= t < 5.0
        enable = not 6.0 <= t < 6.5
        seq = int(round(t / DT))
        if 8.0 <= t < 9.0:
            return None, constraint
        return OperatorInput(T, constrained, enable, seq, stale=9.2 <= t < 9.4), constraint

    return at


def _run(config: ReshaperConfig, scenario: Scenario, seed_pose: np.ndarray,
         t_end: float = 12.0) -> list[tuple[float, ReshapedSetpoint, OperatorInput | None]]:
    r = Reshaper(config)
    r.seed(seed_pose, 0.0)
    out = []
    for k in range(1, int(round(t_end / DT)) + 1):
        t = k * DT
        cmd, constraint = scenario(t)
        sp = r.update(t, cmd, constraint)
        assert sp is not None
        out.append((t, sp, cmd))
    return out


def test_no_setpoint_jump_at_any_hand_over_with_a_still_operator(
    lines: dict[str, se3.ConstraintLine],
) -> None:
    cfg = ReshaperConfig()
    seed_pose = _offset(lines["door_r30"].T0, 0.03, -0.2)  # robot not at the command
    run = _run(cfg, _scenario(lines, moving=False), seed_pose)
    prev = seed_pose
    worst = [0.0, 0.0]
    for _, sp, _ in run:
        dp, dth = _step(prev, sp.T_des)
        worst = [max(worst[0], dp), max(worst[1], dth)]
        assert dp <= cfg.handover_linear_speed * DT + TOL
        assert dth <= cfg.handover_angular_speed * DT + TOL
        prev = sp.T_des
    assert worst[0] > 0.5 * cfg.handover_linear_speed * DT  # the limit was actually active
    # Every event was handed over, and every hand-over ended on its target.
    by_t = {round(t / DT): sp for t, sp, _ in run}
    for t_event in (1.0, 2.5, 4.0, 5.0, 6.5, 9.0, 9.4):
        assert by_t[round(t_event / DT)].blending or by_t[round(t_event / DT) + 1].blending
    final = run[-1][1]
    assert not final.blending and final.mode is Mode.CONSTRAINED
    last_cmd = run[-1][2]
    assert final.line is not None and last_cmd is not None
    np.testing.assert_allclose(final.T_des, final.line.project_pose(last_cmd.T_cmd), atol=1e-9)


def test_the_same_events_without_hand_over_jump(lines: dict[str, se3.ConstraintLine]) -> None:
    """Control experiment: the step test above can fail."""
    cfg = ReshaperConfig(handover_min_time=0.0, handover_linear_speed=math.inf,
                         handover_angular_speed=math.inf)
    run = _run(cfg, _scenario(lines, moving=False), lines["door_r30"].T0)
    steps = [_step(a.T_des, b.T_des)[0] for (_, a, _), (_, b, _) in zip(run, run[1:],
                                                                           strict=False)]
    assert max(steps) > 0.02


def _target(line: se3.ConstraintLine | None, T_cmd: np.ndarray) -> np.ndarray:
    return T_cmd if line is None else line.project_pose(T_cmd)


def test_no_setpoint_jump_with_a_moving_operator(lines: dict[str, se3.ConstraintLine]) -> None:
    """Each step is at most the target's own step (on the line in force before or after)
    plus the hand-over's speed limit."""
    cfg = ReshaperConfig()
    run = _run(cfg, _scenario(lines, moving=True), lines["door_r30"].pose_at(0.0))
    for (_, a, cmd_a), (_, b, cmd_b) in zip(run, run[1:], strict=False):
        if cmd_a is None or cmd_b is None or b.holding or a.holding:
            assert b.holding or _step(a.T_des, b.T_des)[0] <= cfg.handover_linear_speed * DT
            continue
        candidates = [_step(_target(line, cmd_a.T_cmd), _target(line, cmd_b.T_cmd))
                      for line in (a.line, b.line)]
        dp, dth = _step(a.T_des, b.T_des)
        assert dp <= max(c[0] for c in candidates) + cfg.handover_linear_speed * DT + TOL
        assert dth <= max(c[1] for c in candidates) + cfg.handover_angular_speed * DT + TOL


def test_hold_when_enable_is_released_and_when_commands_stop(
    lines: dict[str, se3.ConstraintLine],
) -> None:
    line = lines["valve_r77_h3"]
    cfg = ReshaperConfig(stale_after=0.2)
    r = Reshaper(cfg)
    assert r.update(0.0, None, line) is None  # nothing to hold yet, never seeded
    first = r.update(0.0, OperatorInput(line.pose_at(0.3), True, True, 1), line)
    assert first is not None and not first.holding and first.answers_seq == 1
    # Same command, no newer seq: fresh until stale_after, then stale hold.
    at_limit = r.update(0.2, None, line)
    assert at_limit is not None and not at_limit.holding
    stale = r.update(0.21, None, line)
    assert stale is not None and stale.holding and stale.stale
    np.testing.assert_array_equal(stale.T_des, first.T_des)
    np.testing.assert_array_equal(stale.lambda_des, first.lambda_des)
    assert not np.any(stale.lambda_dot_des)  # a hold commands no velocity
    # An older seq is ignored: still stale.
    old = r.update(0.22, OperatorInput(line.pose_at(0.5), True, True, 0), line)
    assert old is not None and old.holding and old.answers_seq == 1
    # Enable released with fresh commands: hold, not stale, whatever the command does.
    released = r.update(0.24, OperatorInput(line.pose_at(2.0), True, False, 2), line)
    assert released is not None and released.holding and not released.stale
    np.testing.assert_array_equal(released.T_des, first.T_des)
    # Bridge says stale: hold and stale.
    flagged = r.update(0.26, OperatorInput(line.pose_at(2.0), True, True, 3, stale=True), line)
    assert flagged is not None and flagged.holding and flagged.stale
    # Resume: blend from the held setpoint, no jump.
    resumed = r.update(0.28, OperatorInput(line.pose_at(2.0), True, True, 4), line)
    assert resumed is not None and resumed.blending and not resumed.holding
    dp, dth = _step(first.T_des, resumed.T_des)
    assert dp <= cfg.handover_linear_speed * DT + TOL
    assert dth <= cfg.handover_angular_speed * DT + TOL


def test_invalid_inputs_are_rejected_with_context(lines: dict[str, se3.ConstraintLine]) -> None:
    line = lines["door_r30"]
    r = Reshaper()
    bad = line.T0.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ReshaperError, match="seq 7"):
        r.update(0.0, OperatorInput(bad, True, True, 7), line)
    sheared = line.T0.copy()
    sheared[:3, :3] *= 1.1
    with pytest.raises(ReshaperError, match="rigid"):
        r.update(0.0, OperatorInput(sheared, True, True, 8), line)
    r.update(1.0, OperatorInput(line.T0, True, True, 9), line)
    with pytest.raises(ReshaperError, match="backwards"):
        r.update(0.5, None, line)
    with pytest.raises(ReshaperError, match="finite"):
        r.update(math.nan, None, line)


@pytest.mark.parametrize(
    "kwargs",
    [{"stale_after": 0.0}, {"reanchor_angle": 3.0}, {"reanchor_angle": 0.0},
     {"handover_min_time": -1.0}, {"handover_linear_speed": 0.0},
     {"handover_angular_speed": -1.0}],
)
def test_config_rejects_nonsense(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ReshaperConfig(**kwargs)


def test_seed_restarts_the_command_sequence(lines: dict[str, se3.ConstraintLine]) -> None:
    line = lines["door_r30"]
    r = Reshaper()
    r.update(0.0, OperatorInput(line.pose_at(0.1), True, True, 100), line)
    ignored = r.update(0.02, OperatorInput(line.pose_at(0.2), True, True, 1), line)
    assert ignored is not None and ignored.answers_seq == 100
    held = r.seed(line.pose_at(0.1), 0.04)
    assert held.holding and held.answers_seq == -1
    again = r.update(0.06, OperatorInput(line.pose_at(0.2), True, True, 1), line)
    assert again is not None and again.answers_seq == 1 and not again.holding


@pytest.mark.parametrize("cause", ["silence", "bridge_stale", "enable_released"])
def test_a_hold_holds_the_measured_pose_where_it_begins(
    lines: dict[str, se3.ConstraintLine], cause: str
) -> None:
    """The hold rule (the controller's too): a hold that begins with a measured TCP pose given
    holds THAT pose, not the last setpoint the arm lags behind; it stays there (later
    measured poses do not move it), and resuming blends in from it (bounded speed)."""
    line = lines["door_r30"]
    cfg = ReshaperConfig(stale_after=0.2)
    r = Reshaper(cfg)
    sp = None
    for k in range(10):  # the operator moves along the door
        sp = r.update(k * DT, OperatorInput(line.pose_at(0.02 * k), True, True, k), line)
    assert sp is not None and not sp.holding and sp.on_line
    lagging = line.pose_at(0.02 * 9 - 0.05)  # the arm, a bit behind its setpoint
    t = 9 * DT
    if cause == "silence":
        t += 0.25
        held = r.update(t, None, line, measured=lagging)
    elif cause == "bridge_stale":
        t += DT
        held = r.update(t, OperatorInput(sp.T_des, True, True, 10, stale=True), line,
                        measured=lagging)
    else:
        t += DT
        held = r.update(t, OperatorInput(line.pose_at(0.5), True, False, 10), line,
                        measured=lagging)
    assert held is not None and held.holding and held.stale == (cause != "enable_released")
    np.testing.assert_array_equal(held.T_des, lagging)
    np.testing.assert_allclose(se3.exp(held.lambda_des), se3.inverse(held.T0) @ lagging,
                               atol=1e-12)
    assert not np.any(held.lambda_dot_des)
    later = r.update(t + DT, None, line, measured=line.pose_at(0.3))  # still holding
    assert later is not None and later.holding
    np.testing.assert_array_equal(later.T_des, lagging)
    resumed = r.update(t + 2 * DT, OperatorInput(line.pose_at(0.4), True, True, 20), line,
                       measured=lagging)
    assert resumed is not None and not resumed.holding and resumed.blending
    dp, dth = _step(lagging, resumed.T_des)
    assert dp <= cfg.handover_linear_speed * DT + TOL
    assert dth <= cfg.handover_angular_speed * DT + TOL
