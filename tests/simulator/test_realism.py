"""The plant's realism items: each off in today's plant, each doing what it states when on."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from services.simulator.core import Simulator, stribeck_torque
from services.simulator.ft_sensor import FTSensorModel
from services.simulator.mismatch import (
    DEFAULT,
    GENTLE,
    IDEAL,
    MISMATCHES,
    REALISTIC,
    RFT80_FT,
    FTSensorConfig,
    ModelMismatch,
    bolted_attachment,
    realistic,
)

DT = 0.001


def test_gentle_is_todays_plant_and_realistic_states_its_items() -> None:
    assert GENTLE is DEFAULT and MISMATCHES["gentle"] is DEFAULT
    assert "Realism" not in DEFAULT.description()
    text = REALISTIC.description()
    for needle in ("4 physics substeps of 0.25 ms", "sampled and held at 200 Hz",
                   "actuator delay 1 ms", "Stribeck", "low-pass 30.0 Hz", "delay 5 ms",
                   "grasp stiffness (100000.0, 1000.0)"):
        assert needle in text, needle


def test_bolted_attachment_is_lightly_damped() -> None:
    (k, kr), (c, cr) = bolted_attachment(1e5)
    assert (k, kr) == (1e5, pytest.approx(1e3))
    assert c / (2 * np.sqrt(k * 0.3)) == pytest.approx(0.05)
    assert cr / (2 * np.sqrt(kr * 3e-3)) == pytest.approx(0.05)


def test_realism_parameters_are_validated() -> None:
    with pytest.raises(ValueError, match="physics_substeps"):
        ModelMismatch("x", physics_substeps=0)
    with pytest.raises(ValueError, match="timeconst"):
        ModelMismatch("x", physics_substeps=4, attachment_solref=(0.0004, 1.0))
    ModelMismatch("x", physics_substeps=4, attachment_solref=(0.0005, 1.0))
    with pytest.raises(ValueError, match="actuator_delay"):
        ModelMismatch("x", actuator_delay_steps=-1)
    with pytest.raises(ValueError, match="sample_period"):
        FTSensorConfig(sample_period_steps=0)


def test_rft80_sensor_holds_filters_and_delays_as_stated() -> None:
    """200 Hz output held, 30 Hz first-order on-board filter, 5 ms transport delay."""
    cfg = RFT80_FT
    assert cfg.sample_rate_hz == 200.0
    s = FTSensorModel(replace(cfg, noise_force_std=0.0, noise_torque_std=0.0, bias=(0.0,) * 6),
                      DT, np.random.default_rng(0))
    s.measure(np.zeros(6))
    out, ages = [], []
    for _ in range(60):
        out.append(s.measure(np.ones(6))[0])
        ages.append(s.age_steps)
    y = np.array(out)
    # the filter's own response at 1 kHz (sample instants every 5 calls, from call 0)
    tau = 1.0 / (2 * np.pi * 30.0)
    a = DT / (DT + tau)
    filt = np.concatenate([[0.0], 1 - (1 - a) ** np.arange(1, 61)])
    # call j (0-based, the step input from call 1) returns the sample taken at
    # 5 * floor((j + 1 - 5) / 5) (the hold), transported 5 calls
    for j in range(60):
        src = j + 1 - 5
        expect = 0.0 if src < 0 else filt[5 * (src // 5)]
        assert y[j] == pytest.approx(expect), j
    assert set(np.diff(np.flatnonzero(np.diff(y) != 0))) == {5}  # a new value every 5 ms
    assert min(ages[10:]) == 5 and max(ages[10:]) == 9  # transport 5 ms + 0..4 ms on hold
    # the stated cutoff: a 30 Hz sine through the sensor (hold off) comes out at -3 dB
    f = FTSensorModel(replace(cfg, noise_force_std=0.0, noise_torque_std=0.0, bias=(0.0,) * 6,
                              sample_period_steps=1, delay_steps=0), DT, np.random.default_rng(0))
    t = np.arange(3000) * DT
    x = np.sin(2 * np.pi * 30.0 * t)
    yy = np.array([f.measure(np.full(6, v))[0] for v in x])[1000:]
    assert np.sqrt(2) * yy.std() == pytest.approx(1 / np.sqrt(2), rel=0.06)


def test_todays_sensor_age_is_its_delay() -> None:
    s = FTSensorModel(DEFAULT.ft, DT, np.random.default_rng(0))
    for _ in range(5):
        s.measure(np.zeros(6))
    assert s.age_steps == DEFAULT.ft.delay_steps


def test_actuator_delay_shifts_the_torque_by_whole_steps() -> None:
    """The delayed plant under u_0, u_1, ... = the undelayed plant under hold_0, u_0, u_1, ..."""
    delayed = Simulator("door_free", replace(IDEAL, actuator_delay_steps=1))
    plain = Simulator("door_free", IDEAL)
    rng = np.random.default_rng(4)
    hold0 = plain.data.ctrl[:6].copy()
    u = [hold0 + rng.normal(size=6) * 5.0 for _ in range(30)]
    a = [delayed.step(x)[0] for x in u]
    b = [plain.step(x)[0] for x in [hold0, *u[:-1]]]
    for sa, sb in zip(a, b, strict=True):
        assert np.array_equal(sa.q, sb.q) and np.array_equal(sa.tau_measured, sb.tau_measured)


def test_stribeck_term() -> None:
    ex, vs = np.full(6, 2.0), 0.05
    assert np.array_equal(stribeck_torque(np.zeros(6), ex, vs), np.zeros(6))
    small = stribeck_torque(np.full(6, 0.02), ex, vs)
    assert small == pytest.approx(-2.0 * np.exp(-(0.4**2)) * np.tanh(4.0))
    assert stribeck_torque(np.full(6, -0.02), ex, vs) == pytest.approx(-small)
    assert np.abs(stribeck_torque(np.full(6, 0.5), ex, vs)).max() < 1e-40  # gone at speed


def test_friction_spread_and_stribeck_in_the_headline() -> None:
    m = realistic()
    assert m.joint_coulomb[0] == pytest.approx(3 * 2.0 * 1.2)
    assert len(set(np.round(np.divide(m.joint_coulomb, DEFAULT.joint_coulomb), 6))) == 6
    assert np.divide(m.joint_stribeck, m.joint_coulomb) == pytest.approx([0.5] * 6)
    assert realistic(friction=1.0).joint_coulomb == DEFAULT.joint_coulomb
    assert not realistic(friction=1.0).has_stribeck


def _contact_force(sub: int, steps: int = 900) -> np.ndarray:
    m = replace(realistic(k=3e5), physics_substeps=sub)
    sim = Simulator("revolute_r30", m)
    push = np.array([0.0, 8.0, -6.0, 1.0, 1.0, 0.5])
    f = []
    for k in range(steps):
        tau = sim._hold.torque(sim.data.qpos[:6], sim.data.qvel[:6]) + push * (k >= 100)
        sim.step(tau)
        f.append(np.linalg.norm(sim.ground_truth().wrench_true[:3]))
    return np.array(f)


@pytest.mark.slow
def test_stiff_attachment_converges_in_the_physics_step() -> None:
    """Stiffest cell (3e5 N/m, 3e3 N m/rad, zeta 0.05): halving the physics step (4 -> 8
    substeps) changes the contact force by < 5 %."""
    a, b = _contact_force(4), _contact_force(8)
    assert np.isfinite(a).all() and a[100:].max() > 5.0
    assert abs(a.max() - b.max()) < 0.05 * b.max()
    assert np.sqrt(np.mean((a - b) ** 2)) < 0.05 * np.sqrt(np.mean(b**2))


@pytest.mark.slow
def test_attachment_stiffness_is_the_stated_one() -> None:
    """A static 20 N along the door's hinge axis moves the tool against the fixture mount by
    F / k: the weld in series with the grasp springs does not soften the stated 3e5 N/m."""
    import mujoco

    m = realistic(k=3e5)
    m = replace(m, ft=replace(m.ft, noise_force_std=0.0, noise_torque_std=0.0))
    rel = []
    for force in (0.0, 20.0):
        sim = Simulator("revolute_r30", m)
        mount = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_SITE, "fx_mount")
        for _ in range(1000):
            sim.data.xfrc_applied[sim.index.tool_body, :3] = (0.0, 0.0, force)
            sim.step(sim._hold.torque(sim.data.qpos[:6], sim.data.qvel[:6]))
        mujoco.mj_kinematics(sim.model, sim.data)
        rel.append(sim.data.site_xpos[sim.index.tcp_site] - sim.data.site_xpos[mount])
    k_eff = 20.0 / abs(rel[1][2] - rel[0][2])
    assert k_eff == pytest.approx(3e5, rel=0.05)
