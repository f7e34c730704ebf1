"""Smooth hand-over between two setpoint sources: a decaying pose offset.

When the reshaper's target jumps for a reason of its own (a constraint arrives or changes,
the mode switches, commands resume after a hold), the setpoint must not. At the switch time
t_s the offset from the new target to the previous setpoint is frozen,

    dp = p_from - p_target,   dtheta = log(R_target^T R_from)   (body rotation, so3),

and the output is the moving target with a shrinking share g(t) of that offset:

    p_out = p_target + g dp,   R_out = R_target exp(g dtheta),   g = 1 - smoothstep(s),
    s = (t - t_s) / duration.

Position and rotation are blended separately (R^3 x SO(3)), because both parts then obey
exact triangle inequalities: per update the output moves at most the target's own step plus
|dg| |dp| in position and |dg| |dtheta| in rotation angle (the SO(3) angle metric is
bi-invariant). With max |dg/dt| = 1.5 / duration for the smoothstep, choosing

    duration = max(min_time, 1.5 |dp| / v_max, 1.5 |dtheta| / w_max)

bounds the extra speed by v_max and w_max.

`PathHandover` is the same blend on the path parameter alone, for re-anchoring, where the
previous setpoint and the new target are points of the same line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import se3

Array = NDArray[np.float64]

SMOOTHSTEP_MAX_SLOPE = 1.5  # max of d/ds (3 s^2 - 2 s^3) on [0, 1]
NEGLIGIBLE_OFFSET = 1e-12  # [m] / [rad] offsets below this need no blend


def smoothstep(s: float) -> float:
    """3 s^2 - 2 s^3 clipped to [0, 1]: C1, zero slope at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class Handover:
    """A frozen offset (dp [m] base frame, dtheta [rad] target body frame) decaying to 0."""

    t_start: float  # [s]
    duration: float  # [s]
    dp: Array  # (3,) p_from - p_target at t_start [m]
    dtheta: Array  # (3,) log(R_target^T R_from) at t_start [rad]

    def weight(self, t: float) -> float:
        """Share g(t) of the offset still applied: 1 at t_start, 0 from t_start + duration."""
        if self.duration <= 0:
            return 0.0
        return 1.0 - smoothstep((t - self.t_start) / self.duration)

    def done(self, t: float) -> bool:
        return t >= self.t_start + self.duration

    def apply(self, T_target: Array, t: float) -> Array:
        """The blended setpoint at t for the target pose T_target (base frame)."""
        g = self.weight(t)
        out = np.array(T_target, dtype=np.float64)
        if g == 0.0:
            return out
        out[:3, 3] = T_target[:3, 3] + g * self.dp
        out[:3, :3] = T_target[:3, :3] @ se3.so3_exp(g * self.dtheta)
        return out


@dataclass(frozen=True)
class PathHandover:
    """A path-parameter offset dalpha decaying to 0 (same profile as `Handover`).

    Used when the anchor moves along the line (re-anchoring): the previous setpoint and the
    new target are then both points of the line in force, so the blend runs along the line,
    alpha_out = alpha_target + g dalpha, and the setpoint never leaves it.
    """

    t_start: float  # [s]
    duration: float  # [s]
    dalpha: float  # alpha_from - alpha_target at t_start (alpha units of the line)

    def weight(self, t: float) -> float:
        if self.duration <= 0:
            return 0.0
        return 1.0 - smoothstep((t - self.t_start) / self.duration)

    def done(self, t: float) -> bool:
        return t >= self.t_start + self.duration

    def offset(self, t: float) -> float:
        """g(t) dalpha: the share of the path offset still applied at t."""
        return self.weight(t) * self.dalpha


def _duration(
    dist: float, angle: float, min_time: float, linear_speed: float, angular_speed: float
) -> float:
    """Blend time so the smoothstep adds at most linear_speed / angular_speed (see module)."""
    return max(
        min_time,
        SMOOTHSTEP_MAX_SLOPE * dist / linear_speed,
        SMOOTHSTEP_MAX_SLOPE * angle / angular_speed,
    )


def _gap(T_from: Array, T_target: Array) -> tuple[Array, Array]:
    dp = T_from[:3, 3] - T_target[:3, 3]
    dtheta = se3.so3_log(T_target[:3, :3].T @ T_from[:3, :3])
    return dp, dtheta


def start_handover(
    T_from: Array,
    T_target: Array,
    t: float,
    min_time: float,
    linear_speed: float,
    angular_speed: float,
) -> Handover | None:
    """The hand-over from T_from (previous setpoint) to T_target at time t; None if they agree."""
    dp, dtheta = _gap(T_from, T_target)
    dist, angle = float(np.linalg.norm(dp)), float(np.linalg.norm(dtheta))
    if dist < NEGLIGIBLE_OFFSET and angle < NEGLIGIBLE_OFFSET:
        return None
    return Handover(t, _duration(dist, angle, min_time, linear_speed, angular_speed), dp, dtheta)


def start_path_handover(
    dalpha: float,
    T_from: Array,
    T_target: Array,
    t: float,
    min_time: float,
    linear_speed: float,
    angular_speed: float,
) -> PathHandover | None:
    """The along-line hand-over of dalpha between two path points; None if negligible.

    The duration uses the chord between the two poses (the arc is longer only by the path's
    curvature over one re-anchor step, which is small for the blends this is used for).
    """
    if abs(dalpha) < NEGLIGIBLE_OFFSET:
        return None
    dp, dtheta = _gap(T_from, T_target)
    duration = _duration(float(np.linalg.norm(dp)), float(np.linalg.norm(dtheta)), min_time,
                         linear_speed, angular_speed)
    return PathHandover(t, duration, dalpha)
