"""Clock 1 (docs/architecture.md): every core composed in one process, lock-step, on simulated time.

The one in-process composition: the experiments run it with direct edges, the parity
reference of the distributed stack (`screwrail.runtime.inprocess`) with the wire's edge
conversions (`RunSpec.wire`, screwrail/runtime/edges.py). The reshaper is its stage
(services/reshaper/stage.py) and the operator's frames go through the operator bridge's
device stage (services/operator_bridge/stage.py), the code the services run.

Per simulator step k (dt = 1 ms, t_k = k dt):

1. at a tick (k % tick_every == 0, 50 Hz): the command source gets the TCP pose of state k
   (the controller's nominal-model FK on the REAL joint state) and returns an operator
   command (an emulated operator through the operator bridge's frame encoding and device
   stage, or a replayed command stream); the reshaper turns it into a setpoint with the
   constraint in force (none, a fixed line, or the identifier's estimate); the setpoint
   applies from step k on;
2. the controller steps on (state k, the last measured wrench, the setpoint) -> torque;
   a rising edge of its haptic warning (30 N / 15 Nm) is fed back to the source at t_k;
3. the identifier: online (Algorithm 1) every `identifier_every` steps while identifying,
   with one more fit on all samples when the demonstration ends (the identify toggle goes
   off, or the run ends); or, with `ConstraintSource.DEMONSTRATION`, the identifier node's
   rule: every `identifier_every`-th state is sampled, a demonstration is the samples
   between the commands whose identify level rose and fell, fitted once when it ends; the
   estimate is in force from the next tick;
4. the simulator applies the torque for one step -> state k+1, wrench.

A protective stop of the simulator puts the controller in ``hold``; `re_enable_after`
seconds later the stop is released (as an operator pressing re-enable would), the controller
re-seeds its nominal robot from the real one and the reshaper restarts from the current pose.

Deterministic: every random number comes from `RunSpec.seed` (simulator sensor noise) and
the emulated operator's own seed; the same spec gives the same arrays bit for bit.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

import se3
from experiments.identification import DemonstrationStage, IdentifierStage, OnlineStage
from experiments.scenes import as_scene
from experiments.sources import (
    EmulatedSource,
    ReplaySource,
    ScenarioSource,
    Source,
    make_source,
)
from screwrail.runtime.edges import Edges, WireEdges
from services.controller import ControllerOutput, ControlSetpoint, RobotSample, make_controller
from services.controller.configs import BOUND_C, CONFIGURATIONS, ControllerConfig
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate, ConstraintKind
from services.operator_bridge.mapping import BridgeCommand
from services.reshaper.stage import ReshaperStage
from services.simulator.core import SimConfig, Simulator
from services.simulator.fixtures import HINGE_JOINT, SLIDE_JOINT
from services.simulator.mismatch import DEFAULT, ModelMismatch
from services.simulator.plant import DT
from services.simulator.safety import EventKind, RobotStatus
from services.simulator.scenes import Scene

__all__ = [
    "ConstraintSource", "EmulatedSource", "Event", "ReplaySource", "RunCounters", "RunSpec",
    "ScenarioSource", "Source", "Trajectory", "replay_of", "run", "same_result",
]

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

TICK_EVERY = 20  # simulator steps per operator / reshaper update (50 Hz)
IDENTIFIER_EVERY = 10  # simulator steps per identifier sample (100 Hz, as the node's default)
PROGRESS_EVERY = 500  # steps between progress callbacks
HOLD_MODE = "hold"

STATUS_CODES: dict[RobotStatus, int] = {s: i for i, s in enumerate(RobotStatus)}


class ConstraintSource(StrEnum):
    """Which constraint the reshaper (and the virtual fixture) use."""

    NONE = "none"
    FIXED = "fixed"  # RunSpec.constraint for the whole run
    ONLINE = "online"  # the online identifier's latest estimate (when its type is known)
    DEMONSTRATION = "demonstration"  # the identifier node's fit of each demonstration


@dataclass(frozen=True, eq=False)
class RunSpec:
    """Everything one lock-step run depends on (scene, plant, controller, commands, seed).

    constrain: whether operator commands are projected on the constraint (the reshaper's
        constrained mode); None = the controller configuration's `project` flag (N3, N4, C4).
    operator_constrains: the operator's constrain latch decides instead (the reshaper
        service's rule; `constrain` is then ignored).
    virtual_fixture_line: the line the VF (N2, C2) pulls toward, default = the constraint.
    identify: run the identifier while the command stream's `identifying` level is on
        (identify=True and always_identify=True: on every sample from t = 0).
    duration: the longest run [s]; a run ends `tail` s after the source has finished.
    tick_every: simulator steps per operator tick; 0 = no operator chain (the controller
        holds the pose it was seeded at).
    seed_reshaper: the reshaper starts holding at the start pose (the first command blends
        in); False: it starts unseeded and takes the first command as it is (the service's).
    wire: every edge between cores as on the wire of the distributed stack
        (screwrail.runtime.edges.WireEdges); False: the cores' values directly.
    nric_bandwidth: the NRIC inner-loop bandwidth ω [rad/s] of every configuration
        (experiments.settings.nric_gains); None = the configurations' own (50 rad/s).
    """

    scene: Scene | str
    controller: str
    source: Source
    duration: float
    seed: int = 0
    mismatch: ModelMismatch = DEFAULT
    constraint_source: ConstraintSource = ConstraintSource.NONE
    constraint: se3.ConstraintLine | None = None
    constrain: bool | None = None
    identify: bool = False
    always_identify: bool = False
    identifier_config: IdentifierConfig | None = None
    tail: float = 1.0
    re_enable_after: float | None = 2.0
    attached: bool | None = None
    tick_every: int = TICK_EVERY
    identifier_every: int = IDENTIFIER_EVERY
    name: str = ""
    operator_constrains: bool = False
    seed_reshaper: bool = True
    wire: bool = False
    nric_bandwidth: float | None = None

    def __post_init__(self) -> None:
        if self.controller not in CONFIGURATIONS:
            raise ValueError(f"unknown controller {self.controller!r}; {sorted(CONFIGURATIONS)}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive time [s], got {self.duration}")
        if self.constraint_source is ConstraintSource.FIXED and self.constraint is None:
            raise ValueError("constraint_source FIXED needs a constraint line")
        if (self.constraint_source in (ConstraintSource.ONLINE, ConstraintSource.DEMONSTRATION)
                and not self.identify):
            raise ValueError(f"constraint_source {self.constraint_source.name} needs "
                             "identify=True")
        if self.tick_every < 0 or self.identifier_every < 1:
            raise ValueError("tick_every must be >= 0 and identifier_every >= 1")
        if self.nric_bandwidth is not None and not (
            math.isfinite(self.nric_bandwidth) and self.nric_bandwidth > 0
        ):
            raise ValueError(f"nric_bandwidth must be > 0 rad/s, got {self.nric_bandwidth}")

    @property
    def projects(self) -> bool:
        """Whether commands go through the projection filter (eqs. 14-16), unless the
        operator decides (`operator_constrains`)."""
        return CONFIGURATIONS[self.controller].project if self.constrain is None else self.constrain

    @property
    def label(self) -> str:
        return self.name or f"{as_scene(self.scene).name}_{self.controller}"


@dataclass(frozen=True)
class Event:
    """Something that happened during a run (safety, haptic, identifier, re-enable)."""

    t: float  # [s] simulated time
    kind: str  # protective_stop, re_enabled, haptic_warning, estimate, ...
    detail: str


@dataclass(frozen=True)
class RunCounters:
    steps: int
    ticks: int
    protective_stops: int
    re_enables: int
    haptic_warnings: int  # rising edges of the controller's warning
    haptics_delivered: int  # warnings the source reacted to (0 for a replay)
    torque_clipped_steps: int  # simulator-side torque limit clipping
    safe_hold_steps: int
    energy_flow_clipped_steps: int
    identifier_samples: int
    identifier_fits: int
    identifier_accepted: int
    lie_error_clipped_steps: int = 0  # steps whose Lie-law error clip acted (eq. 21)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """What one run produced. 1 kHz arrays are indexed by state k = 0..n-1 (t = k dt);
    tick arrays (50 Hz) by tick. Poses are base-frame 4x4."""

    label: str
    scene: str
    controller: str
    seed: int
    mismatch: str  # ModelMismatch.description()
    t: Array  # (n,) [s]
    q: Array  # (n, 6) [rad]
    dq: Array  # (n, 6) [rad/s]
    pose: Array  # (n, 4, 4) TCP pose, nominal-model FK on the real joint state
    wrench: Array  # (n, 6) measured wrench used by the controller at step k (f, n)
    tau: Array  # (n, 6) [Nm] torque command of step k
    status: NDArray[np.int8]  # (n,) RobotStatus code of state k (STATUS_CODES)
    haptic: NDArray[np.bool_]  # (n,) controller haptic warning at step k
    tick_t: Array  # (m,) [s]
    command_pose: Array  # (m, 4, 4) operator command (T_base_tcp)
    command_engaged: NDArray[np.bool_]  # (m,)
    identifying: NDArray[np.bool_]  # (m,)
    setpoint_pose: Array  # (m, 4, 4) reshaper T_des
    setpoint_constrained: NDArray[np.bool_]  # (m,)
    setpoint_holding: NDArray[np.bool_]  # (m,)
    phase: tuple[str, ...]  # (m,) emulated operator phase ("" for a replay)
    fixture_q: Array  # (m, 2) [m, rad] fixture slide / hinge (nan when absent)
    events: tuple[Event, ...]
    commands: tuple[BridgeCommand, ...]  # the command stream (replayable)
    estimate: ConstraintEstimate | None  # the identifier's final estimate
    estimates: tuple[ConstraintEstimate, ...]  # every accepted online estimate, in order
    counters: RunCounters
    motion_window: tuple[float, float]  # [s] first..last tick the operator was moving
    constraint_changes: tuple[tuple[int, se3.ConstraintLine], ...] = ()  # (step k, line):
    #   the constraint in force from the tick of step k on (edge-converted, as the cores had it)
    wall_time_s: float = field(default=float("nan"), compare=False)
    max_tau_a_over_c: float = field(default=float("nan"), compare=False)  # max_k,i |τ_a,i|/c_i
    #   (c of section IV, also for the unbounded configurations)

    @property
    def position(self) -> Array:
        return self.pose[:, :3, 3]

    def array_fields(self) -> dict[str, Array]:
        """The numeric arrays (for determinism checks and saving)."""
        names = ("t", "q", "dq", "pose", "wrench", "tau", "status", "haptic", "tick_t",
                 "command_pose", "command_engaged", "identifying", "setpoint_pose",
                 "setpoint_constrained", "setpoint_holding", "fixture_q")
        return {n: np.asarray(getattr(self, n)) for n in names}


def _moving(phase: str) -> bool:
    return phase in ("moving", "paused", "haptic_wait")


# ------------------------------------------------------------------ the runner
def run(
    spec: RunSpec, progress: Callable[[float], None] | None = None
) -> Trajectory:
    """Run `spec` lock-step to its end; `progress(sim_seconds_done)` every 0.5 s simulated."""
    wall0 = time.perf_counter()
    scene = as_scene(spec.scene)
    sim = Simulator(scene, spec.mismatch, SimConfig(seed=spec.seed, attached=spec.attached))
    ctl = make_controller(spec.controller, configs=_configs(spec.nric_bandwidth))
    reshaper = ReshaperStage()
    source = make_source(spec.source)
    edges: Edges = WireEdges() if spec.wire else Edges()
    ident = _identifier(spec, edges)
    constraint = _Constraint(spec, ident, edges)
    projects = spec.projects
    vf = CONFIGURATIONS[spec.controller].virtual_fixture
    ticks = spec.tick_every > 0

    n_max = int(round(spec.duration / DT)) + 1
    m_max = n_max // max(spec.tick_every, 1) + 2 if ticks else 0
    t_arr = np.zeros(n_max)
    q_arr = np.zeros((n_max, 6))
    dq_arr = np.zeros((n_max, 6))
    pose_arr = np.zeros((n_max, 4, 4))
    w_arr = np.zeros((n_max, 6))
    tau_arr = np.zeros((n_max, 6))
    status_arr = np.zeros(n_max, dtype=np.int8)
    haptic_arr = np.zeros(n_max, dtype=bool)
    tick_t = np.zeros(m_max)
    cmd_pose = np.zeros((m_max, 4, 4))
    cmd_eng = np.zeros(m_max, dtype=bool)
    ident_arr = np.zeros(m_max, dtype=bool)
    sp_pose = np.zeros((m_max, 4, 4))
    sp_con = np.zeros(m_max, dtype=bool)
    sp_hold = np.zeros(m_max, dtype=bool)
    fx_q = np.full((m_max, 2), np.nan)
    phases: list[str] = []
    events: list[Event] = []
    commands: list[BridgeCommand] = []
    estimates: list[ConstraintEstimate] = []

    state, wrench = sim.joint_state(), sim.last_wrench()
    if spec.seed_reshaper:
        T_now, _ = ctl.evaluator.tcp_state(state.q, state.dq)
        reshaper.seed(T_now, 0.0)
    setpoint: ControlSetpoint | None = None
    last_cmd: BridgeCommand | None = None
    prev_haptic = False
    was_identifying = False
    haptic_edges = 0
    re_enables = 0
    ef_clipped = 0
    lie_clipped = 0
    tau_a_over_c = 0.0
    inv_c = 1.0 / BOUND_C
    mode = spec.controller
    stopped_at: float | None = None
    t_finished: float | None = None
    t_move: float | None = None
    t_moved_last = 0.0
    m = 0
    n = 0
    for k in range(n_max):
        t = k * DT
        q, dq = edges.vector(state.q), edges.vector(state.dq)
        w = edges.vector(wrench.wrench)
        # --- 50 Hz: operator -> reshaper -> setpoint -------------------------------------
        if ticks and k % spec.tick_every == 0:
            T_meas, _ = ctl.evaluator.tcp_state(q, dq)
            cmd = source.command(t, edges.tcp_pose(T_meas))
            if cmd is not None:
                if last_cmd is None or cmd.seq != last_cmd.seq or cmd.t != last_cmd.t:
                    commands.append(cmd)
                last_cmd = cmd
            line = constraint.line(k, t)
            inp = None
            if cmd is not None:
                asked = cmd.constrained if spec.operator_constrains else projects
                inp = edges.operator_input(cmd, asked)
            may_project = projects or spec.operator_constrains
            # the reshaper's stage (services/reshaper/stage.py): its hold rule holds the
            # measured TCP pose, also a hold before any setpoint
            out = reshaper.reshape(t, inp, line if may_project else None,
                                   edges.tcp_pose(T_meas))
            if out is not None:
                setpoint = edges.control_setpoint(out, t, line, vf)
            phase = source.phase()
            phases.append(phase)
            if _moving(phase):
                if t_move is None:
                    t_move = t
                t_moved_last = t
            tick_t[m] = t
            if last_cmd is not None:
                cmd_pose[m] = last_cmd.T_base_tcp
                cmd_eng[m] = last_cmd.engaged
                ident_arr[m] = last_cmd.identifying
            else:
                cmd_pose[m] = T_meas
            if out is not None:
                sp_pose[m] = out.T_des
                sp_con[m] = out.constrained
                sp_hold[m] = out.holding
            fq = sim.fixture_q()
            fx_q[m] = (fq.get(SLIDE_JOINT, np.nan), fq.get(HINGE_JOINT, np.nan))
            m += 1
            if t_finished is None and source.finished():
                t_finished = t
        # --- 1 kHz: controller ------------------------------------------------------------
        if stopped_at is not None and spec.re_enable_after is not None and (
            t >= stopped_at + spec.re_enable_after
        ) and sim.re_enable():
            stopped_at = None
            mode = spec.controller
            re_enables += 1
            events.append(Event(t, "re_enabled", "protective stop released; controller "
                                "re-seeded from the real robot"))
            T_now, _ = ctl.evaluator.tcp_state(q, dq)
            reshaper.seed(T_now, t)
            setpoint = None
        result: ControllerOutput = ctl.step(
            RobotSample(q=q, dq=dq, wrench=w), setpoint, mode=mode, dt=DT
        )
        tau = edges.vector(result.tau)
        if result.status.energy_flow_clipped:
            ef_clipped += 1
        if result.status.lie_error_clipped:
            lie_clipped += 1
        tau_a_over_c = max(tau_a_over_c, float(np.max(np.abs(result.tau_a) * inv_c)))
        if result.haptic_warning and not prev_haptic:
            haptic_edges += 1
            f, nn = np.linalg.norm(w[:3]), np.linalg.norm(w[3:])
            events.append(Event(t, "haptic_warning", f"|f| = {f:.1f} N, |n| = {nn:.2f} N m"))
            source.on_haptic(t)
        prev_haptic = result.haptic_warning
        # --- identifier ---------------------------------------------------------------------
        identifying = spec.always_identify or (last_cmd is not None and last_cmd.identifying)
        if ident is not None:
            for est in ident.step(k, t, state.t, result.T_base_tcp, w, identifying,
                                  was_identifying):
                _note(est, t, estimates, events)
        was_identifying = identifying
        # --- record state k -----------------------------------------------------------------
        t_arr[k] = t
        q_arr[k] = q
        dq_arr[k] = dq
        pose_arr[k] = result.T_base_tcp
        w_arr[k] = w
        tau_arr[k] = tau
        status_arr[k] = STATUS_CODES[state.status]
        haptic_arr[k] = result.haptic_warning
        n = k + 1
        # --- plant ---------------------------------------------------------------------------
        state, wrench = sim.step(tau)
        for ev in sim.drain_events():
            if ev.kind is EventKind.PROTECTIVE_STOP:
                events.append(Event(ev.t, "protective_stop", ev.detail))
                stopped_at = ev.t
                mode = HOLD_MODE
            elif ev.kind is not EventKind.RE_ENABLED:
                events.append(Event(ev.t, str(ev.kind), ev.detail))
        if progress is not None and k % PROGRESS_EVERY == PROGRESS_EVERY - 1:
            progress(PROGRESS_EVERY * DT)
        if t_finished is not None and t >= t_finished + spec.tail:
            break
    if progress is not None:
        progress((n % PROGRESS_EVERY) * DT)
    c = sim.counters
    counters = RunCounters(
        steps=n,
        ticks=m,
        protective_stops=c.protective_stops,
        re_enables=re_enables,
        haptic_warnings=haptic_edges,
        haptics_delivered=source.delivered,
        torque_clipped_steps=c.torque_clipped_steps,
        safe_hold_steps=c.safe_hold_steps,
        energy_flow_clipped_steps=ef_clipped,
        identifier_samples=0 if ident is None else ident.samples,
        identifier_fits=0 if ident is None else ident.fits,
        identifier_accepted=0 if ident is None else ident.accepted,
        lie_error_clipped_steps=lie_clipped,
    )
    if ident is not None:
        for est in ident.end(was_identifying):
            _note(est, t_arr[n - 1], estimates, events)
        if ident.estimate is None:
            events.append(Event(t_arr[n - 1], "no_estimate",
                                f"identifier: no accepted fit from {ident.samples} samples"))
    window = (t_move if t_move is not None else 0.0, t_moved_last if t_move else t_arr[n - 1])
    return Trajectory(
        label=spec.label,
        scene=scene.name,
        controller=spec.controller,
        seed=spec.seed,
        mismatch=spec.mismatch.description(),
        t=t_arr[:n], q=q_arr[:n], dq=dq_arr[:n], pose=pose_arr[:n], wrench=w_arr[:n],
        tau=tau_arr[:n], status=status_arr[:n], haptic=haptic_arr[:n],
        tick_t=tick_t[:m], command_pose=cmd_pose[:m], command_engaged=cmd_eng[:m],
        identifying=ident_arr[:m], setpoint_pose=sp_pose[:m], setpoint_constrained=sp_con[:m],
        setpoint_holding=sp_hold[:m], phase=tuple(phases), fixture_q=fx_q[:m],
        events=tuple(events), commands=tuple(commands),
        estimate=None if ident is None else ident.estimate,
        estimates=tuple(estimates), counters=counters, motion_window=window,
        constraint_changes=tuple(constraint.changes),
        wall_time_s=time.perf_counter() - wall0,
        max_tau_a_over_c=tau_a_over_c,
    )


def _configs(nric_bandwidth: float | None) -> Mapping[str, ControllerConfig]:
    """The named configurations, with the NRIC gains of `nric_bandwidth` when given."""
    if nric_bandwidth is None:
        return CONFIGURATIONS
    from experiments.settings import nric_gains

    gains = nric_gains(nric_bandwidth)
    return {name: replace(cfg, nric=gains) for name, cfg in CONFIGURATIONS.items()}


def _identifier(spec: RunSpec, edges: Edges) -> IdentifierStage | None:
    if not spec.identify:
        return None
    if spec.constraint_source is ConstraintSource.DEMONSTRATION:
        return DemonstrationStage(spec.identifier_every, edges, spec.identifier_config)
    return OnlineStage(spec.identifier_every, spec.identifier_config)


class _Constraint:
    """The constraint in force; one ConstraintLine object per estimate (the reshaper takes a
    new object for a new constraint and hands over to it)."""

    def __init__(self, spec: RunSpec, ident: IdentifierStage | None, edges: Edges) -> None:
        self.spec = spec
        self.ident = ident
        self.edges = edges
        self.changes: list[tuple[int, se3.ConstraintLine]] = []
        self._est: ConstraintEstimate | None = None
        self._line: se3.ConstraintLine | None = None

    def line(self, k: int, t: float) -> se3.ConstraintLine | None:
        """The line in force at the tick of step k (time t)."""
        line = self._current(t)
        if line is not None and (not self.changes or self.changes[-1][1] is not line):
            self.changes.append((k, line))
        return line

    def _current(self, t: float) -> se3.ConstraintLine | None:
        src = self.spec.constraint_source
        if src is ConstraintSource.FIXED:
            return self.spec.constraint
        if src is ConstraintSource.DEMONSTRATION and isinstance(self.ident, DemonstrationStage):
            return self.ident.line
        if src is ConstraintSource.ONLINE and self.ident is not None:
            est = self.ident.estimate
            if est is not None and est.kind is not ConstraintKind.UNKNOWN:
                if est is not self._est:
                    self._est, self._line = est, self.edges.constraint(est, t)
                return self._line
        return None


def _note(
    est: ConstraintEstimate, t: float, estimates: list[ConstraintEstimate],
    events: list[Event],
) -> None:
    estimates.append(est)
    events.append(Event(t, "estimate", _describe(est)))


def _describe(est: ConstraintEstimate) -> str:
    b = est.base
    parts = [f"{est.kind}", "S = " + np.array2string(b.axis, precision=4)]
    if b.radius is not None:
        parts.append(f"r = {100 * b.radius:.2f} cm")
    if b.pitch is not None:
        parts.append(f"h = {1000 * b.pitch:.2f} mm/rad")
    return ", ".join(parts) + f" ({est.samples_used} samples)"


def replay_of(traj: Trajectory) -> ReplaySource:
    """The command stream of a run as a replay source (the paper's recorded trajectory)."""
    return ReplaySource(traj.commands)


def _equal(a: NDArray[np.generic], b: NDArray[np.generic]) -> bool:
    nan = np.issubdtype(a.dtype, np.floating)
    return bool(np.array_equal(a, b, equal_nan=nan))


def same_result(a: Trajectory, b: Trajectory) -> bool:
    """Bit-for-bit equality of two runs' arrays, events, commands and counters."""
    fa, fb = a.array_fields(), b.array_fields()
    if any(not _equal(fa[k], fb[k]) for k in fa):
        return False
    if len(a.commands) != len(b.commands):
        return False
    return a.events == b.events and a.counters == b.counters and a.phase == b.phase and all(
        np.array_equal(x.T_base_tcp, y.T_base_tcp) and x.seq == y.seq and x.t == y.t
        for x, y in zip(a.commands, b.commands, strict=True)
    )
