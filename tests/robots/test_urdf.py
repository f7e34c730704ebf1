"""The exported Indy7 URDF is the in-code description: Pinocchio and MuJoCo both load it, and
its frames, Jacobians, mass matrix and gravity equal the original model's."""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots import indy7
from robots.description import load_description
from robots.urdf import indy7_urdf, mujoco_spec_from_urdf, pinocchio_model_from_urdf
from screwrail.cli import main

FRAMES = ("flange", "ft_sensor", "tcp")
N_CONFIGS = 1000
POSE_TOL = 1e-9  # [m] and [rad]
DYN_TOL = 1e-9  # M [kg m^2], g [Nm], J [m/rad, 1]
MUJOCO_TOL = 1e-9  # body poses [m, 1], M [kg m^2], gravity torques [Nm]


@pytest.fixture(scope="module")
def urdf_text() -> str:
    return indy7_urdf()


def _configs(n: int, seed: int) -> np.ndarray:
    lim = indy7.POSITION_LIMITS
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], size=(n, 6))


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def test_floats_are_written_at_full_precision(urdf_text: str) -> None:
    root = ET.fromstring(urdf_text)
    joint1 = root.find("joint[@name='joint1']")
    assert joint1 is not None
    origin = joint1.find("origin")
    assert origin is not None
    rpy = tuple(float(v) for v in origin.get("rpy", "").split())
    assert rpy == load_description().joints[1].rpy  # bit-exact round trip
    link2 = root.find("link[@name='link2']/inertial/inertia")
    assert link2 is not None
    assert float(link2.get("iyz", "nan")) == load_description().links[2].inertia[1][2]


def test_pinocchio_loads_the_urdf_with_the_frames_and_limits(urdf_text: str) -> None:
    model = pin.buildModelFromXML(urdf_text)
    ref = indy7.pinocchio_model()
    assert model.nq == model.nv == 6
    assert [model.names[i] for i in range(1, model.njoints)] == list(indy7.JOINT_NAMES)
    for name in (*FRAMES, *(f"link{i}" for i in range(7))):
        assert model.existFrame(name), name
    np.testing.assert_array_equal(model.lowerPositionLimit, ref.lowerPositionLimit)
    np.testing.assert_array_equal(model.upperPositionLimit, ref.upperPositionLimit)
    np.testing.assert_array_equal(model.velocityLimit, ref.velocityLimit)
    np.testing.assert_array_equal(model.effortLimit, indy7.TORQUE_LIMITS)


def test_fk_jacobians_mass_and_gravity_equal_the_original(urdf_text: str) -> None:
    ref = indy7.pinocchio_model()
    model = pinocchio_model_from_urdf(urdf_text, armature=indy7.ARMATURE)
    dr, du = ref.createData(), model.createData()
    fids = {f: (ref.getFrameId(f), model.getFrameId(f)) for f in FRAMES}
    worst = {"pos": 0.0, "rot": 0.0, "J": 0.0, "M": 0.0, "g": 0.0}
    for q in _configs(N_CONFIGS, seed=18):
        pin.computeJointJacobians(ref, dr, q)
        pin.computeJointJacobians(model, du, q)
        pin.updateFramePlacements(ref, dr)
        pin.updateFramePlacements(model, du)
        for fr, fu in fids.values():
            a, b = dr.oMf[fr], du.oMf[fu]
            worst["pos"] = max(worst["pos"], float(np.abs(a.translation - b.translation).max()))
            worst["rot"] = max(worst["rot"], float(np.linalg.norm(
                pin.log3(a.rotation.T @ b.rotation))))
            for rf in (pin.ReferenceFrame.LOCAL, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED):
                Jr = pin.getFrameJacobian(ref, dr, fr, rf)
                Ju = pin.getFrameJacobian(model, du, fu, rf)
                worst["J"] = max(worst["J"], float(np.abs(Jr - Ju).max()))
        Mr, Mu = _sym(pin.crba(ref, dr, q)), _sym(pin.crba(model, du, q))
        worst["M"] = max(worst["M"], float(np.abs(Mr - Mu).max()))
        gr = pin.computeGeneralizedGravity(ref, dr, q)
        gu = pin.computeGeneralizedGravity(model, du, q)
        assert np.abs(gr).max() > 1.0  # gravity is really there
        worst["g"] = max(worst["g"], float(np.abs(gr - gu).max()))
    assert worst["pos"] < POSE_TOL and worst["rot"] < POSE_TOL, worst
    assert worst["J"] < DYN_TOL and worst["M"] < DYN_TOL and worst["g"] < DYN_TOL, worst


def test_mujoco_import_of_the_urdf_agrees_with_pinocchio(urdf_text: str) -> None:
    m = mujoco_spec_from_urdf(urdf_text, armature=indy7.ARMATURE).compile()
    d = mujoco.MjData(m)
    ref = indy7.pinocchio_model()
    dr = ref.createData()
    bodies = [m.body(i).name for i in range(1, m.nbody)]
    assert bodies == [*(f"link{i}" for i in range(7)), "flange", "ft_housing", "ft_sensor",
                      "tool", "tcp"]
    assert m.nq == 6
    np.testing.assert_allclose(m.jnt_range, indy7.POSITION_LIMITS, rtol=0, atol=0)
    np.testing.assert_array_equal(m.dof_armature, indy7.ARMATURE)
    worst_pose, worst_M, worst_g = 0.0, 0.0, 0.0
    for q in _configs(200, seed=19):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        pin.framesForwardKinematics(ref, dr, q)
        for name in bodies:
            T = dr.oMf[ref.getFrameId(name)] if ref.existFrame(name) else None
            if T is None:  # ft_housing / tool: the ft_sensor frame
                T = dr.oMf[ref.getFrameId("ft_sensor")]
            worst_pose = max(worst_pose,
                             float(np.abs(d.body(name).xpos - T.translation).max()),
                             float(np.abs(d.body(name).xmat.reshape(3, 3) - T.rotation).max()))
        M = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, M)
        worst_M = max(worst_M, float(np.abs(M - _sym(pin.crba(ref, dr, q))).max()))
        g = pin.computeGeneralizedGravity(ref, dr, q)
        worst_g = max(worst_g, float(np.abs(d.qfrc_bias - g).max()))
    assert worst_pose < MUJOCO_TOL and worst_M < MUJOCO_TOL and worst_g < MUJOCO_TOL, (
        worst_pose, worst_M, worst_g)


def _same_points(got: list[np.ndarray], want: list[np.ndarray], tol: float) -> bool:
    """The two point pairs are equal as unordered pairs."""
    same = max(np.abs(got[0] - want[0]).max(), np.abs(got[1] - want[1]).max())
    swapped = max(np.abs(got[0] - want[1]).max(), np.abs(got[1] - want[0]).max())
    return bool(min(same, swapped) < tol)


def test_capsules_are_cylinders_with_end_spheres(urdf_text: str) -> None:
    m = mujoco_spec_from_urdf(urdf_text).compile()
    desc = load_description()
    for body in desc.links:
        a, b = np.array(body.segment[0]), np.array(body.segment[1])
        bid = m.body(body.name).id
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == bid]
        cyl = [g for g in geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER]
        spheres = [g for g in geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
        assert len(cyl) == 1 and len(spheres) == 2, body.name
        g = cyl[0]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[g])
        axis = R.reshape(3, 3)[:, 2] * m.geom_size[g][1]
        ends = [m.geom_pos[g] - axis, m.geom_pos[g] + axis]
        centres = [m.geom_pos[s] for s in spheres]
        for points in (ends, centres):
            assert _same_points(points, [a, b], 1e-12), (body.name, points)
        assert m.geom_size[g][0] == body.radius
        assert all(m.geom_size[s][0] == body.radius for s in spheres)


def test_cli_writes_the_urdf(tmp_path: Path, urdf_text: str) -> None:
    out = tmp_path / "sub" / "indy7.urdf"
    assert main(["robot", "urdf", "indy7", str(out)]) == 0
    assert out.read_text() == urdf_text
    assert pin.buildModelFromUrdf(str(out)).nq == 6
    with pytest.raises(SystemExit):
        main(["robot", "urdf", "no_such_robot", str(out)])
