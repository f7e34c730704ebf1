"""Geometry from positions alone: line, circle and helix fits of a tracked point.

A tracker's positions are its most accurate part (a marker's centre is seen directly; its
orientation comes from the marker's small extent and can be compressed at large tilts). So
for a rotating joint the axis point and the radius come from the positions:
`circle_about_axis` projects the positions on the plane normal to a given axis direction and
fits a circle there (algebraic fit, then Gauss-Newton on the geometric distance); the axial
coordinate against the unwrapped angle gives the axial advance per radian (the pitch).

`fit_positions` fits all three models to positions alone (position-only demonstrations):
a straight line (total least squares), a circle (plane of the positions, then the circle
in it) and a helix (the circle's axis refined with the axial advance, scipy least squares).
Uncertainty: the delete-one-block jackknife over contiguous blocks in time (correlated
tracker errors stay inside a block).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_TINY = 1e-300


@dataclass(frozen=True)
class Circle:
    """A circle (or helix) about `axis` through `centre` (base frame)."""

    axis: Array  # (3,) unit
    centre: Array  # (3,) point on the axis (at the mean axial coordinate of the samples)
    radius: float  # [m] mean distance of the samples from the axis
    pitch: float  # [m/rad] axial advance per radian of turn (sign along +axis, +angle)
    angles: Array  # (n,) unwrapped angle of each sample about the axis [rad]
    residual: Array  # (n, 2) radial and axial residuals [m]
    arc: float  # [rad] ptp of the angles

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residual**2, axis=1))))


def _basis(axis: Array) -> Array:
    a = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(a, e1)], axis=1)  # (3, 2)


def _circle_2d(xy: Array) -> tuple[Array, float]:
    """Centre and radius of the circle nearest (n, 2) points: Kasa, then Gauss-Newton."""
    x, y = xy[:, 0], xy[:, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = -(x * x + y * y)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = -0.5 * sol[:2]
    r = float(np.sqrt(max(c @ c - sol[2], _TINY)))
    for _ in range(6):
        d = xy - c
        dist = np.maximum(np.linalg.norm(d, axis=1), _TINY)
        res = dist - r
        J = np.concatenate([-d / dist[:, None], -np.ones((len(xy), 1))], axis=1)
        try:
            step = np.linalg.solve(J.T @ J, -(J.T @ res))
        except np.linalg.LinAlgError:
            break
        c = c + step[:2]
        r = r + float(step[2])
        if np.linalg.norm(step) < 1e-9 * max(r, 1.0):
            break
    return c, abs(r)


def circle_about_axis(positions: Array, axis: Array, sense: Array | None = None) -> Circle:
    """Circle fit in the plane normal to `axis`, and the axial advance per radian.

    sense: a direction the angle should increase about (default `axis`).
    """
    p = np.asarray(positions, dtype=np.float64)
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    if sense is not None and float(np.dot(sense, a)) < 0:
        a = -a
    B = _basis(a)
    origin = p.mean(axis=0)
    xy = (p - origin) @ B
    c2, r = _circle_2d(xy)
    d = xy - c2
    angles = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    axial = (p - origin) @ a
    th = angles - angles.mean()
    den = float(th @ th)
    pitch = float(th @ (axial - axial.mean()) / den) if den > _TINY else 0.0
    radial = np.linalg.norm(d, axis=1) - r
    axial_res = axial - axial.mean() - pitch * th
    centre = origin + B @ c2 + a * float(axial.mean())
    return Circle(a, centre, float(r), pitch, angles, np.stack([radial, axial_res], axis=1),
                  float(np.ptp(angles)))


@dataclass(frozen=True)
class LeverArm:
    """Positions regressed on measured angles: p_i = c + Rot(a, theta_i) u + h theta_i a."""

    axis: Array  # (3,) unit, base frame
    origin: Array  # (3,) position at theta = 0 (c + u): on the fitted circle
    foot: Array  # (3,) axis point nearest `origin`
    radius: float  # [m] |u|
    pitch: float  # [m/rad] (0 when not fitted)
    rms: float  # [m] residual, per sample (3-D)


def circle_arm(circle: Circle, reference: Array) -> LeverArm:
    """The circle as a LeverArm: `origin` is `reference` moved radially onto the circle."""
    a = circle.axis
    rel = np.asarray(reference, dtype=np.float64) - circle.centre
    along = float(rel @ a)
    radial = rel - along * a
    norm = float(np.linalg.norm(radial))
    u = radial / norm if norm > 1e-12 else _basis(a)[:, 0]
    foot = circle.centre + along * a
    return LeverArm(a, foot + circle.radius * u, foot, circle.radius, circle.pitch, circle.rms)


def best_arc(
    positions: Array, angles: Array, axis: Array, with_pitch: bool, reference: Array,
    blocks: int = 10, z: float = 1.96,
) -> tuple[LeverArm, str, float, float]:
    """The better determined of two estimates of a rotating joint's arc about `axis`:
    the circle of the positions alone (`circle_about_axis`) and the lever arm on the angles
    the orientations measure (`lever_arm_fit_at`). Better determined = the smaller
    delete-one-block jackknife standard error of the radius (`blocks` contiguous blocks):
    precise positions make it the circle (a tracker's compressed rotations then do not bias
    the radius); noisy positions on a short arc make it the lever arm. But the lever arm
    is only as right as the measured angles: when its radius differs from the circle's by
    more than `z` combined standard errors (z = 1.96, 95 %), the orientations are
    inconsistent with the positions (a compressed or scaled rotation) and the circle wins.
    Returns (arc, "positions" | "positions on angles", sigma_circle, sigma_lever) [m]."""
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(angles, dtype=np.float64)
    n = len(p)
    parts = np.array_split(np.arange(n), min(blocks, n))
    r_c, r_l = [], []
    for part in parts:
        keep = np.ones(n, dtype=bool)
        keep[part] = False
        r_c.append(circle_about_axis(p[keep], axis).radius)
        r_l.append(lever_arm_fit_at(p[keep], th[keep], axis, with_pitch).radius)
    g = len(parts)

    def jk_sigma(values: list[float]) -> float:
        v = np.asarray(values)
        return float(np.sqrt((g - 1.0) / g * np.sum((v - v.mean()) ** 2)))

    s_c, s_l = jk_sigma(r_c), jk_sigma(r_l)
    circle = circle_arm(circle_about_axis(p, axis), reference)
    if s_c <= s_l:
        return circle, "positions", s_c, s_l
    lever = lever_arm_fit_at(p, th, axis, with_pitch)
    if abs(lever.radius - circle.radius) > z * float(np.hypot(s_c, s_l)):
        return circle, "positions (the angles disagree)", s_c, s_l
    return lever, "positions on angles", s_c, s_l


def lever_arm_fit_at(
    positions: Array, angles: Array, axis: Array, with_pitch: bool
) -> LeverArm:
    """Linear least squares for the lever arm u (normal to `axis`), the axis point and, with
    `with_pitch`, the axial advance per radian, given each sample's rotation angle about the
    axis (from the orientations). Unbiased in the positions' noise: the angles are the
    regressors, and their noise is small against the arc (regression dilution
    ~ sigma_theta^2 / var(theta))."""
    p = np.asarray(positions, dtype=np.float64)
    th = np.asarray(angles, dtype=np.float64)
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    B = _basis(a)
    e1, e2 = B[:, 0], B[:, 1]
    n = len(p)
    cols = 6 if with_pitch else 5
    A = np.zeros((n, 3, cols))
    A[:, :, :3] = np.eye(3)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    A[:, :, 3] = c * e1 + s * e2  # Rot(theta) e1
    A[:, :, 4] = c * e2 - s * e1  # Rot(theta) e2
    if with_pitch:
        A[:, :, 5] = th[:, None] * a
    sol, *_ = np.linalg.lstsq(A.reshape(-1, cols), p.reshape(-1), rcond=None)
    res = p.reshape(-1) - A.reshape(-1, cols) @ sol
    u = sol[3] * e1 + sol[4] * e2
    c0 = sol[:3]
    origin = c0 + u
    foot = c0 + float((origin - c0) @ a) * a
    pitch = float(sol[5]) if with_pitch else 0.0
    return LeverArm(a, origin, foot, float(np.linalg.norm(u)), pitch,
                    float(np.sqrt(np.mean(np.sum(res.reshape(n, 3) ** 2, axis=1)))))
