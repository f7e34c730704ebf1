"""Virtual fixture: a PD wrench toward the closest point of the constraint path (N2, C2).

    α*    = argmin_α |p(α) − p_n|,   T_vf = T0 exp(λ̄⊥ + α* l)    (the one path function)
    e_vf  = (R_nᵀ (p_vf − p_n), log(R_nᵀ R_vf))                    (tcp body frame, as eq. 4)
    F_vf  = K_vf e_vf − D_vf V_⊥,   τ_vf = Jᵀ F_vf                 (gains eq. 25)

Position AND orientation are pulled to the path point whose position is closest (the
orientation the path has there). V_⊥ is the body twist minus its component along the path
tangent (metric W of the line): the fixture damps motion off the path, not along it.

Closest point: `ConstraintLine.closest_alpha` with a bracket tracked around the previous
α* (a helix has one local minimum per turn). That search costs ~0.4 ms in Python, too much
for every 1 ms step, so between searches α* is tracked by one Gauss–Newton step per control
step on |p(α) − p_n|² using the same path function (`pose_at`) and its tangent
dp/dα = R(α) [dexp_{−λ(α)} l]_v; the bracketed search runs at the first step, when the
constraint changes, and every `search_period` steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

import se3
from services.controller.lie_maps import dexp_apply
from services.controller.records import Array, ControlSetpoint, LawOutput, ModelTerms

DEFAULT_SEARCH_PERIOD = 200  # control steps between bracketed closest-point searches
FIRST_HALF_WIDTH = 2.0  # α bracket of the first search (ρ-metric units)
TRACK_HALF_WIDTH = 0.25  # α bracket of the periodic searches around the tracked α


class FixturePoint(NamedTuple):
    """The path point the fixture pulls toward."""

    alpha: float
    T_base_path: Array  # (4, 4)
    tangent_body: Array  # (6,) d/dα of the path, body twist at the path point


def path_point(line: se3.ConstraintLine, alpha: float) -> FixturePoint:
    """Pose and body tangent dexp_{−λ(α)} l of the path at α (eq. 16, eq. 19)."""
    lam = line.lambda_perp + alpha * line.line  # = line.lambda_at(α), bit for bit
    # T0 exp(λ(α)) is line.pose_at(α) bit for bit (tested) without evaluating λ(α) twice;
    # dexp_apply(−λ, l) = se3.dexp(−λ) @ l (lie_maps: no 6x6 numpy closed form per step)
    return FixturePoint(alpha, line.T0.dot(pin.exp6(lam).homogeneous),
                        dexp_apply(-lam, line.line))


@dataclass
class VirtualFixture:
    """PD wrench toward the constraint path; zero torque when the setpoint has no constraint."""

    K_vf: Array  # (6,) [N/m ×3, Nm/rad ×3]
    D_vf: Array  # (6,) [Ns/m ×3, Nms/rad ×3]
    search_period: int = DEFAULT_SEARCH_PERIOD
    _alpha: float | None = field(default=None, init=False)
    _point: FixturePoint | None = field(default=None, init=False)
    _line: se3.ConstraintLine | None = field(default=None, init=False)
    _steps: int = field(default=0, init=False)

    def closest(self, line: se3.ConstraintLine, T_base_tcp: Array) -> FixturePoint:
        """Tracked path point closest to the tcp position (module docstring)."""
        p = T_base_tcp[:3, 3]
        if self._line is not None and self._line is not line and _same_path(self._line, line):
            self._line = line  # the same constraint re-sent (a new object per setpoint)
        if self._line is not line or self._alpha is None or self._point is None:
            guess = float(line.alpha_of(line.lambda_of_pose(T_base_tcp)))
            self._alpha = line.closest_alpha(p, guess, FIRST_HALF_WIDTH)
            self._line, self._steps = line, 0
        elif self._steps >= self.search_period:
            self._alpha = line.closest_alpha(p, self._alpha, TRACK_HALF_WIDTH)
            self._steps = 0
        else:  # one Gauss-Newton step from the previous step's point
            pt = self._point
            dp = pt.T_base_path[:3, :3] @ pt.tangent_body[:3]
            denom = float(dp @ dp)
            if denom > 1e-12:
                step = float(dp @ (p - pt.T_base_path[:3, 3])) / denom
                self._alpha += min(max(step, -TRACK_HALF_WIDTH), TRACK_HALF_WIDTH)
        self._steps += 1
        self._point = path_point(line, self._alpha)
        return self._point

    def wrench(self, line: se3.ConstraintLine, T_base_tcp: Array, twist_tcp: Array) -> Array:
        """Body wrench F_vf = K_vf e_vf − D_vf V_⊥ (6,) at the tcp, tcp axes (eq. 25 gains)."""
        pt = self.closest(line, T_base_tcp)
        # T_rel = T_tcp⁻¹ T_path once, for both the error (= pose_error_body(T_tcp, T_path))
        # and the tangent in tcp axes Ad(T_rel) t = (R_rel t_v + p_rel × R_rel t_ω, R_rel t_ω)
        Rt = T_base_tcp[:3, :3].T
        R_rel = Rt.dot(pt.T_base_path[:3, :3])
        p_rel = Rt @ (pt.T_base_path[:3, 3] - T_base_tcp[:3, 3])
        e = np.empty(6)
        e[:3] = p_rel
        e[3:] = pin.log3(R_rel)
        tb = pt.tangent_body
        t = np.empty(6)
        t[3:] = R_rel @ tb[3:]
        p0, p1, p2 = p_rel.tolist()
        w0, w1, w2 = t[3:].tolist()
        v0, v1, v2 = (R_rel @ tb[:3]).tolist()
        t[:3] = (v0 + (p1 * w2 - p2 * w1), v1 + (p2 * w0 - p0 * w2), v2 + (p0 * w1 - p1 * w0))
        w = line._w
        tw = float(t.dot(w * t))
        V = twist_tcp
        V_perp = V - t * (float(t.dot(w * V)) / tw) if tw > 1e-12 else V
        return np.asarray(self.K_vf * e - self.D_vf * V_perp, dtype=np.float64)

    def torque(self, terms: ModelTerms, setpoint: ControlSetpoint, dt: float) -> LawOutput:
        """τ_vf = Jᵀ F_vf; zero without a constraint."""
        line = setpoint.constraint
        if line is None:
            return LawOutput(np.zeros(6))
        return LawOutput(terms.J_tcp.T.dot(self.wrench(line, terms.T_base_tcp, terms.twist_tcp)))

    def reset(self) -> None:
        """Forget the tracked α (the next step searches the wide bracket)."""
        self._alpha, self._line, self._steps, self._point = None, None, 0, None


def _same_path(a: se3.ConstraintLine, b: se3.ConstraintLine) -> bool:
    """True when two lines describe the same path (the same T0, l, λ̄ and ρ)."""
    return (
        a.rho == b.rho
        and np.array_equal(a.T0, b.T0)
        and np.array_equal(a.line, b.line)
        and np.array_equal(a.lambda_bar, b.lambda_bar)
    )
