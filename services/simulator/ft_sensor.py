"""Wrist F/T sensor: MuJoCo's raw reading -> the wrench our convention puts on the wire.

Convention (docs/architecture.md): the wrench (f, n) the ENVIRONMENT exerts on the TOOL, at the
sensor origin, in the sensor frame, bias- and tool-weight-compensated. MuJoCo's force/torque
sensors on the site ``ft_sensor`` report the wrench the parent (sensor housing) exerts on the
child subtree (tool + payload), in the site frame, weight included. In static equilibrium
    f_parent + f_env + m g_s = 0,  n_parent + n_env + c x (m g_s) = 0,
so f_env = -f_parent - m g_s and n_env = -n_parent - c x m g_s (g_s: gravity in the sensor
frame, c: the tool subtree's COM in the sensor frame). As a real driver, only the static
tool weight is compensated: the tool's inertial forces m a show up while accelerating.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from services.simulator.mismatch import FTSensorConfig

Array = NDArray[np.float64]


def environment_wrench(
    f_mj: Array,
    n_mj: Array,
    R_world_sensor: Array,
    tool_mass: float,
    tool_com: Array,
    gravity: Array,
) -> Array:
    """Environment-on-tool wrench (f, n) (6,) in the sensor frame from MuJoCo's raw reading.

    ``f_mj``/``n_mj``: MuJoCo force/torque sensor (parent on child, site frame);
    ``tool_mass`` [kg] and ``tool_com`` (3,) [m, sensor frame] of the subtree below the sensor;
    ``gravity`` (3,) world [m/s^2].
    """
    wx, wy, wz = tool_mass * (gravity @ R_world_sensor)  # = m R^T g
    cx, cy, cz = tool_com
    out = np.empty(6)
    out[0] = -f_mj[0] - wx
    out[1] = -f_mj[1] - wy
    out[2] = -f_mj[2] - wz
    # n = -n_mj - c x w (np.cross costs ~50 us here; written out)
    out[3] = -n_mj[0] - (cy * wz - cz * wy)
    out[4] = -n_mj[1] - (cz * wx - cx * wz)
    out[5] = -n_mj[2] - (cx * wy - cy * wx)
    return out


class FTSensorModel:
    """Bias, white noise, first-order low-pass, output sample-and-hold and delay on a true
    wrench (pure; 1 call/step).

    The on-board filter runs every step (the sensor's ADC is faster than its output); with
    ``sample_period_steps`` = P > 1 the output is a new filtered sample every P steps, held
    in between, then delayed by ``delay_steps``. ``age_steps`` is the age of the value last
    returned: steps since its strain was filtered (hold + transport delay).
    """

    def __init__(self, config: FTSensorConfig, dt: float, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._bias = np.asarray(config.bias, dtype=float)
        self._std = np.array([config.noise_force_std] * 3 + [config.noise_torque_std] * 3)
        self._noisy = bool(np.any(self._std > 0))
        if config.cutoff_hz is None:
            self._alpha = 1.0
        else:
            tau = 1.0 / (2.0 * np.pi * config.cutoff_hz)
            self._alpha = dt / (dt + tau)
        self._state: Array | None = None
        self._delay: deque[Array] = deque(maxlen=config.delay_steps + 1)
        self._period = config.sample_period_steps
        self._held: Array | None = None
        self._calls = 0
        self._held_at = 0
        self._ages: deque[int] = deque(maxlen=config.delay_steps + 1)
        self.age_steps = 0

    def reset(self) -> None:
        self._state = None
        self._delay.clear()
        self._held = None
        self._calls = 0
        self._held_at = 0
        self._ages.clear()
        self.age_steps = 0

    def measure(self, true_wrench: Array) -> Array:
        """The sensor output (6,) for this step's true wrench (6,)."""
        raw = true_wrench + self._bias
        if self._noisy:
            raw = raw + self._rng.standard_normal(6) * self._std
        if self._state is None or self._alpha >= 1.0:
            self._state = raw.copy()
        else:
            self._state = self._state + self._alpha * (raw - self._state)
        if self._period == 1:
            self._delay.append(self._state)
            self.age_steps = len(self._delay) - 1
            return self._delay[0].copy()
        if self._held is None or self._calls % self._period == 0:
            self._held, self._held_at = self._state, self._calls
        self._delay.append(self._held)
        self._ages.append(self._held_at)
        self.age_steps = self._calls - self._ages[0]
        self._calls += 1
        return self._delay[0].copy()
