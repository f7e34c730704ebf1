"""The stand-alone MuJoCo torque driver's pure parts: the safety state machine (start-up hold,
watchdog, protective stop, re-enable only with fresh commands and a wrench below the limits)
and the plant's wrench convention. Its network path runs under the contract suite
(tests/contract, the `mujoco_torque` driver)."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.mujoco_torque.plant import MujocoArm
from drivers.mujoco_torque.safety import DriverSafety, SafetyLimits
from robots import indy7

N = 20
D = np.array([20.0, 20.0, 10.0, 4.0, 4.0, 2.0])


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
