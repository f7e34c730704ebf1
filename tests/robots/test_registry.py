"""The robot registry: every robot loads in Pinocchio and MuJoCo from its URDF + sidecar, the
two agree, and every sidecar value follows the rule it states.

The robots other than indy7 need the package example-robot-data (the extra
``screwrail[robots]``, installed by the dev extra). Without it their tests skip, except under
CI=true, where a missing package is a failure.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml

from robots import registry
from robots.sidecar import FRAMES, parse_sidecar
from robots.urdf_robot import MissingRobotDataError, UrdfRobot, urdf_text_for
from screwrail import robot_cli
from screwrail.cli import main

HOME_TCP = np.array([0.50, 0.0, 0.30])  # [m] the home rule's target, tool pointing down
HOME_TCP_R = np.diag([-1.0, 1.0, -1.0])  # tcp z = -z_base, tcp x = -x_base
CONTROL_PERIOD_S = 0.001
AGREE_TOL = 1e-9  # MuJoCo vs Pinocchio: site poses [m, 1], M [kg m^2], g [Nm]


def _robot(name: str) -> UrdfRobot:
    try:
        return registry.robot(name)
    except MissingRobotDataError as e:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and {e}")
        pytest.skip(str(e))


@pytest.fixture(scope="module", params=registry.ROBOTS)
def robot(request: pytest.FixtureRequest) -> UrdfRobot:
    return _robot(str(request.param))


def _configs(model: pin.Model, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(n, model.nq))


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def test_the_registry_lists_three_arms_with_6_and_7_joints() -> None:
    rows = registry.entries()
    assert [e.name for e in rows] == list(registry.ROBOTS)
    assert robot_cli.ROBOT_NAMES == registry.ROBOTS
    assert rows[0].name == registry.DEFAULT_ROBOT == "indy7" and rows[0].available
    assert {e.n_joints for e in rows} == {6, 7}
    with pytest.raises(registry.UnknownRobotError, match="registered"):
        registry.sidecar("no_such_arm")


def test_pinocchio_model_has_the_sidecars_joints_frames_and_limits(robot: UrdfRobot) -> None:
    model = robot.pinocchio_model()
    n = robot.n_joints
    assert model.nq == model.nv == n
    assert tuple(model.names[i] for i in range(1, model.njoints)) == robot.joint_names
    for frame in FRAMES:
        assert model.existFrame(frame), frame
    np.testing.assert_array_equal(model.effortLimit, robot.array("torque_limits"))
    np.testing.assert_array_equal(model.armature, robot.array("armature"))


def test_mujoco_from_the_urdf_agrees_with_pinocchio(robot: UrdfRobot) -> None:
    pm = robot.pinocchio_model()
    pd = pm.createData()
    m = robot.mujoco_spec().compile()
    d = mujoco.MjData(m)
    n = robot.n_joints
    assert (m.nq, m.nu, m.nsensordata) == (n, n, 6)
    np.testing.assert_array_equal(m.dof_armature, robot.array("armature"))
    worst = {"pose": 0.0, "M": 0.0, "g": 0.0}
    for q in _configs(pm, 200, seed=7):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(pm, pd, q)
        for frame in FRAMES:
            T = pd.oMf[pm.getFrameId(frame)]
            sid = m.site(frame).id
            worst["pose"] = max(worst["pose"],
                                float(np.abs(d.site_xpos[sid] - T.translation).max()),
                                float(np.abs(d.site_xmat[sid].reshape(3, 3) - T.rotation).max()))
        M = np.zeros((n, n))
        mujoco.mj_fullM(m, d, M)
        worst["M"] = max(worst["M"], float(np.abs(M - _sym(pin.crba(pm, pd, q))).max()))
        g = pin.computeGeneralizedGravity(pm, pd, q)
        worst["g"] = max(worst["g"], float(np.abs(d.qfrc_bias - g).max()))
    assert max(worst.values()) < AGREE_TOL, worst


def test_home_follows_its_rule(robot: UrdfRobot) -> None:
    model = robot.pinocchio_model()
    data = model.createData()
    q = robot.array("home_q")
    assert np.all(q > model.lowerPositionLimit) and np.all(q < model.upperPositionLimit)
    pin.framesForwardKinematics(model, data, q)
    T = data.oMf[model.getFrameId("tcp")]
    assert np.abs(T.translation - HOME_TCP).max() < 1e-4
    assert np.linalg.norm(pin.log3(T.rotation.T @ HOME_TCP_R)) < 1e-3
    J = pin.computeFrameJacobian(model, data, q, model.getFrameId("tcp"), pin.LOCAL)
    s = np.linalg.svd(J, compute_uv=False)
    assert s[0] / s[-1] < 25.0  # home is well away from a singularity


def test_nominal_inertia_and_nric_bandwidth_follow_their_rules(robot: UrdfRobot) -> None:
    model = robot.pinocchio_model()
    diag = np.diag(pin.crba(model, model.createData(), robot.array("home_q")))
    nominal = robot.array("nominal_inertia")
    assert np.abs(nominal - diag).max() <= 0.01 + 1e-12  # on a 0.01 kg m^2 grid
    if robot.name != "indy7":  # indy7 keeps its published values, within the grid step
        np.testing.assert_array_equal(nominal, np.round(diag, 2))
    bandwidth = float(robot.array("nric_bandwidth"))
    assert 2.0 * bandwidth * CONTROL_PERIOD_S == pytest.approx(0.1)


def test_ft_offset_is_the_sensing_origin_in_the_tcp_frame(robot: UrdfRobot) -> None:
    model = robot.pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.array("home_q"))
    tcp_in_ft = data.oMf[model.getFrameId("ft_sensor")].inverse() * data.oMf[
        model.getFrameId("tcp")]
    np.testing.assert_allclose(tcp_in_ft.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(robot.array("ft_offset"), -tcp_in_ft.translation, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(robot.array("fixture_side")), 1.0)


def test_armature_and_bound_follow_their_rules(robot: UrdfRobot) -> None:
    tau = robot.array("torque_limits")
    by_class = np.where(tau >= 200.0, 0.40, np.where(tau >= 60.0, 0.20, 0.08))
    np.testing.assert_array_equal(robot.array("armature"), by_class)
    if robot.name == "indy7":
        return  # indy7's c is the paper's
    indy7 = registry.sidecar("indy7")
    raw = yaml.safe_load(resources.files("robots").joinpath(
        f"data/{robot.name}.yaml").read_text())
    roles = np.array(raw["bound_c"]["indy7_roles"])
    c7, tau7 = np.array(indy7.value("bound_c")), np.array(indy7.value("torque_limits"))
    expected = np.round(np.minimum(c7[roles], c7[roles] * tau / tau7[roles]), 1)
    np.testing.assert_array_equal(robot.array("bound_c"), expected)


def test_torque_limits_hold_the_arm_with_the_tool_and_3kg(robot: UrdfRobot) -> None:
    model = robot.pinocchio_model()
    if robot.sidecar.urdf_source == "example-robot-data":  # the rule: the URDF's effort limits
        full = pin.buildModelFromXML(robot.urdf_text)
        ids = [full.getJointId(j) for j in robot.joint_names]
        urdf_effort = [float(full.effortLimit[full.joints[i].idx_v]) for i in ids]
        np.testing.assert_array_equal(robot.array("torque_limits"), urdf_effort)
    tcp = model.frames[model.getFrameId("tcp")]
    model.appendBodyToJoint(tcp.parentJoint, pin.Inertia(3.0, np.zeros(3), np.eye(3) * 1e-4),
                            tcp.placement)
    data = model.createData()
    g_max = np.zeros(model.nv)
    for q in _configs(model, 5000, seed=8):
        g_max = np.maximum(g_max, np.abs(pin.computeGeneralizedGravity(model, data, q)))
    assert np.all(g_max < robot.array("torque_limits")), g_max


def test_cli_lists_and_writes_every_robot(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robot", "list"]) == 0
    out = capsys.readouterr().out
    for name in registry.ROBOTS:
        assert any(line.startswith(name + " ") for line in out.splitlines()), out
    for name in registry.ROBOTS:
        target = tmp_path / f"{name}.urdf"
        try:
            text = registry.urdf_text(name)
        except MissingRobotDataError:
            _robot(name)  # skips, or fails under CI=true
            continue
        assert main(["robot", "urdf", name, str(target)]) == 0
        assert target.read_text() == text
        assert pin.buildModelFromXML(target.read_text()).nq >= registry.sidecar(name).n_joints


def test_a_urdf_the_package_lacks_is_reported_with_the_install_hint() -> None:
    text = resources.files("robots").joinpath("data/ur5.yaml").read_text()
    sidecar = parse_sidecar(text.replace("ur5_robot.urdf", "no_such_arm.urdf"), "ur5.yaml")
    with pytest.raises(MissingRobotDataError, match="no_such_arm.urdf|screwrail\\[robots\\]"):
        urdf_text_for(sidecar)


def test_a_missing_robot_package_fails_under_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> UrdfRobot:
        raise MissingRobotDataError(f"{name}: the package is not installed")

    monkeypatch.setattr(registry, "robot", missing)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true"):
        _robot("ur5")
    monkeypatch.setenv("CI", "")
    with pytest.raises(pytest.skip.Exception):
        _robot("ur5")


def test_every_sidecar_is_package_data() -> None:
    import fnmatch
    import tomllib

    setuptools = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml")
                               .read_text())["tool"]["setuptools"]["package-data"]
    patterns = [*setuptools.get("*", []), *setuptools.get("robots", [])]
    for name in registry.ROBOTS:
        assert any(fnmatch.fnmatch(f"data/{name}.yaml", p) for p in patterns), name
