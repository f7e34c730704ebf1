"""The suite's robots: one stand-alone driver run per registry robot, each robot's nominal
model and the contract's safe-hold damping as the suite reads them, and a robot whose URDF
package is missing skipped, or failed under CI=true (no driver process is started here)."""

from __future__ import annotations

import numpy as np
import pytest
from contract_harness import DRIVERS, INDY7_HOLD_DAMPING, ModelLaws, mujoco_driver, nominal_model

from robots import registry
from robots.urdf_robot import MissingRobotDataError


def test_the_stand_alone_driver_runs_on_every_registry_robot() -> None:
    assert [d.removeprefix("mujoco_torque-") for d in DRIVERS] == ["env", *registry.ROBOTS]
    argv = mujoco_driver("panda").argv(connect="tcp/127.0.0.1:1", robot="r", clock="realtime",
                                       watchdog_steps=20, fault_after_s=1.0, attached="no",
                                       stats_period_s=0.2, plant_clock="wall")
    assert argv[argv.index("--robot-model") + 1] == "panda"


@pytest.mark.parametrize("name", registry.ROBOTS)
def test_each_robots_laws_are_its_own(name: str) -> None:
    laws = ModelLaws(name)  # skipped when the URDF's package is missing (CI=true: failed)
    s = registry.sidecar(name)
    assert laws.n == s.n_joints
    np.testing.assert_array_equal(laws.torque_limits, s.value("torque_limits"))
    np.testing.assert_array_equal(laws.hold_damping, INDY7_HOLD_DAMPING[list(s.indy7_roles)])
    assert laws.position_limits.shape == (laws.n, 2) and laws.velocity_limits.shape == (laws.n,)
    home = np.array(s.value("home_q"))
    assert laws.gravity(home).shape == laws.on_last_joints(1.0).shape == (laws.n,)
    assert laws.ft_jacobian(home)[1].shape == (6, laws.n)


def test_a_missing_robot_package_skips_or_fails_under_ci(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> None:
        raise MissingRobotDataError("the package 'example-robot-data' is not installed")

    monkeypatch.setattr(registry, "robot", missing)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true"):
        nominal_model("ur5")
    monkeypatch.setenv("CI", "")
    with pytest.raises(pytest.skip.Exception, match="example-robot-data"):
        nominal_model("ur5")
