r"""NRIC auxiliary torque (eq. 5) and the bounded bidirectional energy flow (eq. 6).

Structure (docs/architecture.md, "Admittance structure"):

    nominal:  M(q_n) q̈_n + C q̇_n + g = τ_c + J_ftᵀ F_ext + τ_fb
    real:     τ_real = τ_c + Λτ_a
    NRIC:     τ_a = K_γ (ė_nr + K_p e_nr + K_i ∫ e_nr),   e_nr = q_n − q           (eq. 5)
    bound:    (Λτ_a)_i = clip(τ_a,i, −c_i, c_i),   τ_fb = −(τ_a − Λτ_a)           (eq. 6)

Conventional admittance (C1, and N1–N3) is Λ = I, τ_fb = 0.

Derivation of the discrete bounded loop (after Kikuuwe, T-RO 2019, ref. [27]).
τ_fb depends on τ_a, which depends on the nominal state that τ_fb drives: an algebraic
loop. Evaluated explicitly (τ_a from the old nominal state, τ_fb applied one step later) the
clipped part can ping-pong between the two robots and chatter once the loop gain
B dt / M_ii (below) nears 1 (Kikuuwe); with our NRIC gains it is ≈ 0.1, so the implicit form
is a guarantee for any gains rather than a fix we needed. Discretise the nominal robot
by semi-implicit (backward in velocity) Euler over one period dt, with the real state
(q, q̇) held at its sample:

    u      := q̇_n⁺ = v + dt M⁻¹ τ_fb,      v = q̇_n + dt M⁻¹(τ_c + J_ftᵀF − C q̇_n − g)
    q_n⁺   = q_n + dt u
    τ_a(u) = K_γ [ (u − q̇) + K_p (q_n⁺ − q) + K_i s ] = B u + a,
             B = K_γ (1 + K_p dt),  a = K_γ [K_p (q_n − q) − q̇ + K_i s]

(P and D evaluated at the END of the step: backward Euler; the integral s explicit). With
the dead zone dz(τ) = τ − clip(τ, −c, c) = −τ_fb the step must satisfy

    (M/dt)(u − v) + dz(B u + a) = 0.                                                (*)

(*) is the gradient of the strictly convex, C¹, piecewise-quadratic function
½ (u−v)ᵀ(M/dt)(u−v) + Σ_i φ_i(B_i u_i + a_i)/B_i with φ_i(τ) = ½ dist(τ, [−c_i, c_i])², so
it has exactly one solution: no chattering between branches, for any gains and dt. For a
diagonal M it is Kikuuwe's scalar closed form: with τ* = B v + a (the unclipped torque) and
g_i = B_i dt / M_ii,

    τ_a,i = τ*_i                               if |τ*_i| ≤ c_i
    τ_a,i = (τ*_i + g_i c_i sgn τ*_i)/(1 + g_i)  otherwise.

Our M is full, so we solve (*) exactly by active-set (semi-smooth) Newton: for the set A of
clipped joints with signs σ, (*) is linear,

    (M/dt + diag_A(B)) u = (M/dt) v − diag_A(a − σ c),

which is the closed form for that set. Starting from the unclipped solution, a Newton step
(the closed form of the current set) with a backtracking line search on the objective above
converges globally (plain active-set iteration can cycle when M couples joints); 1–4
Newton steps on 3000 random coupled cases (`iterations` counts the final check too), and the
test checks the residual of (*) and the branches. Then
Λτ_a = clip(τ_a), τ_fb = Λτ_a − τ_a.

Conditional integration: s⁺ = s + dt (q_n⁺ − q) only on joints that are not clipped, or
whose integration would shrink |τ_a| (sgn e ≠ sgn τ_a): the closed form covers P and D only,
and an integral left running during clipping winds up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.controller.records import Array, EnergyFlowOutput

MAX_ACTIVE_SET_ITERATIONS = 50
_NONE_CLIPPED = np.zeros(6, dtype=bool)  # the unclipped steps' mask (shared, read-only)
_NONE_CLIPPED.flags.writeable = False


@dataclass(frozen=True)
class NricGains:
    """τ_a = K_γ (ė + K_p e + K_i ∫e) (eq. 5), diagonal per joint."""

    K_gamma: Array  # (6,) [Nm s/rad]
    K_p: Array  # (6,) [1/s]
    K_i: Array  # (6,) [1/s²]


def _dead_zone(tau: Array, c: Array) -> Array:
    return tau - np.clip(tau, -c, c)


def _objective(Mdt: Array, v: Array, B: Array, a: Array, c: Array, u: Array) -> float:
    """Φ(u) = ½ (u−v)ᵀ(M/dt)(u−v) + Σ ½ dz_i(B_i u_i + a_i)² / B_i; ∇Φ is (*)."""
    du = u - v
    dz = _dead_zone(B * u + a, c)
    return float(0.5 * du @ (Mdt @ du) + 0.5 * np.sum(dz * dz / B))


def solve_bounded_step(
    M: Array, v: Array, B: Array, a: Array, c: Array, dt: float, tol: float = 1e-10
) -> tuple[Array, Array, int]:
    """Unique solution u of (M/dt)(u − v) + dz(B u + a) = 0 (module docstring, eq. 6).

    Active-set Newton: each step solves (*) exactly for the current clipped set (the closed
    form of that set); a backtracking line search on Φ makes it globally convergent (plain
    active-set iteration can cycle when M couples the joints). Returns (u, τ_a, iterations).
    """
    u = v
    tau = B * u + a
    if not np.any(np.abs(tau) > c):
        return u, tau, 0
    Mdt = M / dt
    scale = max(1.0, float(np.max(np.abs(Mdt @ v))), float(np.max(np.abs(a))))
    iterations = 0
    for iterations in range(1, MAX_ACTIVE_SET_ITERATIONS + 1):  # noqa: B007
        grad = Mdt @ (u - v) + _dead_zone(tau, c)
        if float(np.max(np.abs(grad))) <= tol * scale:
            break
        active = (np.abs(tau) > c).astype(np.float64)
        d = np.asarray(np.linalg.solve(Mdt + np.diag(active * B), -grad), np.float64)
        f0, slope, t = _objective(Mdt, v, B, a, c, u), float(grad @ d), 1.0
        while t > 1e-8 and _objective(Mdt, v, B, a, c, u + t * d) > f0 + 1e-4 * t * slope:
            t *= 0.5
        u = u + t * d
        tau = B * u + a
    return u, tau, iterations


@dataclass
class NricEnergyFlow:
    """The NRIC PID (eq. 5), optionally bounded (eq. 6); owns the integral ∫ e_nr."""

    gains: NricGains
    bound: Array | None  # (6,) c [Nm], or None for Λ = I (conventional admittance)
    integral: Array = field(default_factory=lambda: np.zeros(6))  # [rad s]
    # per-step constants, recomputed when dt, the gains or the bound object change
    _key: tuple[object, ...] = field(default=(), init=False, repr=False)
    _B: Array = field(default_factory=lambda: np.zeros(6), init=False, repr=False)
    _bound_list: list[float] | None = field(default=None, init=False, repr=False)

    def reset(self) -> None:
        """Integral to zero (controller start/restart)."""
        self.integral = np.zeros(6)

    def step(
        self,
        M: Array,
        q: Array,
        dq: Array,
        q_n: Array,
        v_free: Array,
        dt: float,
    ) -> EnergyFlowOutput:
        """One period: the nominal velocity after the step and the torque split (eqs. 5, 6).

        ``v_free`` is the nominal velocity after the step without feedback,
        q̇_n + dt M⁻¹(τ_c + J_ftᵀF − C q̇_n − g); ``q, dq`` the real sample; ``M`` = M(q_n).
        """
        g = self.gains
        key = self._key
        if not key or key[0] != dt or key[1] is not g or key[2] is not self.bound:
            # B = K_γ(1 + K_p dt) and the bound as floats: constants of the period
            self._key, self._B = (dt, g, self.bound), g.K_gamma * (1.0 + g.K_p * dt)
            self._bound_list = None if self.bound is None else np.asarray(self.bound).tolist()
        B = self._B
        a = g.K_gamma * (g.K_p * (q_n - q) - dq + g.K_i * self.integral)
        bound = self._bound_list
        if bound is not None:
            tau_star = B * v_free + a  # = τ_a at u = v (solve_bounded_step's first test)
            if not _within(tau_star, bound):
                return self._bounded(M, q, q_n, v_free, B, a, dt)
            tau_a = tau_star
        else:
            tau_a = B * v_free + a
        e_next = q_n + dt * v_free - q
        self.integral = self.integral + dt * e_next
        # tau_a, tau_a_applied, tau_fb, dq_nominal_next, clipped, residual, iterations
        return EnergyFlowOutput(tau_a, tau_a, np.zeros(6), v_free, _NONE_CLIPPED, 0.0, 0)

    def _bounded(
        self, M: Array, q: Array, q_n: Array, v_free: Array, B: Array, a: Array, dt: float
    ) -> EnergyFlowOutput:
        """Some |τ*| > c: the implicit bounded step (*) and the conditional integration."""
        assert self.bound is not None
        u, tau_a, iters = solve_bounded_step(M, v_free, B, a, self.bound, dt)
        clipped = np.abs(tau_a) > self.bound
        e_next = q_n + dt * u - q
        if not clipped.any():
            self.integral = self.integral + dt * e_next
            return EnergyFlowOutput(tau_a, tau_a, np.zeros(6), u, clipped, 0.0, iters)
        applied = np.minimum(np.maximum(tau_a, -self.bound), self.bound)
        tau_fb = applied - tau_a
        residual = float(np.max(np.abs((M / dt) @ (u - v_free) - tau_fb)))
        integrate = ~clipped | (np.sign(e_next) != np.sign(tau_a))
        self.integral = self.integral + np.where(integrate, dt * e_next, 0.0)
        return EnergyFlowOutput(tau_a, applied, tau_fb, u, clipped, residual, iters, True)


def _within(tau: Array, bound: list[float]) -> bool:
    """|τ_i| ≤ c_i on every joint (False for NaN), in floats."""
    for t, c in zip(tau.tolist(), bound, strict=True):  # noqa: SIM110 (no generator per step)
        if not -c <= t <= c:
            return False
    return True
