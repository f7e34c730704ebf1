"""Harmonic-drive joint elasticity: the MuJoCo two-mass joint against its analytic resonance,
the motor-side conventions in the simulator, and off = the rigid plant."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from robots import indy7
from robots.description import ARMATURE, JOINT_NAMES
from services.simulator.core import Simulator
from services.simulator.elasticity import (
    HARMONIC_DRIVE,
    MAX_OMEGA_DT,
    ROTOR_JOINT,
    JointElasticity,
    add_joint_elasticity,
    harmonic_drive,
)
from services.simulator.mismatch import DEFAULT, REALISTIC, REALISTIC_ELASTIC, realistic
from services.simulator.plant import build_plant
from services.simulator.scenes import get_scene

DT_FINE = 1e-4  # [s] the resonance test's physics step (ω·dt <= 0.28 for every joint)
FREQ_TOL = 0.01  # relative: the measured two-mass frequency within 1 % of the formula
DEFLECTION = 1e-3  # [rad] initial wind-up of the flex spline
ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _single_elastic_joint(k: int, elasticity: JointElasticity) -> tuple[mujoco.MjModel, int, int]:
    """The arm with joint ``k`` elastic and the other five removed (their links welded at the
    configuration q = 0), no gravity and no friction: one two-mass system."""
    spec = indy7.mjcf_spec()
    spec.option.timestep = DT_FINE
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, 0.0]
    for i, name in enumerate(JOINT_NAMES):
        if i != k:
            spec.delete(spec.actuator(f"motor{i}"))
            spec.delete(spec.joint(name))
    add_joint_elasticity(spec, elasticity, ZERO6, ZERO6, joints=(k,))
    model = spec.compile()
    link = int(model.joint(JOINT_NAMES[k]).dofadr[0])
    rotor = int(model.joint(ROTOR_JOINT.format(k)).dofadr[0])
    return model, link, rotor


def _inertias(model: mujoco.MjModel, link: int, rotor: int) -> tuple[float, float]:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    assert M[link, rotor] == 0.0  # the rotor's inertia is its own (the reduced model)
    return float(M[rotor, rotor]), float(M[link, link])


def _free_response(model: mujoco.MjModel, link: int, rotor: int,
                   duration: float) -> tuple[np.ndarray, np.ndarray]:
    """θ - q over time after releasing a wound-up flex spline from rest."""
    data = mujoco.MjData(model)
    theta = int(model.jnt_qposadr[model.dof_jntid[rotor]])
    q = int(model.jnt_qposadr[model.dof_jntid[link]])
    data.qpos[theta] = DEFLECTION
    n = int(round(duration / model.opt.timestep))
    x = np.empty(n)
    for i in range(n):
        mujoco.mj_step(model, data)
        x[i] = data.qpos[theta] - data.qpos[q]
    t = (np.arange(n) + 1) * model.opt.timestep
    return t, x


def _zero_crossing_frequency(t: np.ndarray, x: np.ndarray, min_crossings: int) -> float:
    """Angular frequency [rad/s] from the mean spacing of the zero crossings (linear
    interpolation between samples): consecutive crossings are half a period apart."""
    s = np.flatnonzero(np.sign(x[:-1]) != np.sign(x[1:]))
    tc = t[s] - x[s] * (t[s + 1] - t[s]) / (x[s + 1] - x[s])
    assert len(tc) >= min_crossings, f"only {len(tc)} zero crossings"
    half_period = float(np.diff(tc).mean())
    return float(np.pi / half_period)


@pytest.mark.parametrize("k", range(6))
def test_two_mass_resonance_matches_the_analytic_formula(k: int) -> None:
    undamped = replace(HARMONIC_DRIVE, damping=ZERO6)
    model, link, rotor = _single_elastic_joint(k, undamped)
    j_m, j_l = _inertias(model, link, rotor)
    assert j_m == pytest.approx(ARMATURE[k] + 1e-6)  # the armature + the rotor body's own
    kk = HARMONIC_DRIVE.stiffness[k]
    w = float(np.sqrt(kk * (1.0 / j_m + 1.0 / j_l)))
    assert w * DT_FINE < 0.3
    t, x = _free_response(model, link, rotor, duration=20 * 2 * np.pi / w)
    measured = _zero_crossing_frequency(t, x, 39)
    assert measured == pytest.approx(w, rel=FREQ_TOL), (k, j_m, j_l, measured, w)
    # momentum is conserved: the relative coordinate swings symmetrically about 0
    assert np.abs(x).max() == pytest.approx(DEFLECTION, rel=0.02)


def test_damped_two_mass_joint_decays_at_its_damping_ratio() -> None:
    k = 1  # the shoulder: J_m = 0.4, J_l ~ 2 kg m^2 at q = 0 (arm stretched up)
    model, link, rotor = _single_elastic_joint(k, HARMONIC_DRIVE)
    j_m, j_l = _inertias(model, link, rotor)
    kk, d = HARMONIC_DRIVE.stiffness[k], HARMONIC_DRIVE.damping[k]
    j_red = j_m * j_l / (j_m + j_l)
    w = float(np.sqrt(kk / j_red))
    zeta = d / (2.0 * float(np.sqrt(kk * j_red)))
    t, x = _free_response(model, link, rotor, duration=8 * 2 * np.pi / w)
    w_d = w * np.sqrt(1 - zeta**2)
    assert _zero_crossing_frequency(t, x, 15) == pytest.approx(w_d, rel=FREQ_TOL)
    # logarithmic decrement over the positive peaks: δ = 2π ζ / sqrt(1 - ζ²)
    peaks = [i for i in range(1, len(x) - 1) if x[i - 1] < x[i] >= x[i + 1] and x[i] > 0]
    assert len(peaks) >= 5
    delta = np.log(x[peaks[0]] / x[peaks[4]]) / 4
    assert delta == pytest.approx(2 * np.pi * zeta / np.sqrt(1 - zeta**2), rel=0.05)


def test_harmonic_drive_parameters_are_the_stated_ones() -> None:
    assert HARMONIC_DRIVE.rotor_inertia == ARMATURE
    assert all(1e4 <= k <= 1e5 for k in HARMONIC_DRIVE.stiffness)
    for k, j, d in zip(HARMONIC_DRIVE.stiffness, ARMATURE, HARMONIC_DRIVE.damping, strict=True):
        assert d == pytest.approx(2 * 0.05 * np.sqrt(k * j))
    with pytest.raises(ValueError, match="stiffness"):
        JointElasticity(ZERO6, ZERO6)
    with pytest.raises(ValueError, match="zeta"):
        harmonic_drive(zeta=-0.1)


def test_elastic_plant_has_motor_side_torque_friction_and_encoders() -> None:
    sim = Simulator("revolute_r30", REALISTIC_ELASTIC)
    m, ix = sim.model, sim.index
    assert ix.elastic and not Simulator("revolute_r30", REALISTIC).index.elastic
    # torque on the rotors; their armature = the rotor inertia, the links keep none
    assert [int(m.actuator_trnid[a, 0]) for a in range(6)] == [
        int(m.joint(ROTOR_JOINT.format(k)).id) for k in range(6)]
    np.testing.assert_array_equal(m.dof_armature[ix.motor_dof], ARMATURE)
    np.testing.assert_array_equal(m.dof_armature[ix.arm_dof], 0.0)
    np.testing.assert_array_equal(m.dof_damping[ix.motor_dof], REALISTIC.joint_damping)
    np.testing.assert_array_equal(m.dof_frictionloss[ix.motor_dof], REALISTIC.joint_coulomb)
    np.testing.assert_array_equal(m.dof_frictionloss[ix.arm_dof], 0.0)
    # at rest the link is at the scene's start and the encoders read it plus g(q)/k
    st = sim.joint_state()
    q_link, dq_link = sim.link_state()
    np.testing.assert_allclose(q_link, sim.scene.start_q, atol=1e-12)
    wind_up = st.q - q_link
    assert np.abs(wind_up[1:3]).max() > 1e-4  # shoulder and elbow carry the arm's weight
    data = mujoco.MjData(m)
    data.qpos[:] = sim.data.qpos
    mujoco.mj_forward(m, data)
    np.testing.assert_allclose(wind_up * np.asarray(HARMONIC_DRIVE.stiffness),
                               data.qfrc_bias[ix.arm_dof], rtol=1e-9, atol=1e-9)
    # held for 0.5 s: the state stays bounded and motor and link side stay apart by ~ g/k
    for _ in range(500):
        st, _w = sim.step(sim._hold.torque(st.q, st.dq))
    q_link, dq_link = sim.link_state()
    assert np.abs(st.q - q_link).max() < 5e-3
    assert np.abs(dq_link).max() < 0.05


def test_rigid_plant_has_no_rotors_and_link_state_is_the_joint_state() -> None:
    for mismatch in (DEFAULT, REALISTIC):
        model, ix = build_plant(get_scene("prismatic"), mismatch)
        assert model.ntendon == 0 and not ix.elastic
        assert int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ROTOR_JOINT.format(0))) < 0
    sim = Simulator("prismatic", DEFAULT)
    st, _ = sim.step(np.asarray(sim._hold.torque(sim.joint_state().q, np.zeros(6))))
    q, dq = sim.link_state()
    np.testing.assert_array_equal(q, st.q)
    np.testing.assert_array_equal(dq, st.dq)


def test_an_explicit_spring_too_stiff_for_the_physics_step_is_refused() -> None:
    # today's 1 ms step without substeps: the wrist's mode has ω·dt ~ 2.8 > MAX_OMEGA_DT
    with pytest.raises(ValueError, match="physics substeps"):
        Simulator("prismatic", replace(DEFAULT, joint_elasticity=HARMONIC_DRIVE))
    assert MAX_OMEGA_DT < 2.0
    assert realistic(elastic=True).joint_elasticity is HARMONIC_DRIVE
    assert "harmonic-drive joint elasticity" in REALISTIC_ELASTIC.description()
    assert "elasticity" not in REALISTIC.description()
