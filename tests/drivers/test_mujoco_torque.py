"""The stand-alone MuJoCo torque driver's pure parts: the safety state machine (start-up hold,
watchdog, protective stop, re-enable only with fresh commands and a wrench below the limits),
the plant's wrench convention for every registry robot, indy7's plant and hold law bit for
bit the in-code description's, and the tick on an in-memory bus (n-joint states; a command
of another joint count refused and counted). Its network path runs under the contract suite
(tests/contract, the `mujoco_torque` drivers). A robot whose URDF package is missing is
skipped, and fails under CI=true."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from drivers.mujoco_torque.node import Driver
from drivers.mujoco_torque.plant import MujocoArm
from drivers.mujoco_torque.robot import DriverRobot, DriverRobotError, driver_robot, hold_damping
from drivers.mujoco_torque.safety import DriverSafety, SafetyLimits
from robots import indy7, registry
from robots.urdf_robot import MissingRobotDataError
from schemas import JointState, TorqueCommand, key_for, vec
from screwrail.bus import InMemoryBus

N = 20
D = np.array([20.0, 20.0, 10.0, 4.0, 4.0, 2.0])
ROBOT_ID = "r1"


def _driver_robot(name: str) -> DriverRobot:
    try:
        return driver_robot(name)
    except MissingRobotDataError as e:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and {e}")
        pytest.skip(str(e))


@pytest.fixture(scope="module", params=registry.ROBOTS)
def robot(request: pytest.FixtureRequest) -> DriverRobot:
    return _driver_robot(str(request.param))


def _ticks(s: DriverSafety, n: int, fresh: bool = True, f: float = 0.0,
           enable: bool = False) -> list[str]:
    kinds = []
    for _ in range(n):
        kinds += [e.kind for e in s.tick(fresh, enable, f, 0.0)]
    return kinds


def test_held_until_the_first_command_then_follows() -> None:
    s = DriverSafety(SafetyLimits(N))
    assert _ticks(s, 100, fresh=False) == [] and s.status == "safe_hold"
    assert s.counters["watchdog_trips"] == 0  # no fault before the first command
    _ticks(s, 1)
    assert s.status == "ok"


def test_watchdog_trips_after_n_ticks_and_needs_fresh_commands_and_a_re_enable() -> None:
    s = DriverSafety(SafetyLimits(N))
    _ticks(s, 10)
    assert _ticks(s, N, fresh=False) == [] and s.status == "ok"  # the newest command held
    assert _ticks(s, 1, fresh=False) == ["watchdog_trip"] and s.status == "safe_hold"
    assert s.counters["missing_commands"] == N + 1
    assert _ticks(s, 5, fresh=False, enable=True) == [] and s.status == "safe_hold"
    _ticks(s, 4)  # fresh again, but fewer than 5 since the trip
    assert _ticks(s, 1, enable=False) == [] and s.status == "safe_hold"  # no re-enable: held
    assert _ticks(s, 1, enable=True) == ["re_enabled"] and s.status == "ok"
    assert s.counters == {**s.counters, "watchdog_trips": 1, "re_enables": 1,
                          "refused_re_enables": 5}


def test_protective_stop_latches_until_a_re_enable_below_the_limit() -> None:
    s = DriverSafety(SafetyLimits(N, force_limit_N=100.0))
    _ticks(s, 10)
    assert _ticks(s, 1, f=120.0) == ["protective_stop"] and s.status == "protective_stop"
    assert _ticks(s, 10, f=120.0, enable=True) == []  # refused while above the limit
    assert _ticks(s, 10, f=10.0) == [] and s.status == "protective_stop"  # latched
    assert _ticks(s, 1, f=10.0, enable=True) == ["re_enabled"] and s.status == "ok"
    assert s.counters["protective_stops"] == 1 and s.counters["refused_re_enables"] == 10


@pytest.mark.parametrize("bad", [dict(watchdog_steps=0), dict(force_limit_N=0.0)])
def test_limits_are_validated(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        SafetyLimits(**bad)  # type: ignore[arg-type]


def test_plant_holds_under_gravity_and_reads_a_push_in_the_contract_convention() -> None:
    arm = MujocoArm()
    model = indy7.RobotModel()
    for _ in range(200):
        sample = arm.step(model.gravity(arm.q) - D * arm.dq)
    assert np.max(np.abs(arm.q - indy7.HOME_Q)) < 1e-6
    assert np.linalg.norm(sample.force) < 1e-6 and np.linalg.norm(sample.moment) < 1e-6
    # an external push on the tool along +x of the base reads along +x (not -x); the free arm
    # gives way, and the tool's inertial force is not removed (contract), so it reads less
    tool = arm.model.body("tool").id
    push = np.array([5.0, 0.0, 0.0])
    arm.data.xfrc_applied[tool, :3] = push
    arm.data.qvel[:] = 0.0
    sample = arm.step(model.gravity(arm.q))
    R = model.fk(arm.q, "ft_sensor")[:3, :3]
    read = R @ sample.force
    assert read @ push / (np.linalg.norm(read) * np.linalg.norm(push)) > 0.95, read
    assert 0.5 * np.linalg.norm(push) < np.linalg.norm(read) <= np.linalg.norm(push), read


def test_every_robot_from_its_sidecar(robot: DriverRobot) -> None:
    """Home, torque limits and joints are the sidecar's; D is indy7's by role."""
    s = registry.sidecar(robot.name)
    assert robot.joint_names == s.joints and robot.n_joints == s.n_joints
    np.testing.assert_array_equal(robot.home_q, s.value("home_q"))
    np.testing.assert_array_equal(robot.torque_limits, s.value("torque_limits"))
    np.testing.assert_array_equal(robot.hold_damping, D[list(s.indy7_roles)])
    assert robot.model.model.nq == robot.n_joints


def test_indy7_is_the_in_code_description_exactly() -> None:
    r = driver_robot()
    assert r.name == "indy7"
    np.testing.assert_array_equal(r.home_q, indy7.HOME_Q)
    np.testing.assert_array_equal(r.torque_limits, indy7.TORQUE_LIMITS)
    np.testing.assert_array_equal(r.hold_damping, D)


def test_hold_damping_needs_the_roles() -> None:
    from dataclasses import replace

    with pytest.raises(DriverRobotError, match="indy7_roles"):
        hold_damping(replace(registry.sidecar("indy7"), indy7_roles=()))


def test_plant_holds_at_home_and_reads_a_push_for_every_robot(robot: DriverRobot) -> None:
    """Safe hold g(q) - D dq keeps each robot at its home to 1e-6 rad with ~0 wrench; a push
    on the body below the sensor's cut along +x of the base reads along +x."""
    arm = MujocoArm(robot)
    assert (arm.model.nq, arm.model.nu) == (robot.n_joints, robot.n_joints)
    for _ in range(200):
        sample = arm.step(robot.model.gravity(arm.q) - robot.hold_damping * arm.dq)
    assert np.max(np.abs(arm.q - robot.home_q)) < 1e-6
    assert np.linalg.norm(sample.force) < 1e-6 and np.linalg.norm(sample.moment) < 1e-6
    body = int(arm.model.site_bodyid[arm.model.site("ft_sensor").id])
    push = np.array([5.0, 0.0, 0.0])
    arm.data.xfrc_applied[body, :3] = push
    arm.data.qvel[:] = 0.0
    sample = arm.step(robot.model.gravity(arm.q))
    R = robot.model.fk(arm.q, "ft_sensor")[:3, :3]
    read = R @ sample.force
    assert read @ push / (np.linalg.norm(read) * np.linalg.norm(push)) > 0.95, read
    assert 0.5 * np.linalg.norm(push) < np.linalg.norm(read) <= np.linalg.norm(push), read


def _ticking(robot: DriverRobot | None) -> tuple[Driver, InMemoryBus, list[JointState]]:
    n = 6 if robot is None else robot.n_joints
    bus = InMemoryBus(joints=n)
    states: list[JointState] = []
    bus.subscribe(key_for(JointState, ROBOT_ID),
                  lambda k, m: states.append(m) if isinstance(m, JointState) else None)
    return Driver(bus, ROBOT_ID, SafetyLimits(N), robot_model=robot), bus, states


def _command(bus: InMemoryBus, seq: int, tau: np.ndarray, answers: int) -> TorqueCommand:
    cmd = TorqueCommand(seq=seq, stamp=0.0, tau=vec(tau), answers_state_seq=answers)
    bus.publish(key_for(TorqueCommand, ROBOT_ID), cmd)
    return cmd


def test_indy7_driver_steps_the_in_code_plant_and_hold_law_bit_for_bit() -> None:
    """The default driver (no --robot-model) is the in-code Indy7: every published state is
    exactly robots.indy7's MJCF stepped from HOME_Q with the applied torque, and every held
    step's torque is exactly g(q) - D dq of robots.indy7.RobotModel."""
    drv, bus, states = _ticking(None)
    model = indy7.RobotModel()
    m = indy7.mjcf_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:] = indy7.HOME_Q
    mujoco.mj_forward(m, d)
    kick = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    sent: dict[int, TorqueCommand] = {}
    f = n = 0.0
    for k in range(300):
        if 100 <= k < 200:  # commands answering the newest state, then none: trip, hold
            st = states[-1]
            sent[k] = _command(bus, k, model.gravity(np.array(st.q)) + kick, st.seq)
        q_prev, dq_prev = d.qpos.copy(), d.qvel.copy()
        f, n = drv.tick(k, f, n)
        st = states[-1]
        tau = np.array(st.tau_measured)
        if st.status == "ok":
            assert tuple(tau) == sent[max(j for j in sent if j <= k)].tau
        else:
            assert np.array_equal(tau, model.gravity(q_prev) - D * dq_prev), k
        d.ctrl[:] = tau
        mujoco.mj_step(m, d)
        assert st.q == tuple(d.qpos) and st.dq == tuple(d.qvel), k
    statuses = [s.status for s in states]
    assert statuses[:100] == ["safe_hold"] * 100 and statuses[100:200] == ["ok"] * 100
    assert statuses[-1] == "safe_hold" and drv.all_counters()["watchdog_trips"] == 1


def test_every_robot_ticks_n_joints_and_refuses_another_count(robot: DriverRobot) -> None:
    """States carry the robot's n joints; a command of n - 1 or n + 1 joints is refused by the
    bus, counted in rejected_commands, and never applied; one of n joints is."""
    drv, bus, states = _ticking(robot)
    n = robot.n_joints
    f = m = 0.0
    for k in range(5):
        f, m = drv.tick(k, f, m)
    assert all(len(s.q) == len(s.dq) == len(s.tau_measured) == n for s in states)
    g = robot.model.gravity(np.array(states[-1].q))
    for seq, size in enumerate((n - 1, n + 1)):
        _command(bus, seq, np.resize(g, size) + 1.0, states[-1].seq)
        f, m = drv.tick(5 + seq, f, m)
        assert states[-1].status == "safe_hold"  # never commanded: still held
    counters = drv.all_counters()
    assert counters["rejected_commands"] == 2 and counters["commands_received"] == 0
    assert bus.stats.rejected() == {"wrong_joint_count": 2}
    good = _command(bus, 2, robot.model.gravity(np.array(states[-1].q)), states[-1].seq)
    drv.tick(7, f, m)
    assert states[-1].status == "ok" and states[-1].tau_measured == good.tau
