"""Emulated human operator (pure core on simulated time): desired TCP poses for a task.

The operator means to move the handle along the task's screw path, T(theta) = exp([S] theta)
T_start (`tasks.py`), with a minimum-jerk progress theta(tau) over the task's duration, and
gets it wrong the way people do; every imperfection is a field of `OperatorProfile` and all
randomness comes from one seed:

- path approximated badly: a misjudged axis (tilted by `axis_error`), positions blended
  towards straight chords of the (believed) path (`chord_blend`, `chord_segments`), the
  orientation lagging the position (first-order lag `orientation_lag`) and falling short
  of it (`orientation_gain`);
- tremor: three sinusoids per channel at frequencies drawn in `tremor_band` (8-12 Hz);
- slow drift: a constant velocity in a random direction (and a slow rotation);
- uneven speed: the progress rate modulated by slow random sinusoids (`speed_variation`);
- pauses: `pauses` spontaneous stops at random points of the motion.

Haptic feedback (`on_haptic`): after `reaction_delay` the operator stops, holds still for
`haptic_wait` seconds (a new warning while waiting restarts the wait), then resumes — the
behaviour the paper describes for its operator (section IV-A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

import se3
from services.operator_bridge.protocol import Buttons
from services.operator_bridge.tasks import TaskParams

Array = NDArray[np.float64]


class Phase(StrEnum):
    LEAD_IN = "lead_in"  # holding still at the start, dead-man held
    MOVING = "moving"
    PAUSED = "paused"  # a spontaneous pause
    HAPTIC_WAIT = "haptic_wait"  # stopped after a haptic warning
    DONE = "done"  # travel completed, holding still


@dataclass(frozen=True, slots=True)
class OperatorProfile:
    """How (im)perfectly the operator moves. Zero everywhere = a perfect operator.

    chord_blend: 0 = positions on the (believed) path, 1 = on its straight chords.
    chord_segments: number of chords approximating the path.
    axis_error: [rad] tilt of the operator's idea of the screw axis (random direction).
    orientation_lag: [s] time constant by which the orientation follows the progress.
    orientation_gain: fraction of the path's rotation the operator actually applies.
    tremor_position: [m] amplitude of each of three position tremor components.
    tremor_rotation: [rad] amplitude of each of three rotation tremor components.
    tremor_band: [Hz] range the tremor frequencies are drawn from.
    drift_speed: [m/s] constant drift velocity (random direction) from the first step.
    drift_rotation_speed: [rad/s] constant rotational drift (random axis).
    speed_variation: 0..0.9, relative modulation of the progress rate (0.2-0.8 Hz).
    pauses: number of spontaneous pauses during the motion.
    pause_duration: [s] range of a spontaneous pause's duration.
    reaction_delay: [s] from a haptic warning to stopping.
    haptic_wait: [s] held still after stopping for a haptic warning.
    lead_in: [s] held still at the start before moving.
    time_scale: multiplies the task's duration (a careful operator is slower).
    identify: press `identify` when starting to move and again when done.
    constrain: press `constrain` when starting to move.
    press_duration: [s] a button press lasts this long.
    """

    name: str = "perfect"
    chord_blend: float = 0.0
    chord_segments: int = 1
    axis_error: float = 0.0
    orientation_lag: float = 0.0
    orientation_gain: float = 1.0
    tremor_position: float = 0.0
    tremor_rotation: float = 0.0
    tremor_band: tuple[float, float] = (8.0, 12.0)
    drift_speed: float = 0.0
    drift_rotation_speed: float = 0.0
    speed_variation: float = 0.0
    pauses: int = 0
    pause_duration: tuple[float, float] = (0.5, 1.5)
    reaction_delay: float = 0.25
    haptic_wait: float = 3.0
    lead_in: float = 1.0
    time_scale: float = 1.0
    identify: bool = False
    constrain: bool = False
    press_duration: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= self.chord_blend <= 1.0:
            raise ValueError(f"chord_blend must be in [0, 1], got {self.chord_blend}")
        if self.chord_segments < 1:
            raise ValueError(f"chord_segments must be >= 1, got {self.chord_segments}")
        if not 0.0 <= self.speed_variation <= 0.9:
            raise ValueError(f"speed_variation must be in [0, 0.9], got {self.speed_variation}")
        if not (0.0 < self.tremor_band[0] <= self.tremor_band[1]):
            raise ValueError(f"tremor_band must be 0 < lo <= hi [Hz], got {self.tremor_band}")
        for name in ("orientation_lag", "reaction_delay", "haptic_wait", "lead_in", "pauses"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.time_scale <= 0:
            raise ValueError(f"time_scale must be > 0, got {self.time_scale}")


PERFECT = OperatorProfile()

CAREFUL = OperatorProfile(
    name="careful",
    chord_blend=0.15,
    chord_segments=6,
    axis_error=math.radians(1.0),
    orientation_lag=0.1,
    orientation_gain=0.98,
    tremor_position=0.0003,
    tremor_rotation=0.001,
    drift_speed=0.0005,
    drift_rotation_speed=0.001,
    speed_variation=0.2,
    time_scale=1.5,
    identify=True,
)
"""For identification: slow, close to the path, presses identify at start and end."""

CARELESS = OperatorProfile(
    name="careless",
    chord_blend=1.0,
    chord_segments=1,
    axis_error=math.radians(6.0),
    orientation_lag=0.6,
    orientation_gain=0.7,
    tremor_position=0.0015,
    tremor_rotation=0.006,
    drift_speed=0.004,
    drift_rotation_speed=0.01,
    speed_variation=0.5,
    pauses=1,
)
"""Dangerous commands: a straight chord instead of the arc, lagging and short rotation."""

PROFILES = {p.name: p for p in (PERFECT, CAREFUL, CARELESS)}


@dataclass(frozen=True, eq=False)
class OperatorSample:
    """What the operator commands at time t.

    t: simulated time [s].
    T_base_tcp: (4, 4) desired TCP pose, base frame.
    buttons: button levels.
    phase: what the operator is doing.
    theta: intended progress along the task (m or rad).
    theta_orientation: progress the orientation corresponds to (lagging, scaled).
    """

    t: float
    T_base_tcp: Array
    buttons: Buttons
    phase: Phase
    theta: float
    theta_orientation: float


def min_jerk(u: float) -> float:
    """Minimum-jerk progress 10u^3 - 15u^4 + 6u^5 on [0, 1] (clamped)."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _random_unit(rng: np.random.Generator, n: int = 1) -> Array:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _tilted(axis: Array, angle: float, rng: np.random.Generator) -> Array:
    perp = np.cross(axis, _random_unit(rng)[0])
    perp /= np.linalg.norm(perp)
    return se3.so3_exp(angle * perp) @ axis


class EmulatedOperator:
    """Deterministic operator: `step(t)` with non-decreasing simulated times."""

    def __init__(self, task: TaskParams, profile: OperatorProfile = CAREFUL, seed: int = 0) -> None:
        self.task = task
        self.profile = profile
        self.seed = seed
        rng = np.random.default_rng(seed)
        p = profile
        self.believed = replace(task, axis=_tilted(task.axis, p.axis_error, rng))
        self.duration = task.duration * p.time_scale
        self._tremor_dirs = _random_unit(rng, 6)
        self._tremor_freq = rng.uniform(*p.tremor_band, size=6)
        self._tremor_phase = rng.uniform(0.0, 2 * math.pi, size=6)
        self._drift_dir = _random_unit(rng)[0]
        self._drift_axis = _random_unit(rng)[0]
        self._speed_freq = rng.uniform(0.2, 0.8, size=3)
        self._speed_phase = rng.uniform(0.0, 2 * math.pi, size=3)
        self._pause_at = np.sort(rng.uniform(0.1, 0.9, size=p.pauses)) * self.duration
        self._pause_len = rng.uniform(*p.pause_duration, size=p.pauses)
        edges = np.linspace(0.0, task.travel, p.chord_segments + 1)
        self._chord_theta = edges
        self._chord_points = np.array([self.believed.pose_at(float(a))[:3, 3] for a in edges])
        self.phase = Phase.LEAD_IN
        self.haptics_received = 0
        self.haptic_stops = 0
        self._t_first: float | None = None
        self._t_prev: float | None = None
        self._tau = 0.0  # operator's task clock [s], 0..duration
        self._theta_rot = 0.0
        self._next_pause = 0
        self._phase_until = math.inf
        self._stop_at: float | None = None
        self._t_move: float | None = None
        self._t_done: float | None = None

    # ---- public ----------------------------------------------------------------------
    def step(self, t: float) -> OperatorSample:
        """Advance to simulated time t [s] and return the commanded sample."""
        if self._t_prev is not None and t < self._t_prev:
            raise ValueError(f"time went backwards: {t} < {self._t_prev}")
        if self._t_first is None:
            self._t_first = t
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._advance(t, dt)
        self._t_prev = t
        theta = self.theta
        p_nom = self._position(theta)
        R_nom = self.believed.pose_at(self._theta_rot * self.profile.orientation_gain)[:3, :3]
        T = np.eye(4)
        T[:3, :3] = se3.so3_exp(self._rotation_noise(t)) @ R_nom
        T[:3, 3] = p_nom + self._position_noise(t)
        return OperatorSample(t, T, self._buttons(t), self.phase, theta, self._theta_rot)

    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None:
        """A vibration warning felt at time t [s]: stop after the reaction delay, wait, resume."""
        self.haptics_received += 1
        if self.phase is Phase.HAPTIC_WAIT:
            self._phase_until = max(self._phase_until, t + self.profile.haptic_wait)
        elif self.phase in (Phase.MOVING, Phase.PAUSED) and self._stop_at is None:
            self._stop_at = t + self.profile.reaction_delay

    @property
    def theta(self) -> float:
        """Intended progress along the task (m or rad)."""
        return self.task.travel * min_jerk(self._tau / self.duration)

    @property
    def finished(self) -> bool:
        """Done moving and the closing button press is over."""
        if self._t_done is None or self._t_prev is None:
            return False
        return self._t_prev >= self._t_done + self._end_press_at() + self.profile.press_duration

    def intended_pose(self, theta: float) -> Array:
        """The (believed-axis, chord-blended) pose for progress theta, orientation on time."""
        T = self.believed.pose_at(theta * self.profile.orientation_gain)
        T[:3, 3] = self._position(theta)
        return T

    # ---- internals -------------------------------------------------------------------
    def _advance(self, t: float, dt: float) -> None:
        p = self.profile
        assert self._t_first is not None
        if self.phase is Phase.MOVING:
            self._tau = min(self.duration, self._tau + dt * self._rate(t - dt))
        if self.phase is not Phase.PAUSED and self.phase is not Phase.HAPTIC_WAIT:
            # the orientation catches up with the progress (frozen while the operator holds)
            gain = 1.0 if p.orientation_lag == 0 else 1.0 - math.exp(-dt / p.orientation_lag)
            self._theta_rot += gain * (self.theta - self._theta_rot)
        if self.phase is Phase.LEAD_IN and t - self._t_first >= p.lead_in:
            self.phase, self._t_move = Phase.MOVING, t
        if self._stop_at is not None and t >= self._stop_at:
            self._stop_at = None
            self.haptic_stops += 1
            self.phase, self._phase_until = Phase.HAPTIC_WAIT, t + p.haptic_wait
        elif self.phase in (Phase.PAUSED, Phase.HAPTIC_WAIT) and t >= self._phase_until:
            self.phase, self._phase_until = Phase.MOVING, math.inf
        if self.phase is Phase.MOVING:
            if self._next_pause < p.pauses and self._tau >= self._pause_at[self._next_pause]:
                self.phase = Phase.PAUSED
                self._phase_until = t + float(self._pause_len[self._next_pause])
                self._next_pause += 1
            elif self._tau >= self.duration:
                self.phase, self._t_done = Phase.DONE, t

    def _rate(self, t: float) -> float:
        a = self.profile.speed_variation
        if a == 0.0:
            return 1.0
        m = float(np.mean(np.sin(2 * math.pi * self._speed_freq * t + self._speed_phase)))
        return 1.0 + a * m

    def _position(self, theta: float) -> Array:
        on_path = self.believed.pose_at(theta)[:3, 3]
        c = self.profile.chord_blend
        if c == 0.0:
            return on_path
        edges = self._chord_theta
        k = int(np.clip(np.searchsorted(edges, theta, side="right") - 1, 0, len(edges) - 2))
        f = (theta - edges[k]) / (edges[k + 1] - edges[k])
        chord = self._chord_points[k] + f * (self._chord_points[k + 1] - self._chord_points[k])
        return (1.0 - c) * on_path + c * chord

    def _waves(self, t: float, amplitude: float, rows: slice) -> Array:
        """Tremor, zero at the first step: the command equals T_start at clutch-in."""
        if amplitude == 0.0 or self._t_first is None:
            return np.zeros(3)
        w, phase = 2 * math.pi * self._tremor_freq[rows], self._tremor_phase[rows]
        s = np.sin(w * t + phase) - np.sin(w * self._t_first + phase)
        return amplitude * (s @ self._tremor_dirs[rows])

    def _elapsed(self, t: float) -> float:
        return 0.0 if self._t_first is None else t - self._t_first

    def _position_noise(self, t: float) -> Array:
        drift = self.profile.drift_speed * self._elapsed(t) * self._drift_dir
        return self._waves(t, self.profile.tremor_position, slice(0, 3)) + drift

    def _rotation_noise(self, t: float) -> Array:
        drift = self.profile.drift_rotation_speed * self._elapsed(t) * self._drift_axis
        return self._waves(t, self.profile.tremor_rotation, slice(3, 6)) + drift

    def _end_press_at(self) -> float:
        return 0.3  # [s] after finishing, the closing identify press

    def _buttons(self, t: float) -> Buttons:
        p = self.profile

        def pressed(t0: float | None) -> bool:
            return t0 is not None and t0 <= t < t0 + p.press_duration

        start = self._t_move
        end = None if self._t_done is None else self._t_done + self._end_press_at()
        return Buttons(
            enable=True,
            clutch=False,
            identify=p.identify and (pressed(start) or pressed(end)),
            constrain=p.constrain and pressed(start),
        )
