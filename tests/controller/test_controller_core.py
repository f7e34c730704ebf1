"""Controller core without a plant: wrench sign, hold, input validation, DLS, guard, haptic."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from robots import indy7
from services.controller import ControllerError, ControlSetpoint, RobotSample, make_controller
from services.controller.safety import haptic_warning
from services.controller.singularity import damped_solve


@pytest.mark.parametrize("mode", ["N1", "N3", "C1", "C3", "C4"])
def test_push_on_wrench_input_makes_nominal_yield_along_it(mode: str) -> None:
    """A 20 N push along +y_base on the tool (wrench the environment exerts on the tool,
    sensor frame): the nominal TCP moves along +y; the real robot is held at HOME."""
    ctl = make_controller(mode)
    q0 = indy7.HOME_Q.copy()
    ctl.reset(q0, np.zeros(6))
    T_ft = ctl.evaluator.model, ctl.evaluator.data
    import pinocchio as pin

    pin.framesForwardKinematics(*T_ft, q0)
    R_ft = ctl.evaluator.data.oMf[ctl.evaluator.ft_id].rotation
    f_sensor = R_ft.T @ np.array([0.0, 20.0, 0.0])
    sample = RobotSample(q0, np.zeros(6), np.concatenate([f_sensor, np.zeros(3)]))
    T_start = ctl.evaluator.tcp_state(q0, np.zeros(6))[0]
    for _ in range(150):
        out = ctl.step(sample, None)
    T_n = ctl.evaluator.tcp_state(out.q_nominal, np.zeros(6))[0]
    dp = T_n[:3, 3] - T_start[:3, 3]
    # the mobility (task-space inverse inertia) is SPD but anisotropic: along the push,
    # within 60 degrees of it
    assert dp[1] > 1e-4 and dp[1] > 0.5 * np.linalg.norm(dp), dp


def test_hold_is_gravity_plus_damping_and_leaving_it_reseeds() -> None:
    ctl = make_controller("hold")
    q, dq = indy7.HOME_Q + 0.1, np.full(6, 0.2)
    out = ctl.step(RobotSample(q, dq, np.zeros(6)), None)
    g = indy7.RobotModel().gravity(q)
    assert np.all(np.abs(out.tau - g) > 0)  # damping acts
    np.testing.assert_allclose(out.tau - g, -np.array([20, 20, 10, 4, 4, 2.0]) * dq)
    out = ctl.step(RobotSample(q, dq, np.zeros(6)), None, mode="C3")
    np.testing.assert_allclose(out.q_nominal, q + 1e-3 * out.dq_nominal, atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [
        RobotSample(np.full(6, np.nan), np.zeros(6), np.zeros(6)),
        RobotSample(np.zeros(5), np.zeros(6), np.zeros(6)),
        RobotSample(np.zeros(6), np.zeros(6), np.array([0, 0, np.inf, 0, 0, 0])),
    ],
)
def test_invalid_input_is_rejected_with_context(bad: RobotSample) -> None:
    ctl = make_controller("C4")
    with pytest.raises(ControllerError, match="6 finite"):
        ctl.step(bad, None)


def test_unknown_mode_lists_valid_ones() -> None:
    with pytest.raises(ControllerError, match="valid"):
        make_controller("N9")


def test_tcp_state_is_from_the_real_joint_state() -> None:
    ctl = make_controller("N3")
    rm = indy7.RobotModel()
    q = indy7.HOME_Q + 0.05
    dq = np.linspace(-0.3, 0.3, 6)
    out = ctl.step(RobotSample(q, dq, np.zeros(6)), None)
    np.testing.assert_allclose(out.T_base_tcp, rm.fk(q), atol=1e-12)
    np.testing.assert_allclose(out.twist_tcp, rm.jacobian_local(q) @ dq, atol=1e-12)


def test_haptic_thresholds() -> None:
    assert not haptic_warning(np.array([29.0, 0, 0, 0, 0, 14.0]))
    assert haptic_warning(np.array([0, 25.0, 20.0, 0, 0, 0]))  # |f| = 32 N
    assert haptic_warning(np.array([0, 0, 0, 10.0, 12.0, 0]))  # |n| = 15.6 Nm
    ctl = make_controller("C3")
    out = ctl.step(RobotSample(indy7.HOME_Q, np.zeros(6), np.array([31.0, 0, 0, 0, 0, 0])), None)
    assert out.haptic_warning and out.status.haptic_warning


def test_damped_inverse_is_exact_away_and_bounded_at_singularity() -> None:
    rm = indy7.RobotModel()
    J = rm.jacobian_local(indy7.HOME_Q)
    b = np.arange(6.0)
    r = damped_solve(J, b)
    assert not r.damped
    np.testing.assert_allclose(J @ r.x, b, atol=1e-10)
    q = indy7.HOME_Q.copy()
    q[4] = 0.0  # wrist singularity
    Js = rm.jacobian_local(q)
    r = damped_solve(Js, b)
    assert r.damped and r.manipulability < 1e-6
    assert np.linalg.norm(r.x) <= np.linalg.norm(b) / (2 * 0.1) + 1e-9  # |J⁺| ≤ 1/(2μ)


def test_singular_configuration_stays_bounded_and_is_reported() -> None:
    """Lie control commanded across the wrist singularity (plant-free: the real robot
    follows the nominal exactly). Torques stay finite and within limits; the flag shows."""
    ctl = make_controller("N3")
    q = indy7.HOME_Q.copy()
    q[4] = 0.03
    ctl.reset(q, np.zeros(6))
    T = ctl.evaluator.tcp_state(q, np.zeros(6))[0]
    sp = ControlSetpoint(pose_des=T @ se3.exp(np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0])))
    flags, dq = [], np.zeros(6)
    for _ in range(1500):
        out = ctl.step(RobotSample(q, dq, np.zeros(6)), sp)
        q, dq = out.q_nominal, out.dq_nominal
        flags.append(out.status.singular_damping_active)
        assert np.all(np.isfinite(out.tau))
        assert np.all(np.abs(out.tau) <= indy7.TORQUE_LIMITS)
        assert np.all(np.abs(dq) < indy7.VELOCITY_LIMITS)
    assert any(flags)


def test_joint_limit_slowdown_stops_short_of_the_limit() -> None:
    """A joint-space PD-like pull past a limit: the guard slows it, reports it, and the
    joint stays inside the position limit."""
    ctl = make_controller("N3")
    q = indy7.HOME_Q.copy()
    q[5] = indy7.POSITION_LIMITS[5, 1] - 0.3
    ctl.reset(q, np.zeros(6))
    T = ctl.evaluator.tcp_state(q, np.zeros(6))[0]
    sp = ControlSetpoint(pose_des=T @ se3.exp(np.array([0, 0, 0, 0, 0, 0.5])))  # rotate +z_tcp
    seen, dq = False, np.zeros(6)
    for _ in range(3000):
        out = ctl.step(RobotSample(q, dq, np.zeros(6)), sp)
        q, dq = out.q_nominal, out.dq_nominal
        seen |= out.status.joint_limit_slowdown
    assert seen
    assert np.all(q < indy7.POSITION_LIMITS[:, 1]) and np.all(q > indy7.POSITION_LIMITS[:, 0])


def test_prime_torque_rate_limits_the_first_command() -> None:
    ctl = make_controller("C4")
    q = indy7.HOME_Q.copy()
    ctl.prime_torque(np.zeros(6))  # robot applies nothing yet: gravity must ramp in
    out = ctl.step(RobotSample(q, np.zeros(6), np.zeros(6)), None)
    assert out.status.mode_blending
    assert np.all(np.abs(out.tau) <= 0.02 * indy7.TORQUE_LIMITS + 1e-12)
