"""A robot from a URDF plus its YAML sidecar: the sidecar's checks, and indy7's sidecar with
its generated URDF reproduces today's in-code robot exactly."""

from __future__ import annotations

from importlib import resources

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots import indy7
from robots.description import TCP_OFFSET_TOOL
from robots.mujoco_conventions import site_pose
from robots.sidecar import SidecarError, load_sidecar, parse_sidecar
from robots.urdf_robot import UrdfRobot, build_robot
from services.controller import configs
from services.simulator import scenes

FRAMES = ("flange", "ft_sensor", "tcp")
TOL = 1e-9


def _indy7_text() -> str:
    return resources.files("robots").joinpath("data/indy7.yaml").read_text()


@pytest.fixture(scope="module")
def robot() -> UrdfRobot:
    return build_robot(parse_sidecar(_indy7_text(), "indy7.yaml"))


def _configs(n: int, seed: int) -> np.ndarray:
    lim = indy7.POSITION_LIMITS
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], size=(n, 6))


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def test_indy7_sidecar_reproduces_todays_values_exactly(robot: UrdfRobot) -> None:
    s = robot.sidecar
    assert s.joints == indy7.JOINT_NAMES
    exact = {
        "torque_limits": indy7.TORQUE_LIMITS,
        "bound_c": configs.BOUND_C,
        "nric_bandwidth": configs.NRIC_BANDWIDTH,
        "nominal_inertia": configs.NOMINAL_JOINT_INERTIA,
        "armature": indy7.ARMATURE,
        "home_q": indy7.HOME_Q,
        "ft_offset": -np.array(TCP_OFFSET_TOOL),
        "fixture_side": scenes.LEFT,
    }
    for key, today in exact.items():
        assert np.array_equal(robot.array(key), np.asarray(today, dtype=float)), key
        assert len(s.rule(key).split()) >= 5, key  # every value says how it was derived
    # the NRIC gains the controller derives from these two values are today's gains
    bw, m = robot.array("nric_bandwidth"), robot.array("nominal_inertia")
    assert np.array_equal(2.0 * bw * m, configs.NRIC_GAINS.K_gamma)


def test_indy7_from_urdf_and_sidecar_is_the_in_code_model(robot: UrdfRobot) -> None:
    ref, model = indy7.pinocchio_model(), robot.pinocchio_model()
    dr, du = ref.createData(), model.createData()
    assert model.nq == 6
    np.testing.assert_array_equal(model.effortLimit, ref.effortLimit)
    np.testing.assert_array_equal(model.armature, ref.armature)
    worst = 0.0
    for q in _configs(300, seed=5):
        pin.framesForwardKinematics(ref, dr, q)
        pin.framesForwardKinematics(model, du, q)
        for f in FRAMES:
            a, b = dr.oMf[ref.getFrameId(f)], du.oMf[model.getFrameId(f)]
            worst = max(worst, float(np.abs(a.homogeneous - b.homogeneous).max()))
        worst = max(worst, float(np.abs(_sym(pin.crba(ref, dr, q))
                                        - _sym(pin.crba(model, du, q))).max()))
        worst = max(worst, float(np.abs(pin.computeGeneralizedGravity(ref, dr, q)
                                        - pin.computeGeneralizedGravity(model, du, q)).max()))
    assert worst < TOL


def test_indy7_mujoco_from_urdf_equals_the_simulators_mjcf(robot: UrdfRobot) -> None:
    """MuJoCo's import of the URDF plus the sidecar's sites, motors and F/T sensors behaves as
    the MJCF the simulator uses: site poses, M, bias forces and the F/T readings."""
    a = indy7.mjcf_spec().compile()
    b = robot.mujoco_spec().compile()
    da, db = mujoco.MjData(a), mujoco.MjData(b)
    assert (b.nu, b.nsensordata) == (a.nu, a.nsensordata)
    rng = np.random.default_rng(6)
    worst = 0.0
    for q in _configs(100, seed=6):
        v, u = rng.normal(size=6), rng.normal(size=6) * 5.0
        for m, d in ((a, da), (b, db)):
            d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
            mujoco.mj_forward(m, d)
        for f in FRAMES:
            worst = max(worst, float(np.abs(site_pose(a, da, f) - site_pose(b, db, f)).max()))
        Ma, Mb = np.zeros((6, 6)), np.zeros((6, 6))
        mujoco.mj_fullM(a, da, Ma)
        mujoco.mj_fullM(b, db, Mb)
        worst = max(worst, float(np.abs(Ma - Mb).max()),
                    float(np.abs(da.qfrc_bias - db.qfrc_bias).max()),
                    float(np.abs(da.qacc - db.qacc).max()),
                    float(np.abs(da.sensordata - db.sensordata).max()))
    assert worst < 1e-8, worst


BASE = _indy7_text()


@pytest.mark.parametrize(("change", "message"), [
    (("  rule: \"the paper's section IV values for this arm, c = (10, 10, 8, 6, 5, 3) Nm\"\n",
      ""), "bound_c: every value needs a non-empty 'rule'"),
    (("[10.0, 10.0, 8.0, 6.0, 5.0, 3.0]", "[10.0, 10.0, 8.0]"), "bound_c: expected 6 numbers"),
    (("  tcp:\n    link: tcp\n", "  tool_point:\n    link: tcp\n"), "frames ['tcp'] are missing"),
    (("source: generated", "source: somewhere"), "urdf.source must be one of"),
    (("value: 50.0", "value: -50.0"), "nric_bandwidth must be positive"),
    (("indy7_roles: [0, 1, 2, 3, 4, 5]", "indy7_roles: [0, 1, 9, 3, 4, 5]"),
     "bound_c.indy7_roles: expected 6 indy7 joint indices 0..5"),
    (("indy7_roles: [0, 1, 2, 3, 4, 5]", "indy7_roles: [0, 1, 2]"),
     "bound_c.indy7_roles: expected 6 indy7 joint indices"),
])
def test_a_malformed_sidecar_is_refused_naming_the_key(
        change: tuple[str, str], message: str) -> None:
    old, new = change
    assert old in BASE
    with pytest.raises(SidecarError, match=message.replace("[", r"\[").replace("(", r"\(")):
        parse_sidecar(BASE.replace(old, new, 1), "indy7.yaml")


def test_a_sidecar_naming_a_joint_the_urdf_lacks_is_refused() -> None:
    sidecar = parse_sidecar(BASE.replace("joint5]", "joint9]"), "indy7.yaml")
    with pytest.raises(SidecarError, match="joint9"):
        build_robot(sidecar).pinocchio_model()


def test_load_sidecar_names_the_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\n")
    with pytest.raises(SidecarError, match="broken.yaml: missing 'urdf'"):
        load_sidecar(path)


def test_any_damaged_sidecar_is_parsed_or_refused_with_a_sidecar_error() -> None:
    """Seeded damage (a line removed, a value replaced by another type) never raises anything
    but SidecarError: the file is an edge, and its errors name the key."""
    rng = np.random.default_rng(11)
    lines = BASE.splitlines()
    junk = ("x", "[]", "{}", "[1, 2]", "null", "-1", "'a'", "{a: 1}", "1e999", "[x, y, z]")
    refused = 0
    for _ in range(150):
        damaged = list(lines)
        k = int(rng.integers(len(damaged)))
        if rng.random() < 0.3:
            del damaged[k]
        elif ":" in damaged[k]:
            head = damaged[k].split(":", 1)[0]
            damaged[k] = f"{head}: {junk[int(rng.integers(len(junk)))]}"
        try:
            parse_sidecar("\n".join(damaged), "damaged.yaml")
        except SidecarError as e:
            assert str(e).startswith("damaged.yaml"), e
            refused += 1
    assert refused > 30  # the damage really reaches the checks
