"""The controller core: one call per 1 kHz real-robot sample -> torque + status + TCP state.

Per step (docs/architecture.md, "Admittance structure"; paper Fig. 3):
 1. seed the nominal robot from the real one if needed (start, restart, leaving hold);
 2. nominal-model terms at (q_n, q̇_n);
 3. τ_c = motion law (eq. 4 or eqs. 17–23) [+ VF] + joint guard, on the nominal state;
 4. nominal step with F_ext (J_ftᵀ F) and the NRIC/energy-flow split (eqs. 5, 6);
 5. τ = sat(τ_c + Λτ_a) to the torque limits, rate-limited after a mode switch;
 6. TCP pose/twist from the model at the REAL joint state; haptic warning from the wrench.
Mode ``hold`` is gravity compensation + joint damping on the real state (no nominal robot).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from robots import indy7
from services.controller.configs import CONFIGURATIONS, HOLD, HOLD_DAMPING, ControllerConfig
from services.controller.energy_flow import NricEnergyFlow
from services.controller.kinematics import ModelEvaluator
from services.controller.law import ControlLaw
from services.controller.lie_control import LieSetpointControl
from services.controller.nominal import NominalRobot
from services.controller.records import (
    Array,
    ControllerError,
    ControllerOutput,
    ControllerStatus,
    ControlSetpoint,
    RobotSample,
)
from services.controller.safety import (
    JointGuard,
    TorqueRateLimiter,
    all_finite,
    haptic_warning,
    saturate,
)
from services.controller.task_pd import TaskSpacePD
from services.controller.virtual_fixture import VirtualFixture


class _Mode:
    """The laws of one configuration, built once."""

    def __init__(self, cfg: ControllerConfig) -> None:
        self.cfg = cfg
        self.law: ControlLaw = (
            LieSetpointControl(cfg.Kp_se3, cfg.Kv_se3, project=cfg.project)
            if cfg.law == "lie"
            else TaskSpacePD(cfg.K, cfg.D)
        )
        self.fixture = VirtualFixture(cfg.K_vf, cfg.D_vf) if cfg.virtual_fixture else None

    def reset(self) -> None:
        self.law.reset()
        if self.fixture is not None:
            self.fixture.reset()


_FLOAT64 = np.dtype(np.float64)


def _vector(x: object, name: str) -> Array:
    if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (6,):
        a: Array = x  # the per-step case: no conversion
    else:
        a = np.asarray(x, dtype=np.float64)
    if a.shape != (6,) or not all_finite(a):
        raise ControllerError(f"{name} must be 6 finite numbers, got {a!r}")
    return a


class Controller:
    """All configurations of section IV behind one ``step``; the active one is ``mode``."""

    def __init__(
        self,
        model: pin.Model,
        mode: str = "N1",
        configs: Mapping[str, ControllerConfig] = CONFIGURATIONS,
        torque_limits: Array = indy7.TORQUE_LIMITS,
        velocity_limits: Array = indy7.VELOCITY_LIMITS,
        position_limits: Array = indy7.POSITION_LIMITS,
    ) -> None:
        self.evaluator = ModelEvaluator(model)
        self.modes = {name: _Mode(cfg) for name, cfg in configs.items()}
        self.torque_limits = np.asarray(torque_limits, float)
        self.guard = JointGuard(position_limits[:, 0], position_limits[:, 1], velocity_limits)
        self.limiter = TorqueRateLimiter(self.torque_limits)
        self.nominal = NominalRobot(self.evaluator)
        self._flows = {
            name: NricEnergyFlow(cfg.nric, cfg.bound if cfg.bounded else None)
            for name, cfg in configs.items()
        }
        self._hold_setpoint: ControlSetpoint | None = None
        self._check_mode(mode)
        self.mode = mode

    # --- lifecycle ----------------------------------------------------------------------
    def _check_mode(self, mode: str) -> None:
        if mode != HOLD and mode not in self.modes:
            raise ControllerError(f"unknown mode {mode!r}; valid: {[*self.modes, HOLD]}")

    def reset(self, q: Array | None = None, dq: Array | None = None) -> None:
        """Restart: the next step (or now, if q/dq given) seeds the nominal robot from the
        real one, the integral is zeroed and the laws forget their state."""
        self.nominal.seeded = False
        for m in self.modes.values():
            m.reset()
        for f in self._flows.values():
            f.reset()
        self._hold_setpoint = None
        if q is not None and dq is not None:
            self._seed(_vector(q, "q"), _vector(dq, "dq"))

    def _seed(self, q: Array, dq: Array) -> None:
        self.nominal.seed(q, dq)
        T, _ = self.evaluator.tcp_state(q, np.zeros(6))
        self._hold_setpoint = ControlSetpoint(pose_des=T)

    def prime_torque(self, tau_measured: Array) -> None:
        """Tell the controller the torque the robot applies now (e.g. the driver's safe-hold
        torque at start): the first command is then rate-limited from it like a switch."""
        self.limiter.prime(_vector(tau_measured, "tau_measured"))
        self.limiter.start()

    def set_mode(self, mode: str) -> None:
        """Switch configuration; the torque is rate-limited until the new law catches up.

        The nominal robot and the NRIC integral carry over between N/C configurations
        (nothing jumps); leaving ``hold`` re-seeds from the real robot.
        """
        self._check_mode(mode)
        if mode == self.mode:
            return
        if self.mode == HOLD:
            self.reset()
        elif mode != HOLD:
            self._flows[mode].integral = self._flows[self.mode].integral.copy()
            self.modes[mode].reset()
        self.mode = mode
        self.limiter.start()

    # --- the step -----------------------------------------------------------------------
    def step(
        self,
        sample: RobotSample,
        setpoint: ControlSetpoint | None,
        mode: str | None = None,
        dt: float = 1e-3,
    ) -> ControllerOutput:
        """One control period dt [s] for the real sample; ``setpoint=None`` holds the pose
        the robot had when the nominal robot was seeded."""
        q, dq = _vector(sample.q, "q"), _vector(sample.dq, "dq")
        wrench = _vector(sample.wrench, "wrench")
        if not dt > 0:
            raise ControllerError(f"dt must be positive, got {dt}")
        if mode is not None:
            self.set_mode(mode)
        if self.mode == HOLD:
            return self._hold(q, dq, wrench, dt)
        if not self.nominal.seeded:
            self._seed(q, dq)
        sp = setpoint if setpoint is not None else self._hold_setpoint
        assert sp is not None
        mode_ = self.modes[self.mode]
        nom = self.nominal
        terms = self.evaluator.terms(nom.q, nom.dq)
        law = mode_.law.torque(terms, sp, dt)
        tau_c = law.tau
        if mode_.fixture is not None:
            tau_c = tau_c + mode_.fixture.torque(terms, sp, dt).tau
        tau_guard, slowdown = self.guard.torque(nom.q, nom.dq, terms.M)
        if slowdown:  # an inactive guard's torque is exactly zero: skip the addition
            tau_c = tau_c + tau_guard
        tau_ext = nom.external_torque_or_none(terms, wrench)  # None inside the dead band
        v_free = nom.free_velocity(tau_c if tau_ext is None else tau_c + tau_ext, dt)
        flow = self._flows[self.mode].step(terms.M, q, dq, nom.q, v_free, dt)
        nom.advance(flow.dq_nominal_next, dt)
        tau, saturated = saturate(tau_c + flow.tau_a_applied, self.torque_limits)
        blending = self.limiter.active
        tau = self.limiter.apply(tau, dt)
        return self._output(
            tau, q, dq, wrench, tau_c, flow.tau_a, flow.tau_fb, saturated, blending,
            law.singular_damping_active, slowdown, flow.any_clipped, law.manipulability,
            law.error_clipped,
        )

    def _hold(self, q: Array, dq: Array, wrench: Array, dt: float) -> ControllerOutput:
        """Safe hold: g(q) − D q̇ on the real state."""
        tau, saturated = saturate(
            self.evaluator.gravity(q) - HOLD_DAMPING * dq, self.torque_limits
        )
        blending = self.limiter.active
        tau = self.limiter.apply(tau, dt)
        zero = np.zeros(6)
        return self._output(
            tau, q, dq, wrench, zero, zero, zero, saturated, blending, False, False, False,
            float("nan"), False,
        )

    def _output(
        self,
        tau: Array,
        q: Array,
        dq: Array,
        wrench: Array,
        tau_c: Array,
        tau_a: Array,
        tau_fb: Array,
        saturated: bool,
        blending: bool,
        singular: bool,
        slowdown: bool,
        clipped: bool,
        manipulability: float,
        lie_error_clipped: bool,
    ) -> ControllerOutput:
        T, V = self.evaluator.tcp_state(q, dq)
        haptic = haptic_warning(wrench)
        # positional (NamedTuple field order): keywords cost more than the record itself
        status = ControllerStatus(
            self.mode,  # mode
            singular,  # singular_damping_active
            saturated,  # torque_saturated
            slowdown,  # joint_limit_slowdown
            clipped,  # energy_flow_clipped
            blending,  # mode_blending
            manipulability,  # manipulability
            haptic,  # haptic_warning
            lie_error_clipped,  # lie_error_clipped
        )
        # tau, status, T_base_tcp, twist_tcp, haptic_warning, tau_c, tau_a, tau_fb,
        # q_nominal, dq_nominal
        return ControllerOutput(
            tau, status, T, V, haptic, tau_c, tau_a, tau_fb,
            self.nominal.q.copy(), self.nominal.dq.copy(),
        )


def make_controller(
    name: str,
    model: pin.Model | None = None,
    configs: Mapping[str, ControllerConfig] = CONFIGURATIONS,
    **kwargs: Array,
) -> Controller:
    """A controller starting in configuration ``name`` (N1–N4, C1–C4, IDENT or hold) on
    ``model`` (default: the nominal Indy7 model); ``kwargs`` are limit overrides."""
    return Controller(
        model if model is not None else indy7.pinocchio_model(), name, configs, **kwargs
    )
