"""F/T sensor model and the weight-compensation formula, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from services.simulator.ft_sensor import FTSensorModel, environment_wrench
from services.simulator.mismatch import FTSensorConfig

DT = 0.001


def _model(**kw: object) -> FTSensorModel:
    return FTSensorModel(FTSensorConfig(**kw), DT, np.random.default_rng(0))  # type: ignore[arg-type]


def test_static_weight_only_gives_zero() -> None:
    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    g = np.array([0.0, 0.0, -9.81])
    m, c = 0.9, np.array([0.01, -0.02, 0.08])
    w_s = m * R.T @ g
    # a static tool hanging from its parent: parent pushes -weight, torque -c x weight
    f_mj, n_mj = -w_s, -np.cross(c, w_s)
    assert np.allclose(environment_wrench(f_mj, n_mj, R, m, c, g), 0.0)
    # add an environment force F at point p (sensor frame): parent reaction changes by -F
    F, p = np.array([3.0, -1.0, 2.0]), np.array([0.0, 0.0, 0.13])
    env = environment_wrench(f_mj - F, n_mj - np.cross(p, F), R, m, c, g)
    assert np.allclose(env, np.concatenate([F, np.cross(p, F)]))


def test_low_pass_step_response_is_first_order() -> None:
    fc = 50.0
    s = _model(cutoff_hz=fc)
    s.measure(np.zeros(6))
    tau = 1.0 / (2 * np.pi * fc)
    n = int(round(tau / DT))
    out = [s.measure(np.ones(6)) for _ in range(n)]
    alpha = DT / (DT + tau)
    assert out[-1][0] == pytest.approx(1 - (1 - alpha) ** n)
    assert 0.55 < out[-1][0] < 0.7  # ~63 % after one time constant


def test_delay_is_whole_steps() -> None:
    s = _model(delay_steps=3)
    outs = [s.measure(np.full(6, float(k))) for k in range(10)]
    assert [o[0] for o in outs[3:]] == [float(k) for k in range(7)]


def test_noise_and_bias_statistics() -> None:
    s = _model(noise_force_std=0.5, noise_torque_std=0.01, bias=(1.0, 0, 0, 0, 0, -0.2))
    x = np.array([s.measure(np.zeros(6)) for _ in range(20000)])
    assert x[:, 0].mean() == pytest.approx(1.0, abs=0.02)
    assert x[:, 5].mean() == pytest.approx(-0.2, abs=0.001)
    assert x[:, 1].std() == pytest.approx(0.5, rel=0.05)
    assert x[:, 4].std() == pytest.approx(0.01, rel=0.05)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="cutoff"):
        FTSensorConfig(cutoff_hz=0.0)
    with pytest.raises(ValueError, match="delay"):
        FTSensorConfig(delay_steps=-1)
