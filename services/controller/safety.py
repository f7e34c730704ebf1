"""Bounded, predictable behaviour: joint-limit slowdown, torque saturation, haptic warning,
and the mode-switch torque rate limit.

Joint guard (added to τ_c, so the nominal robot slows and the real one follows it): within
`margin` of a position limit, a spring K m_ii (depth) pushing back and a damping D m_ii q̇
on motion toward the limit; above `velocity_fraction` of a velocity limit, a damping on the
excess. m_ii is the nominal inertia's diagonal, so the guard's bandwidth is the same on
every joint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.controller.records import Array

HAPTIC_FORCE_N = 30.0  # paper section IV-A vibration threshold
HAPTIC_MOMENT_NM = 15.0
MODE_SWITCH_RATE = 0.02  # fraction of each joint's torque limit per millisecond


def all_finite(a: Array) -> bool:
    """True when every element of the float array is finite.

    a·a is finite for finite a unless |a| > 1e154 (overflow): one BLAS dot (~0.4 µs)
    instead of isfinite + all (~1.0 µs); the exact test only when the dot is not finite.
    """
    s = float(a.dot(a))
    return s - s == 0.0 or bool(np.isfinite(a).all())


def haptic_warning(wrench: Array) -> bool:
    """True when |f| > 30 N or |n| > 15 Nm (paper section IV-A)."""
    f0, f1, f2, n0, n1, n2 = wrench.tolist()
    return bool(
        f0 * f0 + f1 * f1 + f2 * f2 > HAPTIC_FORCE_N**2
        or n0 * n0 + n1 * n1 + n2 * n2 > HAPTIC_MOMENT_NM**2
    )


def saturate(tau: Array, limits: Array) -> tuple[Array, bool]:
    """Clip to ±limits; (τ, True if any joint was clipped). τ itself when within limits."""
    for t, lim in zip(tau.tolist(), limits.tolist(), strict=True):
        if not -lim <= t <= lim:  # also NaN: the numpy path below flags it
            out = np.minimum(np.maximum(tau, -limits), limits)
            return out, bool((out != tau).any())
    return tau, False


@dataclass(frozen=True)
class JointGuard:
    """Limit-aware slowdown near position and velocity limits (module docstring)."""

    lower: Array  # (6,) [rad]
    upper: Array  # (6,) [rad]
    velocity_limit: Array  # (6,) [rad/s]
    margin: float = 0.25  # [rad] buffer inside each position limit
    stiffness: float = 400.0  # [1/s²] × m_ii
    damping: float = 40.0  # [1/s] × m_ii
    velocity_fraction: float = 0.8
    velocity_damping: float = 100.0  # [1/s] × m_ii
    # per-joint (lower + margin, upper − margin, velocity_fraction × limit) as floats, for
    # the every-step "inside everything" test in plain Python (~1 µs, numpy ~5 µs)
    _bounds: tuple[tuple[float, float, float], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        lo = (np.asarray(self.lower, float) + self.margin).tolist()
        hi = (np.asarray(self.upper, float) - self.margin).tolist()
        vmax = (self.velocity_fraction * np.asarray(self.velocity_limit, float)).tolist()
        object.__setattr__(self, "_bounds", tuple(zip(lo, hi, vmax, strict=True)))

    def _inside(self, q: Array, dq: Array) -> bool:
        """Every joint strictly inside its margins and at most at the velocity fraction."""
        for x, v, (lo, hi, vmax) in zip(q.tolist(), dq.tolist(), self._bounds, strict=True):
            if not (lo < x < hi and abs(v) <= vmax):
                return False
        return True

    def torque(self, q: Array, dq: Array, M: Array) -> tuple[Array, bool]:
        """(guard torque (6,) [Nm], active); the torque is exactly zero when not active."""
        if self._inside(q, dq):
            return np.zeros(6), False
        m_diag = np.diag(M)  # the guard uses only the diagonal of M
        if all_finite(q) and all_finite(dq) and all_finite(m_diag):
            return self._torque_floats(q.tolist(), dq.tolist(), m_diag.tolist())
        return self.torque_numpy(q, dq, M)

    def _torque_floats(
        self, q: list[float], dq: list[float], m_diag: list[float]
    ) -> tuple[Array, bool]:
        """`torque_numpy` for finite inputs, joint by joint in Python floats: the same
        elementwise IEEE operations in the same order (bitwise equal, tested), ~4x faster
        than numpy's per-call overhead on 6-vectors (the N1 slowdown steps)."""
        k, d, kv = self.stiffness, self.damping, self.velocity_damping
        tau = []
        active = False
        for x, v, m, (lo, hi, vmax) in zip(q, dq, m_diag, self._bounds, strict=True):
            depth_lo = max(0.0, lo - x)
            depth_hi = max(0.0, x - hi)
            toward = (max(v, 0.0) if depth_hi > 0 else 0.0) + (min(v, 0.0) if depth_lo > 0 else 0.0)
            t = m * (k * (depth_lo - depth_hi) - d * toward)
            sign = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
            excess = sign * max(0.0, abs(v) - vmax)
            tau.append(t - m * kv * excess)
            active = active or depth_lo > 0 or depth_hi > 0 or excess != 0
        return np.array(tau), active

    def torque_numpy(self, q: Array, dq: Array, M: Array) -> tuple[Array, bool]:
        """The guard torque and flag in numpy (any input, NaN included)."""
        vmax = self.velocity_fraction * self.velocity_limit
        depth_lo = np.maximum(0.0, (self.lower + self.margin) - q)
        depth_hi = np.maximum(0.0, q - (self.upper - self.margin))
        toward = np.where(depth_hi > 0, np.maximum(dq, 0.0), 0.0) + np.where(
            depth_lo > 0, np.minimum(dq, 0.0), 0.0
        )
        m_diag = np.diag(M)
        tau = m_diag * (self.stiffness * (depth_lo - depth_hi) - self.damping * toward)
        excess = np.sign(dq) * np.maximum(0.0, np.abs(dq) - vmax)
        tau = tau - m_diag * self.velocity_damping * excess
        active = bool(np.any(depth_lo > 0) or np.any(depth_hi > 0) or np.any(excess != 0))
        return tau, active


@dataclass
class TorqueRateLimiter:
    """After a mode switch, moves the output torque toward the new law's torque by at most
    `rate` × limit per millisecond per joint; releases once it has caught up."""

    limits: Array  # (6,) [Nm]
    rate: float = MODE_SWITCH_RATE
    active: bool = False
    _last: Array | None = field(default=None)

    def start(self) -> None:
        """Begin rate limiting (a mode switch happened)."""
        self.active = self._last is not None

    def reset(self) -> None:
        """Forget the last torque (no limiting until a new one is known)."""
        self._last, self.active = None, False

    def apply(self, tau: Array, dt: float) -> Array:
        """Rate-limited torque (equal to ``tau`` when not active)."""
        if self.active and self._last is not None:
            step = self.rate * self.limits * (dt / 1e-3)
            delta = tau - self._last
            if (np.abs(delta) <= step).all():
                self.active = False
            else:
                tau = self._last + np.clip(delta, -step, step)
        self._last = tau
        return tau

    def prime(self, tau: Array) -> None:
        """Set the last applied torque (e.g. the robot's measured torque at start)."""
        self._last = np.array(tau, float)
