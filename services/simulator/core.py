"""Simulator core: the plant stepped at 1 kHz on simulated time (pure: no clocks, no threads).

``step(tau)`` applies one torque command (full joint torque, gravity included) for one
dt = 1 ms step and returns the next ``(JointStateSample, WrenchSample)``. The wrench follows
our convention (environment on tool, F/T sensor frame and origin, tool weight compensated,
(f, n)), then goes through the sensor model (bias, noise, low-pass, delay). MuJoCo computes
sensors at the start of the step, so the wrench sample of step k is measured at t_k (with
tau_k applied) while the joint state is the state at t_{k+1}; both carry their own time.

Safety: torques are clipped to the limits (counted); the protective stop latches safe hold
(gravity compensation + joint damping, nominal model) when the measured wrench exceeds its
limits and raises an event; ``re_enable()`` releases it. ``step(tau, hold=True)`` applies safe
hold for this step (the real-time node's watchdog uses it).

Realism items of the mismatch (all off in today's plant, whose step is unchanged):
``physics_substeps`` MuJoCo steps of 1 ms / n inside each control step (the torque held; the
wrench is MuJoCo's at the start of the last substep); ``actuator_delay_steps``: the torque
commanded at step k acts from step k + delay (safe hold acts at once: it is the drives'
own); Stribeck friction, an explicit joint torque recomputed every substep from the joint
velocity; a sensor output slower than 1 kHz is held (``FTSensorModel.age_steps``), so
``step`` still returns one wrench per state; harmonic-drive joint elasticity
(services.simulator.elasticity): the torque and the friction act on the rotors, the joint
state is the rotors' (motor-side encoders), the link side is ``link_state()``.

Ground truth (MuJoCo TCP pose, fixture joint values, realised pitch) comes from
``ground_truth()`` and is for the ``sim/`` key only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from robots import indy7
from services.simulator.elasticity import check_explicit_spring
from services.simulator.fixtures import HINGE_JOINT, SLIDE_JOINT, FixtureKind
from services.simulator.ft_sensor import FTSensorModel, environment_wrench
from services.simulator.mismatch import DEFAULT, ModelMismatch
from services.simulator.plant import DT, build_plant, set_weld_to_current_pose
from services.simulator.safety import (
    DEFAULT_HOLD_DAMPING,
    EventKind,
    ProtectiveLimits,
    RobotStatus,
    SafeHold,
    SafetyEventRecord,
)
from services.simulator.scenes import Scene, get_scene

Array = NDArray[np.float64]

MIN_ROTATION_FOR_PITCH = 0.02  # [rad] below this the realised pitch ratio is not defined
STRIBECK_SMOOTHING = 0.1  # sign(v) ~ tanh(v / (0.1 v_s)) in the Stribeck term


def stribeck_torque(dq: Array, excess: Array, v_s: float) -> Array:
    """The Stribeck part of joint friction (6,) [N m]: -(F_s - F_c) exp(-(v/v_s)^2) sgn(v),
    with a smooth sign (Coulomb and viscous friction are MuJoCo's frictionloss and damping)."""
    return -excess * np.exp(-((dq / v_s) ** 2)) * np.tanh(dq / (STRIBECK_SMOOTHING * v_s))


def _contiguous(adr: Array, what: str) -> slice:
    """``adr`` (6 consecutive addresses) as a slice."""
    a0 = int(adr[0])
    if not np.array_equal(adr, np.arange(a0, a0 + len(adr))):
        raise RuntimeError(f"{what} addresses are not contiguous: {adr}")
    return slice(a0, a0 + len(adr))


class JointStateSample(NamedTuple):
    """Joint state after a step (schemas.robot.JointState without the envelope)."""

    seq: int  # = sim_step; the command answering it names this number
    t: float  # [s] simulated time of the state
    q: Array  # (6,) [rad]
    dq: Array  # (6,) [rad/s]
    tau_measured: Array  # (6,) [N m] torque actually applied (after clipping / safe hold)
    status: RobotStatus


class WrenchSample(NamedTuple):
    """Wrist wrench, our convention (environment on tool, sensor frame/origin), (f, n)."""

    state_seq: int  # JointStateSample.seq of the same step
    t: float  # [s] time the wrench was measured (start of the step)
    wrench: Array  # (6,) [N, N m]


class GroundTruth(NamedTuple):
    """Simulation-only truth (the ``sim/ground_truth`` key); never used in the motion path."""

    state_seq: int
    t: float
    T_base_tcp: Array  # (4, 4) from MuJoCo
    fixture_q: dict[str, float]  # fx_slide [m], fx_hinge [rad]
    pitch_commanded: float | None  # [m/rad], helical only
    pitch_realised: float | None  # [m/rad] slide/hinge since the start, helical only
    attached: bool
    wrench_true: Array  # (6,) env-on-tool wrench before the sensor model


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings that are not part of the plant mismatch."""

    limits: ProtectiveLimits = field(default_factory=ProtectiveLimits)
    hold_damping: tuple[float, ...] = DEFAULT_HOLD_DAMPING  # [N m s/rad]
    torque_limits: tuple[float, ...] = tuple(float(v) for v in indy7.TORQUE_LIMITS)
    seed: int = 0
    attached: bool | None = None  # None: the scene's default


@dataclass
class SimCounters:
    """Monotonic counters since reset (published as node stats)."""

    steps: int = 0
    torque_clipped_steps: int = 0
    safe_hold_steps: int = 0
    protective_stops: int = 0
    rejected_commands: int = 0


class Simulator:
    """A scene's plant at dt = 1 ms; see the module docstring for the conventions."""

    dt: float = DT

    def __init__(
        self,
        scene: Scene | str,
        mismatch: ModelMismatch = DEFAULT,
        config: SimConfig | None = None,
    ) -> None:
        self.scene = get_scene(scene) if isinstance(scene, str) else scene
        self.mismatch = mismatch
        self.config = config or SimConfig()
        self.model, self.index = build_plant(self.scene, mismatch)
        self.data = mujoco.MjData(self.model)
        self._hold = SafeHold(indy7.RobotModel(), np.asarray(self.config.hold_damping, float))
        self._tau_max = np.asarray(self.config.torque_limits, dtype=float)
        self._tau_min = -self._tau_max
        self._gravity = np.array(self.model.opt.gravity)
        self._fx_names = [n for n in (SLIDE_JOINT, HINGE_JOINT) if n in self.index.fixture_qpos]
        self._fx_adr = [self.index.fixture_qpos[n] for n in self._fx_names]
        self._substeps = mismatch.physics_substeps
        self._stribeck = np.asarray(mismatch.joint_stribeck, dtype=float)
        self._has_stribeck = mismatch.has_stribeck
        self._plain_step = self._substeps == 1 and not self._has_stribeck
        self._tau_line: deque[Array] | None = None
        # the arm's joints come first in the plant, the encoders' (the rotors' with elastic
        # joints) are contiguous: slices are cheaper than fancy indexing
        if not (
            np.array_equal(self.index.arm_qpos, np.arange(6))
            and np.array_equal(self.index.arm_dof, np.arange(6))
        ):
            raise RuntimeError(f"arm joints are not the plant's first six: {self.index}")
        self._enc_q = _contiguous(self.index.motor_qpos, "encoder qpos")
        self._enc_v = _contiguous(self.index.motor_dof, "motor dof")
        self._elastic = mismatch.joint_elasticity
        self.reset()
        if self._elastic is not None:
            check_explicit_spring(self.model, self.data, self.index.arm_dof,
                                  self.index.motor_dof, self._elastic)

    # ------------------------------------------------------------------ state
    def reset(self) -> JointStateSample:
        """Back to the scene's start (attached per scene/config); returns the first sample."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.index.arm_qpos] = self.scene.start_q
        q0 = np.asarray(self.scene.start_q, dtype=float)
        if self._elastic is not None:  # the link at start_q, the flex splines wound up by g(q)
            self.data.qpos[self._enc_q] = q0
            mujoco.mj_forward(self.model, self.data)
            g_link = self.data.qfrc_bias[self.index.arm_dof].copy()
            q0 = q0 + g_link / np.asarray(self._elastic.stiffness, dtype=float)
            self.data.qpos[self._enc_q] = q0
        self.data.ctrl[:6] = self._hold.torque(q0, np.zeros(6))  # held, not falling, at t=0
        mujoco.mj_forward(self.model, self.data)
        self.counters = SimCounters()
        self.events: list[SafetyEventRecord] = []
        self._latched = False
        self._sensor = FTSensorModel(
            self.mismatch.ft, self.dt, np.random.default_rng(self.config.seed)
        )
        self._step = 0
        self._last_tau = np.zeros(6)
        self._last_status = RobotStatus.OK
        if self.mismatch.actuator_delay_steps > 0:
            self._tau_line = deque([self.data.ctrl[:6].copy()] * self.mismatch.actuator_delay_steps,
                                   maxlen=self.mismatch.actuator_delay_steps + 1)
        self.attached = False
        attach = self.scene.attached if self.config.attached is None else self.config.attached
        if attach:
            self.attach()
        self._wrench_true = self._true_wrench()
        self._last_wrench = WrenchSample(0, 0.0, self._sensor.measure(self._wrench_true))
        return self.joint_state()

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self._step * self.dt

    @property
    def sim_step(self) -> int:
        return self._step

    @property
    def protective_stop_latched(self) -> bool:
        return self._latched

    def joint_state(self) -> JointStateSample:
        """The current joint state sample (no stepping)."""
        d = self.data
        return JointStateSample(
            self._step,
            self.t,
            d.qpos[self._enc_q].copy(),
            d.qvel[self._enc_v].copy(),
            self._last_tau.copy(),
            self._last_status,
        )

    def link_state(self) -> tuple[Array, Array]:
        """Link-side joint position and velocity (6,), (6,): the encoders' (``joint_state``)
        for rigid joints, the flex splines' output side for elastic ones (no encoder there)."""
        d = self.data
        return d.qpos[:6].copy(), d.qvel[:6].copy()

    def last_wrench(self) -> WrenchSample:
        return self._last_wrench

    # ------------------------------------------------------------- attachment
    def attach(self) -> None:
        """Weld the tool to the handle at their CURRENT relative pose (nothing snaps)."""
        set_weld_to_current_pose(self.model, self.data, self.index)
        self.data.eq_active[self.index.attach_eq] = 1
        self.attached = True

    def detach(self) -> None:
        """Release the weld: the arm moves freely."""
        self.data.eq_active[self.index.attach_eq] = 0
        self.attached = False

    # ------------------------------------------------------------------ step
    def step(self, tau: Array | None, hold: bool = False) -> tuple[JointStateSample, WrenchSample]:
        """Apply ``tau`` (6,) [N m, gravity included] for dt; ``None``/``hold`` -> safe hold."""
        d = self.data
        q = d.qpos[self._enc_q]
        dq = d.qvel[self._enc_v]
        in_hold = hold or self._latched or tau is None
        if not in_hold:
            cmd = np.asarray(tau, dtype=float)
            if cmd.shape != (6,) or not np.isfinite(cmd).all():
                self.counters.rejected_commands += 1
                in_hold = True
        if in_hold:
            applied = self._hold.torque(q, dq)
            self.counters.safe_hold_steps += 1
        else:
            applied = cmd
        clipped = np.minimum(np.maximum(applied, self._tau_min), self._tau_max)
        if (clipped != applied).any():
            self.counters.torque_clipped_steps += 1
        if self._tau_line is not None:
            self._tau_line.append(clipped)
            if not in_hold:
                clipped = self._tau_line[0]
        d.ctrl[:6] = clipped
        if self._plain_step:
            mujoco.mj_step(self.model, d)  # sensors/site frames: start of step; qpos: end
        else:
            for _ in range(self._substeps):
                if self._has_stribeck:
                    d.qfrc_applied[self._enc_v] = stribeck_torque(
                        d.qvel[self._enc_v], self._stribeck, self.mismatch.stribeck_velocity)
                mujoco.mj_step(self.model, d)
        t_measured = self.t
        self._step += 1
        self.counters.steps += 1
        self._wrench_true = self._true_wrench()
        measured = self._sensor.measure(self._wrench_true)
        if not self._latched and self.config.limits.exceeded(measured):
            self._trip(measured)
        self._last_tau = clipped
        if self._latched:
            self._last_status = RobotStatus.PROTECTIVE_STOP
        elif in_hold:
            self._last_status = RobotStatus.SAFE_HOLD
        else:
            self._last_status = RobotStatus.OK
        self._last_wrench = WrenchSample(self._step, t_measured, measured)
        return self.joint_state(), self._last_wrench

    def _true_wrench(self) -> Array:
        d, ix = self.data, self.index
        f = d.sensordata[ix.force_adr : ix.force_adr + 3]
        n = d.sensordata[ix.torque_adr : ix.torque_adr + 3]
        R = d.site_xmat[ix.ft_site].reshape(3, 3)
        return environment_wrench(f, n, R, ix.ft_tool_mass, ix.ft_tool_com, self._gravity)

    def _trip(self, wrench: Array) -> None:
        self._latched = True
        self.counters.protective_stops += 1
        fn, nn = float(np.linalg.norm(wrench[:3])), float(np.linalg.norm(wrench[3:]))
        lim = self.config.limits
        self.events.append(
            SafetyEventRecord(
                self.t,
                self._step,
                EventKind.PROTECTIVE_STOP,
                f"wrench |f| = {fn:.1f} N, |n| = {nn:.1f} N m above the protective limits "
                f"({lim.force:g} N, {lim.torque:g} N m): safe hold until re-enabled",
                {"force_norm_N": fn, "moment_norm_Nm": nn},
            )
        )

    def re_enable(self) -> bool:
        """Release a protective stop if the wrench is back below the limits."""
        if not self._latched:
            return True
        if self.config.limits.exceeded(self._last_wrench.wrench):
            return False
        self._latched = False
        self.events.append(
            SafetyEventRecord(
                self.t, self._step, EventKind.RE_ENABLED, "protective stop released", {}
            )
        )
        return True

    def drain_events(self) -> list[SafetyEventRecord]:
        """Events raised since the last call."""
        out, self.events = self.events, []
        return out

    # ----------------------------------------------------------- ground truth
    def fixture_q(self) -> dict[str, float]:
        return {
            n: float(self.data.qpos[a]) for n, a in zip(self._fx_names, self._fx_adr, strict=True)
        }

    def ground_truth(self) -> GroundTruth:
        """MuJoCo truth at the current state (recomputes kinematics for the state's qpos)."""
        m, d, ix = self.model, self.data, self.index
        mujoco.mj_kinematics(m, d)
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[ix.tcp_site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[ix.tcp_site]
        fq = self.fixture_q()
        h_cmd: float | None = None
        h_real: float | None = None
        if self.scene.fixture.kind is FixtureKind.HELICAL:
            h_cmd = self.scene.fixture.pitch
            if abs(fq[HINGE_JOINT]) > MIN_ROTATION_FOR_PITCH:
                h_real = fq[SLIDE_JOINT] / fq[HINGE_JOINT]
        return GroundTruth(
            self._step, self.t, T, fq, h_cmd, h_real, self.attached, self._wrench_true.copy()
        )
