"""Synthetic demonstrations with known ground truth (for tests and bench/identify.py).

Poses follow T_i = exp(alpha_i V) T_start with V the unit screw twist of the ground truth in
the base frame (se3.twist_from_screw), alpha along a minimum-jerk profile; then noise
(position in the base frame, orientation in the tool frame) and, optionally, excursions
off the path in short bursts during which the environment pushes back with a wrench
proportional to the excursion (what an attached robot's F/T sensor reads). Outside the
bursts the wrench is sensor noise only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3
from screwrail.reference import PAPER_TABLE1_PATH

Array = NDArray[np.float64]

TABLE1_PATH = PAPER_TABLE1_PATH
START_POSITION = np.array([0.55, 0.05, 0.35])  # [m] a TCP pose in front of an Indy7-class arm
START_RPY = (np.pi, 0.1, 0.3)  # tool pointing down, slightly tilted and yawed


@dataclass(frozen=True)
class NoiseModel:
    """Measurement noise and off-path excursions (sigma per axis)."""

    position: float = 0.5e-3  # [m]
    orientation: float = np.deg2rad(0.2)  # [rad] per axis of the rotation vector
    force: float = 1.0  # [N] per axis
    moment: float = 0.1  # [Nm] per axis
    excursion_fraction: float = 0.10  # share of samples in excursion bursts
    excursion_position: float = 0.015  # [m] peak displacement off the path
    excursion_orientation: float = np.deg2rad(2.0)  # [rad] peak rotation off the path
    burst_length: int = 8  # samples per excursion burst
    stiffness: float = 2000.0  # [N/m] environment stiffness (force per displacement)
    rotational_stiffness: float = 300.0  # [Nm/rad]


NOISE_FREE = NoiseModel(0.0, 0.0, 0.0, 0.0, 0.0)
BENCH_NOISE = NoiseModel()
VISION_NOISE = NoiseModel(0.02, np.deg2rad(3.0), 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GroundTruth:
    """A 1-DoF constraint in the robot base frame and the demonstrated travel."""

    kind: str  # "prismatic" | "revolute" | "helical"
    T_start: Array  # (4, 4)
    axis: Array  # (3,) unit, base frame
    point: Array | None  # (3,) axis point nearest the start position; None if prismatic
    pitch: float | None  # [m/rad]; None if prismatic
    travel: float  # alpha_end: [m] if prismatic, [rad] otherwise

    @property
    def radius(self) -> float | None:
        if self.point is None:
            return None
        return float(np.linalg.norm(self.point - self.T_start[:3, 3]))

    @property
    def twist(self) -> Array:
        """Unit screw twist (v, w) in the base frame (eq. 3)."""
        return se3.twist_from_screw(self.axis, self.point, self.pitch or 0.0)


@dataclass(frozen=True)
class Demonstration:
    t: Array  # (n,) [s]
    poses: Array  # (n, 4, 4) measured T_base_tcp
    wrenches: Array  # (n, 6) measured (f, n)
    true_poses: Array  # (n, 4, 4)
    excursion: NDArray[np.bool_]  # (n,) True inside excursion bursts


def start_pose(position: ArrayLike = START_POSITION) -> Array:
    roll, pitch, yaw = START_RPY
    R = (
        se3.so3_exp(np.array([0, 0, yaw]))
        @ se3.so3_exp(np.array([0, pitch, 0]))
        @ se3.so3_exp(np.array([roll, 0, 0]))
    )
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, position
    return T


def _radial(axis: Array, angle: float) -> Array:
    """A unit vector normal to `axis` at `angle` around it."""
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return np.cos(angle) * e1 + np.sin(angle) * np.cross(axis, e1)


def make_truth(
    kind: str,
    axis: ArrayLike,
    radius: float | None = None,
    pitch: float | None = None,
    travel: float = 0.2,
    T_start: Array | None = None,
    radial_angle: float = 0.7,
) -> GroundTruth:
    """Ground truth with the axis at `radius` from the start position."""
    T = start_pose() if T_start is None else T_start
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    if kind == "prismatic":
        return GroundTruth(kind, T, a, None, None, travel)
    assert radius is not None
    point = T[:3, 3] + radius * _radial(a, radial_angle)
    return GroundTruth(kind, T, a, point, 0.0 if pitch is None else pitch, travel)


def table1_truths(pitch_unit: str = "per_rev") -> list[tuple[int, GroundTruth]]:
    """The eight Table I constraints. Travel: 0.20 m, 40 deg (revolute), 90 deg (helical).

    The paper prints h in cm without saying per radian or per revolution: pitch_unit
    "per_rev" reads it as a lead (h = lead / 2 pi, m/rad), "per_rad" as cm/rad.
    """
    rows = json.loads(TABLE1_PATH.read_text())["rows"]
    out = []
    for row in rows:
        S = np.array(row["S_gt"], dtype=np.float64)
        if row["type"] == "prismatic":
            out.append((row["id"], make_truth("prismatic", S, travel=0.20)))
            continue
        r = row["r_gt"] / 100.0
        h_cm = float(row["h_gt"])
        h = h_cm / 100.0 / (2 * np.pi) if pitch_unit == "per_rev" else h_cm / 100.0
        travel = np.deg2rad(40.0) if row["type"] == "revolute" else np.deg2rad(90.0)
        out.append((row["id"], make_truth(row["type"], S, r, h, travel)))
    return out


def synthesize(
    truth: GroundTruth,
    noise: NoiseModel,
    rng: np.random.Generator,
    n: int = 600,
    duration: float = 6.0,
) -> Demonstration:
    """Sample a demonstration of `truth` (minimum-jerk travel) with `noise`."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    alpha = truth.travel * (10 * s**3 - 15 * s**4 + 6 * s**5)
    V = truth.twist
    true_poses = se3.exp(alpha[:, None] * V) @ truth.T_start
    poses = true_poses.copy()
    wrench = np.concatenate(
        [rng.normal(0, noise.force, (n, 3)), rng.normal(0, noise.moment, (n, 3))], axis=1
    )
    excursion = np.zeros(n, dtype=bool)
    n_bursts = int(round(noise.excursion_fraction * n / max(noise.burst_length, 1)))
    if n_bursts:
        starts = rng.choice(np.arange(5, n - noise.burst_length - 5), n_bursts, replace=False)
        for k0 in starts:
            k = np.arange(k0, k0 + noise.burst_length)
            excursion[k] = True
            bump = np.sin(np.pi * (np.arange(noise.burst_length) + 0.5) / noise.burst_length)
            for j, b in zip(k, bump, strict=True):
                p = true_poses[j, :3, 3]
                if truth.point is None:
                    out = _radial(truth.axis, 0.3)
                else:
                    rel = p - truth.point
                    out = rel - (rel @ truth.axis) * truth.axis
                    out /= np.linalg.norm(out)
                d = b * noise.excursion_position * out
                phi = b * noise.excursion_orientation * np.cross(truth.axis, out)
                poses[j, :3, 3] += d
                poses[j, :3, :3] = se3.so3_exp(phi) @ poses[j, :3, :3]
                wrench[j, :3] += -noise.stiffness * d
                wrench[j, 3:] += -noise.rotational_stiffness * phi
    poses[:, :3, 3] += rng.normal(0, noise.position, (n, 3))
    poses[:, :3, :3] = poses[:, :3, :3] @ se3.so3_exp(rng.normal(0, noise.orientation, (n, 3)))
    return Demonstration(t, poses, wrench, true_poses, excursion)


def with_travel(truth: GroundTruth, travel: float) -> GroundTruth:
    return replace(truth, travel=travel)


@dataclass(frozen=True)
class CorrelatedNoise:
    """Time-correlated pose errors: AR(1) noise plus a slow sinusoidal wobble (sigma per axis).

    What a compliant grasp, controller dynamics or a careful operator's slow wobble leave on
    a demonstration: neighbouring samples err alike, so residuals are not independent.
    """

    position: float = 0.5e-3  # [m] stationary sigma of the AR(1) position error per axis
    orientation: float = np.deg2rad(0.2)  # [rad] stationary sigma of the AR(1) rotation error
    phi: float = 0.95  # AR(1) coefficient from sample to sample (tau = (1 + phi) / (1 - phi))
    wobble_position: float = 0.5e-3  # [m] amplitude of the wobble (random direction)
    wobble_orientation: float = np.deg2rad(0.2)  # [rad] amplitude of the rotational wobble
    wobble_cycles: float = 1.5  # wobble periods over the demonstration (random phase)


def _ar1(rng: np.random.Generator, n: int, dim: int, sigma: float, phi: float) -> Array:
    e = rng.normal(0.0, sigma * np.sqrt(1.0 - phi**2), (n, dim))
    x = np.empty((n, dim))
    x[0] = rng.normal(0.0, sigma, dim)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def add_correlated_noise(poses: Array, noise: CorrelatedNoise, rng: np.random.Generator) -> Array:
    """poses (n, 4, 4) with `noise` added: position in the base frame, rotation in the tool."""
    n = len(poses)
    s = np.linspace(0.0, 1.0, n)
    wave = np.sin(2 * np.pi * noise.wobble_cycles * s + rng.uniform(0.0, 2 * np.pi))
    dp = _ar1(rng, n, 3, noise.position, noise.phi)
    dp += noise.wobble_position * wave[:, None] * _unit(rng.normal(size=3))
    dr = _ar1(rng, n, 3, noise.orientation, noise.phi)
    dr += noise.wobble_orientation * wave[:, None] * _unit(rng.normal(size=3))
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, :3, 3] += dp
    out[:, :3, :3] = out[:, :3, :3] @ se3.so3_exp(dr)
    return out


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v)


def grasp_deflected(poses: Array, wrenches: Array, stiffness: tuple[float, float]) -> Array:
    """TCP poses of a compliant grasp: T_object exp(-C w) (compliance.py, wrench at the TCP)."""
    kt, kr = stiffness
    W = np.asarray(wrenches, dtype=np.float64)
    delta = -np.concatenate([W[:, :3] / kt, W[:, 3:] / kr], axis=1)
    return np.asarray(poses @ se3.exp(delta), dtype=np.float64)


def tangent_in_tool(truth: GroundTruth) -> Array:
    """Unit direction of the start pose's velocity along the truth, in the tool frame."""
    R = truth.T_start[:3, :3]
    V = truth.twist
    v = V[:3] + np.cross(V[3:], truth.T_start[:3, 3])  # velocity of the TCP's origin, base
    return np.asarray(R.T @ (v / np.linalg.norm(v)), dtype=np.float64)


def compliant_demonstration(
    truth: GroundTruth,
    stiffness: tuple[float, float],
    moment_slope: float,
    rng: np.random.Generator,
    n: int = 600,
    position_noise: float = 0.1e-3,
    orientation_noise: float = np.deg2rad(0.05),
) -> Demonstration:
    """A demonstration through a compliant grasp whose moment grows with the travel.

    The moment about the tool's tangent direction is moment_slope [N m per unit of travel]
    times the travel (a door's hinge friction and the operator's push changing along the arc),
    plus 1 N / 0.1 N m sensor noise; the TCP is deflected by -C w (grasp_deflected), so it
    tilts at moment_slope / k_r per radian: a fake pitch ~ r moment_slope / k_r.
    """
    clean = synthesize(truth, NOISE_FREE, rng, n)
    s = np.linspace(0.0, 1.0, n)
    alpha = truth.travel * (10 * s**3 - 15 * s**4 + 6 * s**5)
    wrench = np.concatenate([rng.normal(0, 1.0, (n, 3)), rng.normal(0, 0.1, (n, 3))], axis=1)
    wrench[:, 3:] += moment_slope * alpha[:, None] * tangent_in_tool(truth)
    poses = grasp_deflected(clean.true_poses, wrench, stiffness)
    poses[:, :3, 3] += rng.normal(0, position_noise, (n, 3))
    poses[:, :3, :3] = poses[:, :3, :3] @ se3.so3_exp(rng.normal(0, orientation_noise, (n, 3)))
    return Demonstration(clean.t, poses, wrench, clean.true_poses, clean.excursion)


@dataclass(frozen=True)
class TrackerNoise:
    """What a camera or VR tracker leaves on a demonstration (per-axis sigmas).

    White noise is AR(1)-correlated from frame to frame (`phi`); systematic errors stay within
    half of the tracker prior (config.TRACKER_PRIOR): a depth scale error that grows with the
    distance from the camera, an orientation drift that grows with the travel, an axial drift
    that grows with the turn, and a compression of large rotations. Single frames flip their
    orientation by 16-45 degrees.
    """

    position: float = 0.015  # [m]
    orientation: float = np.deg2rad(6.0)  # [rad]
    phi: float = 0.5  # AR(1) coefficient of the white part, frame to frame
    depth_scale: float = 0.02  # relative error of the distance from the camera
    orientation_drift: float = np.deg2rad(1.0) / 0.5  # [rad per m of travel]
    axial_drift: float = 0.005 / np.deg2rad(60.0)  # [m per rad of turn]
    compression: float = 0.95  # measured rotation angle from the start / true angle
    flip_fraction: float = 0.02  # share of single frames whose orientation flips
    flip_angle: tuple[float, float] = (np.deg2rad(16.0), np.deg2rad(45.0))  # [rad]


def open_and_close(n: int, travel: float, hold: float = 0.15, rest: float = 0.05) -> Array:
    """alpha (n,): rest, minimum-jerk out to `travel`, hold (pause), back to 0, rest."""
    k_rest, k_hold = int(rest * n), int(hold * n)
    k_move = (n - 2 * k_rest - k_hold) // 2
    s = np.linspace(0.0, 1.0, k_move)
    out = travel * (10 * s**3 - 15 * s**4 + 6 * s**5)
    parts = [np.zeros(k_rest), out, np.full(k_hold, travel), out[::-1]]
    alpha = np.concatenate(parts)
    return np.concatenate([alpha, np.zeros(n - len(alpha))])


def tracked_demonstration(
    truth: GroundTruth,
    noise: TrackerNoise,
    rng: np.random.Generator,
    n: int = 300,
    rate: float = 30.0,
    there_and_back: bool = True,
) -> Demonstration:
    """A vision-tracked demonstration of `truth` (no wrench: zeros), open-and-close with a
    pause by default; `excursion` marks the flipped frames."""
    t = np.arange(n) / rate
    if there_and_back:
        alpha = open_and_close(n, truth.travel)
    else:
        s = np.linspace(0.0, 1.0, n)
        alpha = truth.travel * (10 * s**3 - 15 * s**4 + 6 * s**5)
    V = truth.twist
    true_poses = se3.exp(alpha[:, None] * V) @ truth.T_start
    poses = true_poses.copy()
    p0 = truth.T_start[:3, 3]
    p = true_poses[:, :3, 3]
    camera_dir = _unit(rng.normal(size=3))
    camera = p0 - 1.5 * camera_dir
    dist = np.linalg.norm(p - camera, axis=1)
    travel = np.linalg.norm(p - p0, axis=1)
    dp = _ar1(rng, n, 3, noise.position, noise.phi)
    dp += noise.depth_scale * (dist - dist[0])[:, None] * camera_dir
    if truth.point is not None:
        dp += noise.axial_drift * np.abs(alpha)[:, None] * truth.axis
    poses[:, :3, 3] = p + dp
    R_true = true_poses[:, :3, :3]
    R0 = truth.T_start[:3, :3]
    rel = se3.so3_log(np.einsum("nij,kj->nik", R_true, R0))  # R_i R0^T
    R_meas = se3.so3_exp(noise.compression * rel) @ R0
    drift_axis = _unit(rng.normal(size=3))
    R_meas = se3.so3_exp(noise.orientation_drift * travel[:, None] * drift_axis) @ R_meas
    R_meas = R_meas @ se3.so3_exp(_ar1(rng, n, 3, noise.orientation, noise.phi))
    flipped = rng.random(n) < noise.flip_fraction
    k = int(flipped.sum())
    if k:
        angles = rng.uniform(*noise.flip_angle, k)
        axes = rng.normal(size=(k, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        R_meas[flipped] = R_meas[flipped] @ se3.so3_exp(angles[:, None] * axes)
    poses[:, :3, :3] = R_meas
    return Demonstration(t, poses, np.zeros((n, 6)), true_poses, flipped)


def tracked_truths(rng: np.random.Generator) -> list[GroundTruth]:
    """A drawer, a door and a helix of random size, axis and start pose (tracked-data cases).

    Drawer: 0.3-0.5 m. Door: radius 0.3-0.8 m, 60-90 deg. Helix: radius 0.08-0.15 m, pitch
    60-100 mm/rad (2-3x the tracker prior's 28.6 mm/rad floor), 120-170 deg.
    """
    T = start_pose(START_POSITION + rng.uniform(-0.1, 0.1, 3)) @ se3.exp(
        np.concatenate([np.zeros(3), rng.normal(0, 0.3, 3)]))
    axis = _unit(rng.normal(size=3))
    return [
        make_truth("prismatic", axis, travel=float(rng.uniform(0.3, 0.5)), T_start=T),
        make_truth("revolute", axis, float(rng.uniform(0.3, 0.8)), 0.0,
                   float(np.deg2rad(rng.uniform(60, 90))), T_start=T,
                   radial_angle=float(rng.uniform(0, 2 * np.pi))),
        make_truth("helical", axis, float(rng.uniform(0.08, 0.15)),
                   float(rng.uniform(0.06, 0.10)), float(np.deg2rad(rng.uniform(120, 170))),
                   T_start=T, radial_angle=float(rng.uniform(0, 2 * np.pi))),
    ]
