"""Tasks and the emulated operator core (simulated time, seeded)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.operator_bridge.emulated_operator import (
    CAREFUL,
    CARELESS,
    PERFECT,
    EmulatedOperator,
    OperatorProfile,
    Phase,
    min_jerk,
)
from services.operator_bridge.tasks import (
    TaskError,
    TaskKind,
    TaskParams,
    door_task,
    drawer_task,
    paper_table1_tasks,
    valve_task,
)

T0 = np.eye(4)
T0[:3, :3] = Rotation.from_euler("x", 180, degrees=True).as_matrix()
T0[:3, 3] = (0.55, 0.0, 0.35)
DT = 0.02


def run(op: EmulatedOperator, t_end: float | None = None):
    out, k = [], 0
    while True:
        s = op.step(k * DT)
        out.append(s)
        k += 1
        if (t_end is None and op.finished) or (t_end is not None and k * DT > t_end):
            return out


def radial_axial_error(task: TaskParams, p: np.ndarray) -> tuple[float, float]:
    """Oracle for revolute tasks: distance off the hinge circle (radial, axial) [m]."""
    assert task.point is not None and task.radius is not None
    d = p - task.point
    axial = d @ task.axis
    d0 = task.T_start[:3, 3] - task.point
    radial = abs(float(np.linalg.norm(d - axial * task.axis)) - task.radius)
    return radial, abs(float(axial - d0 @ task.axis))


def test_task_kinds_geometry_and_validation() -> None:
    drawer, door, valve = drawer_task(T0), door_task(T0, radius=0.3), valve_task(T0, pitch=0.03)
    assert (drawer.kind, door.kind, valve.kind) == (
        TaskKind.PRISMATIC, TaskKind.REVOLUTE, TaskKind.HELICAL
    )
    np.testing.assert_allclose(drawer.pose_at(0.2)[:3, 3], T0[:3, 3] + (-0.2, 0, 0))
    assert door.radius == pytest.approx(0.3)
    # door: handle stays on its circle and turns with the door
    T = door.pose_at(math.radians(50))
    assert radial_axial_error(door, T[:3, 3]) == pytest.approx((0, 0), abs=1e-12)
    expected_R = Rotation.from_euler("z", 50, degrees=True).as_matrix() @ T0[:3, :3]
    np.testing.assert_allclose(T[:3, :3], expected_R, atol=1e-12)
    # valve: advance h per radian along the axis (-z), more than half a turn
    T = valve.pose_at(4.0)
    assert (T[:3, 3] - T0[:3, 3]) @ valve.axis == pytest.approx(0.03 * 4.0, abs=1e-12)
    assert valve.travel > math.pi
    with pytest.raises(TaskError, match="unit"):
        replace(door, axis=np.array([0.0, 0.0, 2.0]))
    with pytest.raises(TaskError, match="pitch"):
        replace(drawer, pitch=0.1)
    with pytest.raises(TaskError, match="travel"):
        replace(door, travel=-1.0)


def test_constraint_line_is_the_task_path() -> None:
    for task in paper_table1_tasks(T0):
        line = task.constraint_line()
        # the same curve: every path pose at theta has a line parameter reproducing it
        theta = 0.3 * task.travel if task.kind is TaskKind.PRISMATIC else 0.5
        T = task.pose_at(theta)
        alpha = line.alpha_of(line.lambda_of_pose(T))
        np.testing.assert_allclose(line.pose_at(alpha), T, atol=1e-9)


def test_paper_table1_has_eight_constraints() -> None:
    tasks = paper_table1_tasks(T0)
    assert [t.kind for t in tasks].count(TaskKind.HELICAL) == 4
    assert [round(t.radius or 0, 3) for t in tasks[1:4]] == [0.25, 0.3, 0.35]
    # the paper's printed h read as lead per revolution (cm/rev), like the simulator's scenes
    assert {(round(t.radius or 0, 3), round(2 * np.pi * t.pitch, 6)) for t in tasks[4:]} == {
        (0.077, 0.03), (0.077, 0.15), (0.105, 0.03), (0.105, 0.15)
    }


@pytest.mark.parametrize("make", [drawer_task, door_task, valve_task])
def test_perfect_operator_stays_on_the_path_and_completes(make) -> None:
    task = make(T0)
    op = EmulatedOperator(task, PERFECT, seed=1)
    samples = run(op)
    assert samples[0].phase is Phase.LEAD_IN and samples[-1].phase is Phase.DONE
    assert samples[-1].theta == pytest.approx(task.travel)
    thetas = [s.theta for s in samples]
    assert all(b >= a for a, b in zip(thetas, thetas[1:], strict=False))
    for s in samples[:: 10]:
        np.testing.assert_allclose(s.T_base_tcp, task.pose_at(s.theta), atol=1e-12)
    assert all(s.buttons.enable and not s.buttons.clutch for s in samples)
    moving = [s.t for s in samples if s.phase is Phase.MOVING]
    assert moving[-1] - moving[0] == pytest.approx(task.duration, abs=2 * DT)


def test_min_jerk_endpoints() -> None:
    assert (min_jerk(-1.0), min_jerk(0.0), min_jerk(0.5), min_jerk(1.0), min_jerk(2.0)) == (
        0.0, 0.0, 0.5, 1.0, 1.0
    )


def test_straight_chord_cuts_the_door_arc_by_the_sagitta() -> None:
    task = door_task(T0, radius=0.3, travel=math.radians(80))
    op = EmulatedOperator(task, OperatorProfile(chord_blend=1.0, chord_segments=1), seed=0)
    T = op.intended_pose(task.travel / 2)
    chord_mid = 0.5 * (T0[:3, 3] + task.pose_at(task.travel)[:3, 3])
    np.testing.assert_allclose(T[:3, 3], chord_mid, atol=1e-12)
    radial, _ = radial_axial_error(task, T[:3, 3])
    assert radial == pytest.approx(0.3 * (1 - math.cos(math.radians(40))), rel=1e-9)


def test_tremor_lies_in_the_8_to_12_hz_band() -> None:
    profile = OperatorProfile(tremor_position=0.001, lead_in=20.0)
    op = EmulatedOperator(door_task(T0), profile, seed=3)
    dt = 0.002
    p = np.array([op.step(k * dt).T_base_tcp[:3, 3] for k in range(5000)]) - T0[:3, 3]
    window = np.hanning(len(p))[:, None]
    power = (np.abs(np.fft.rfft((p - p.mean(axis=0)) * window, axis=0)) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(len(p), dt)
    band = (freqs >= 7.8) & (freqs <= 12.2)  # 8-12 Hz plus the Hann main lobe (0.2 Hz)
    assert power[band].sum() > 0.999 * power.sum()
    assert 0.0005 < np.abs(p).max() < 0.003 * 3


def test_drift_grows_linearly_and_seed_decides() -> None:
    profile = OperatorProfile(drift_speed=0.002, lead_in=100.0)
    a = EmulatedOperator(drawer_task(T0), profile, seed=4)
    samples = [a.step(k * 0.1) for k in range(101)]
    d = samples[-1].T_base_tcp[:3, 3] - T0[:3, 3]
    assert np.linalg.norm(d) == pytest.approx(0.002 * 10.0)
    b = EmulatedOperator(drawer_task(T0), profile, seed=4)
    c = EmulatedOperator(drawer_task(T0), profile, seed=5)
    b_last = [b.step(k * 0.1) for k in range(101)][-1]
    c_last = [c.step(k * 0.1) for k in range(101)][-1]
    np.testing.assert_array_equal(b_last.T_base_tcp, samples[-1].T_base_tcp)  # same seed
    assert not np.allclose(c_last.T_base_tcp, samples[-1].T_base_tcp)  # another seed


def test_orientation_lags_and_falls_short() -> None:
    task = door_task(T0, travel=math.radians(60))
    op = EmulatedOperator(task, OperatorProfile(orientation_lag=0.5, orientation_gain=0.8), 0)
    samples = run(op)
    mid = next(s for s in samples if s.theta > task.travel / 2)
    assert mid.theta_orientation < mid.theta
    np.testing.assert_allclose(mid.T_base_tcp[:3, 3], task.pose_at(mid.theta)[:3, 3], atol=1e-12)
    R_expected = task.pose_at(0.8 * mid.theta_orientation)[:3, :3]
    np.testing.assert_allclose(mid.T_base_tcp[:3, :3], R_expected, atol=1e-12)
    # at the end it never applies more than gain * travel of rotation
    R_rel = samples[-1].T_base_tcp[:3, :3] @ T0[:3, :3].T
    angle = np.linalg.norm(Rotation.from_matrix(R_rel).as_rotvec())
    assert angle <= 0.8 * task.travel + 1e-9 and angle > 0.7 * task.travel


def test_axis_error_tilts_the_believed_axis() -> None:
    op = EmulatedOperator(drawer_task(T0), OperatorProfile(axis_error=math.radians(5)), seed=2)
    cos = float(op.believed.axis @ op.task.axis)
    assert math.degrees(math.acos(min(1.0, cos))) == pytest.approx(5.0)


def test_uneven_speed_and_pauses_keep_progress_monotone_and_slower() -> None:
    task = door_task(T0)
    op = EmulatedOperator(task, OperatorProfile(speed_variation=0.6, pauses=2), seed=8)
    samples = run(op)
    thetas = np.array([s.theta for s in samples])
    assert np.all(np.diff(thetas) >= 0)
    runs: list[list[float]] = []
    for a, b in zip(samples, samples[1:], strict=False):
        if b.phase is Phase.PAUSED:
            if a.phase is not Phase.PAUSED:
                runs.append([])
            runs[-1].append(b.theta)
    assert len(runs) == 2 and all(np.ptp(r) == 0.0 and len(r) >= 0.5 / DT - 1 for r in runs)
    moving = [s for s in samples if s.phase is not Phase.LEAD_IN and s.phase is not Phase.DONE]
    assert moving[-1].t - moving[0].t > task.duration + 2 * 0.5 - 0.1
    rates = np.diff(thetas[[s.phase is Phase.MOVING for s in samples]])
    assert rates.max() > 1.5 * np.median(rates[rates > 0])


def test_haptic_stop_wait_resume() -> None:
    task = door_task(T0)
    profile = OperatorProfile(reaction_delay=0.2, haptic_wait=2.0)
    op = EmulatedOperator(task, profile, seed=0)
    samples = []
    k = 0
    while not op.finished:
        t = k * DT
        if abs(t - 4.0) < 1e-9:
            op.on_haptic(t, 1.0, "wrench_warning")
        samples.append(op.step(t))
        k += 1
    waiting = [s for s in samples if s.phase is Phase.HAPTIC_WAIT]
    assert waiting[0].t == pytest.approx(4.2) and waiting[-1].t == pytest.approx(6.2 - DT)
    assert np.ptp([s.theta for s in waiting]) == 0.0
    np.testing.assert_array_equal(waiting[0].T_base_tcp, waiting[-1].T_base_tcp)
    after = next(s for s in samples if s.t > 6.2 + DT)
    assert after.phase is Phase.MOVING and after.theta > waiting[-1].theta
    assert op.haptic_stops == 1 and samples[-1].theta == pytest.approx(task.travel)
    # a second warning while waiting restarts the wait
    op2 = EmulatedOperator(task, profile, seed=0)
    for k in range(int(10.0 / DT)):
        t = k * DT
        if abs(t - 4.0) < 1e-9 or abs(t - 5.0) < 1e-9:
            op2.on_haptic(t)
        s = op2.step(t)
        if abs(t - 6.5) < 1e-9:
            assert s.phase is Phase.HAPTIC_WAIT
        if abs(t - 7.1) < 1e-9:
            assert s.phase is Phase.MOVING
    assert op2.haptic_stops == 1 and op2.haptics_received == 2


def test_careful_identify_presses_and_careless_is_dangerous() -> None:
    task = door_task(T0, radius=0.3, travel=math.radians(70))
    careful = run(EmulatedOperator(task, CAREFUL, seed=11))
    careless = run(EmulatedOperator(task, CARELESS, seed=11))
    presses = [s.t for a, s in zip(careful, careful[1:], strict=False)
               if s.buttons.identify and not a.buttons.identify]
    assert len(presses) == 2  # start and stop of identification
    assert not any(s.buttons.identify for s in careless)

    def worst(samples) -> float:
        return max(sum(radial_axial_error(task, s.T_base_tcp[:3, 3])) for s in samples)

    assert worst(careful) < 0.01  # [m] within a centimetre of the arc
    assert worst(careless) > 0.03  # [m] several centimetres off: dangerous commands
