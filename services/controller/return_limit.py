"""Return limiter: no jump to a far setpoint after a hold (pure; time is dt).

After any hold — the node's start, a re-seed of the core (the robot was not ``ok``: watchdog
trip, fault, protective stop; the core was in ``hold``), a stale-setpoint latch — the
setpoint the laws see starts at the pose the arm was held at and moves toward the requested
setpoint at bounded speed: per step of dt, at most ``max_speed``·dt [m] in position and
``max_rate``·dt [rad] in orientation (one common fraction of the way, so the path is
straight: position on a line, orientation on the geodesic; distances are measured on the
chord to the target). When the requested setpoint carries the Lie-algebra form (t0,
λ_des, eq. 18) the limited setpoint is interpolated in those λ coordinates instead (the
step is checked on the resulting pose and shortened until within the limits), so a
setpoint on a constraint line is approached along the line's λ coordinates (it leaves the
"already projected" flag off: projecting configurations project it, eq. 15). Once the
requested pose is within one step's limit of the limited one, the limiter releases and the
requested setpoint passes through unchanged (the same object): in a run without a hold
nothing differs from having no limiter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import se3
from services.controller.records import Array, ControllerError, ControlSetpoint

MAX_SPEED = 0.25  # [m/s] TCP position while returning
MAX_RATE = 0.5  # [rad/s] TCP orientation while returning


@dataclass(frozen=True)
class ReturnLimits:
    max_speed: float = MAX_SPEED  # [m/s]
    max_rate: float = MAX_RATE  # [rad/s]

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_rate"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ControllerError(f"{name} must be finite and > 0, got {v!r}")


def pose_distance(T_a: Array, T_b: Array) -> tuple[float, float]:
    """(position distance [m], rotation angle [rad]) between two poses."""
    dp = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    dth = float(se3.rotation_angle(T_a[:3, :3].T @ T_b[:3, :3]))
    return dp, dth


class ReturnLimiter:
    """Rate-limits the setpoint after a hold until it has caught up (module docstring)."""

    def __init__(self, limits: ReturnLimits = ReturnLimits()) -> None:
        self.limits = limits
        self._pose: Array | None = None  # the limited pose while returning
        self.engagements = 0  # holds that armed the limiter
        self.limited_steps = 0  # steps whose setpoint was limited

    @property
    def active(self) -> bool:
        return self._pose is not None

    def engage(self, T_held: Array) -> None:
        """A hold at T_held: the next setpoints start from it."""
        if self._pose is None:
            self.engagements += 1
        self._pose = np.array(T_held, dtype=np.float64, copy=True)

    def release(self) -> None:
        self._pose = None

    def apply(self, sp: ControlSetpoint, dt: float) -> ControlSetpoint:
        """The setpoint the laws see this step for the requested ``sp``."""
        if self._pose is None:
            return sp
        if not dt > 0:
            raise ControllerError(f"dt must be positive, got {dt}")
        step_p, step_th = self.limits.max_speed * dt, self.limits.max_rate * dt
        dp, dth = pose_distance(self._pose, sp.pose_des)
        if dp <= step_p and dth <= step_th:
            self.release()
            return sp
        s = min(1.0, step_p / dp if dp > 0 else 1.0, step_th / dth if dth > 0 else 1.0)
        self.limited_steps += 1
        if sp.t0 is not None and sp.lambda_des is not None:
            lam0 = se3.log(se3.inverse(sp.t0) @ self._pose)
            dlam = np.asarray(sp.lambda_des, dtype=np.float64) - lam0
            for _ in range(3):  # a λ path is a screw, not a chord: check the step, shrink
                lam = lam0 + s * dlam
                T = sp.t0 @ se3.exp(lam)
                mp, mth = pose_distance(self._pose, T)
                over = max(mp / step_p, mth / step_th)
                if over <= 1.0 + 1e-9:
                    break
                s /= over
            self._pose = T
            return ControlSetpoint(pose_des=T.copy(), t0=sp.t0, lambda_des=lam,
                                   constraint=sp.constraint, constrained=False)
        R_a = self._pose[:3, :3]
        R = R_a @ se3.so3_exp(s * se3.so3_log(R_a.T @ sp.pose_des[:3, :3]))
        p = self._pose[:3, 3] + s * (sp.pose_des[:3, 3] - self._pose[:3, 3])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        self._pose = T
        return ControlSetpoint(pose_des=T.copy(), constraint=sp.constraint)
