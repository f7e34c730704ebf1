"""The telemetry core: schemas messages in, Rerun log calls out; one `log_<thing>()` per stream.

No clock, no thread, no transport: time is the message stamp (timeline ``sim_time``) and the
caller's ``receive_time`` (timeline ``receive_time``). Rerun adds its own ``log_time``. The
recording stream is injected (`sinks.open_recording`), so an experiment can call `handle`
directly, without Zenoh, and write one recording per run. Not thread-safe: a caller on
several threads (Zenoh callbacks) serialises calls (`node.TelemetryNode` holds a lock).
"""

from __future__ import annotations

import logging
from collections import Counter, OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Self

import numpy as np
import rerun as rr

import se3
from schemas import (
    ConstraintEstimate,
    ControllerMode,
    HapticFeedback,
    JointState,
    Message,
    NodeStats,
    OperatorCommand,
    Pose,
    SafetyEvent,
    Setpoint,
    SimGroundTruth,
    TcpState,
    TorqueCommand,
    Wrench,
)
from schemas.dedupe import EventDedupe
from services.metrics import track_closest_alphas
from services.telemetry import paths
from services.telemetry.arm import ArmDrawing
from services.telemetry.config import DEFAULT_CONFIG, TelemetryConfig

log = logging.getLogger(__name__)

_BLUE = (40, 120, 255)
_GREEN = (40, 200, 80)
_GREY = (150, 150, 150)
_ORANGE = (255, 150, 0)
_RED = (230, 40, 40)
_PURPLE = (170, 90, 220)
_CYAN = (40, 190, 220)

# Marker sizes in UI points (negative radii in Rerun): the same on screen at any zoom, so a
# trail of commands never hides the arm or the path when the camera is close.
_TRAIL_UI = -2.0
_COMMAND_UI = -4.0
_SETPOINT_UI = -3.0
_TRUTH_UI = -1.5
_LINE_UI = -1.5

_SAFETY_LEVEL: Mapping[str, rr.TextLogLevel] = {
    "haptic_warning": rr.TextLogLevel.WARN,
    "protective_stop": rr.TextLogLevel.ERROR,
    "watchdog_trip": rr.TextLogLevel.ERROR,
    "fault": rr.TextLogLevel.CRITICAL,
    "recovered": rr.TextLogLevel.INFO,
    "re_enabled": rr.TextLogLevel.INFO,
}
_JOINT_NAMES = [f"j{i}" for i in range(1, 7)]
_BUTTON_NAMES = ["enable", "clutch", "identify", "constrained"]


@dataclass(frozen=True)
class TelemetryCounts:
    """What the core did so far, by message type (``joint_state`` ...)."""

    handled: Mapping[str, int]
    """Messages passed to `handle`."""
    logged: Mapping[str, int]
    """Messages that produced log calls (the rest were decimated away)."""
    unmatched_answers: int
    """Answers (torque command, TCP state, setpoint) whose request was never seen."""
    rejected: Mapping[str, int]
    """Rejections reported through `log_rejection`, by SchemaError reason."""
    invalid_constraints: int
    """Constraint estimates whose line could not be built (not drawn, not used)."""
    duplicate_events: int = 0
    """Safety events received again (a publisher's outbox re-publishes them after a router
    outage, same key, source, seq and stamp): dropped, not handled or logged twice."""


class _AnswerClock:
    """Receive times of recent requests by seq, to time their answers (same clock)."""

    def __init__(self, window: int) -> None:
        self._t: OrderedDict[int, float] = OrderedDict()
        self._window = window

    def note(self, seq: int, t: float) -> None:
        self._t[seq] = t
        self._t.move_to_end(seq)
        while len(self._t) > self._window:
            self._t.popitem(last=False)

    def age(self, seq: int, t: float) -> float | None:
        """Seconds from the request `seq` to now (`t`); None when it was never seen."""
        t0 = self._t.get(seq)
        return None if t0 is None else t - t0


class _Peak:
    """Maximum of a value over the messages between two logged ones."""

    def __init__(self) -> None:
        self._v: float | None = None

    def add(self, v: float) -> None:
        self._v = v if self._v is None else max(self._v, v)

    def take(self) -> float | None:
        v, self._v = self._v, None
        return v


class _CounterRows:
    """Counter samples buffered per entity and sent as one chunk each (rr.send_columns).

    A node publishes ~20 counters per second; logged row by row, each would cost one chunk
    (~0.7 kB of framing) per counter per batcher flush, several times the data itself.
    """

    def __init__(self) -> None:
        self._rows: dict[str, list[tuple[float, float, float]]] = {}
        self.since: float | None = None

    def add(self, path: str, sim_t: float, receive_t: float, value: float) -> None:
        if self.since is None:
            self.since = receive_t
        self._rows.setdefault(path, []).append((sim_t, receive_t, value))

    def send(self, stream: rr.RecordingStream) -> None:
        """Send every buffered entity as one chunk (no log_time: these rows have none)."""
        for path, rows in self._rows.items():
            sim_t, receive_t, values = zip(*rows, strict=True)
            stream.send_columns(
                path,
                indexes=[rr.TimeColumn(paths.SIM_TIME, duration=sim_t),
                         rr.TimeColumn(paths.RECEIVE_TIME, duration=receive_t)],
                columns=rr.Scalars.columns(scalars=values),
            )
        self._rows.clear()
        self.since = None


def _position(pose: Pose) -> list[float]:
    return list(pose.position)


def _matrix(pose: Pose) -> np.ndarray:
    return se3.pose_from_pq(pose.position, pose.quaternion_xyzw)


def constraint_line(msg: ConstraintEstimate) -> se3.ConstraintLine:
    """The path function of an estimate: T0 exp(lambda_perp + alpha l) (eqs. 14-16)."""
    return se3.ConstraintLine(_matrix(msg.t0), np.array(msg.line), np.array(msg.lambda_bar),
                              msg.rho)


def path_alphas(line: se3.ConstraintLine, config: TelemetryConfig) -> np.ndarray:
    """Path parameters to draw: the demonstrated span 0 .. 2 alpha(lambda_bar), widened.

    alpha(lambda_bar) is the mean of the demonstration's alphas (eq. 9) and T0 is its start
    (alpha ~ 0), so a demonstration sampled evenly ends near 2 alpha(lambda_bar).
    """
    end = 2.0 * float(line.alpha_of(line.lambda_bar))
    lo, hi = min(0.0, end), max(0.0, end)
    if hi - lo < config.min_path_span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * config.min_path_span, mid + 0.5 * config.min_path_span
    margin = config.path_margin * (hi - lo)
    return np.linspace(lo - margin, hi + margin, config.path_samples)


class _Deviation:
    """Position distance of the TCP to a constraint path, tracking alpha continuously
    (services.metrics.track_closest_alphas, the experiments' definition)."""

    def __init__(self, line: se3.ConstraintLine, half_width: float) -> None:
        self.line = line
        self._half_width = half_width
        self._alpha: float | None = None

    def __call__(self, pose: Pose) -> float:
        """Distance [m] (se3.ConstraintLine.distance, bracketed near the last alpha)."""
        if self._alpha is None:  # first sample: start from the Lie-algebra projection
            self._alpha = float(self.line.alpha_of(self.line.lambda_of_pose(_matrix(pose))))
        dist, alpha = track_closest_alphas(self.line, [pose.position], self._alpha,
                                           self._half_width)
        self._alpha = float(alpha[0])
        return float(dist[0])


class Telemetry:
    """Logs every screwrail message type to one Rerun recording stream.

    `handle(key, msg, receive_time)` dispatches on the message type to a `log_<thing>()`.
    1 kHz streams are decimated (`TelemetryConfig.decimation`); the rest are logged in full.
    `reference` is an optional known path (the fixture's ground truth in experiments): the
    TCP's distance to it goes to ``metrics/deviation_reference_mm``.
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        config: TelemetryConfig = DEFAULT_CONFIG,
        reference: se3.ConstraintLine | None = None,
    ) -> None:
        self.stream = stream
        self.config = config
        self._handled: Counter[str] = Counter()
        self._logged: Counter[str] = Counter()
        self._rejected: Counter[str] = Counter()
        self._unmatched = 0
        self._invalid_constraints = 0
        self._events = EventDedupe(config.event_dedupe)
        self._seen: Counter[str] = Counter()  # per decimated stream (by key)
        self._t_first: float | None = None
        self._last_stamp = 0.0
        self._arm = ArmDrawing()
        self._last_status: str | None = None
        self._state_rx = _AnswerClock(config.answer_window)
        self._command_rx = _AnswerClock(config.answer_window)
        self._peaks: dict[str, _Peak] = {}
        self._thresholds_at: float | None = None  # sim_time of the last threshold row
        self._deviation: _Deviation | None = None
        self._drawing: tuple[rr.Arrows3D, rr.LineStrips3D] | None = None  # in force
        self._drawn_at = 0.0  # sim_time of its last drawing
        self._counter_rows = _CounterRows()
        self._reference = (
            _Deviation(reference, config.deviation_half_width) if reference else None
        )
        self._dispatch: dict[type[Message], Callable[[Any, float, str], None]] = {
            JointState: self.log_joint_state,
            Wrench: self.log_wrench,
            TcpState: self.log_tcp_state,
            TorqueCommand: self.log_torque_command,
            OperatorCommand: self.log_operator_command,
            HapticFeedback: self.log_haptic,
            Setpoint: self.log_setpoint,
            ConstraintEstimate: self.log_constraint,
            ControllerMode: self.log_mode,
            SafetyEvent: self.log_safety_event,
            SimGroundTruth: self.log_ground_truth,
            NodeStats: self.log_node_stats,
        }
        self.log_static()

    # ---- entry points ------------------------------------------------------------------

    def handle(self, key: str, msg: Message, receive_time: float) -> None:
        """Log one decoded message received on `key` at `receive_time` [s, caller's clock]."""
        fn = self._dispatch.get(type(msg))
        if fn is None:
            known = ", ".join(sorted(c.__name__ for c in self._dispatch))
            raise TypeError(f"telemetry cannot log a {type(msg).__name__} (key {key!r}); "
                            f"known: {known}")
        if isinstance(msg, SafetyEvent) and not self._events.first(key, msg):
            return  # a re-published copy (screwrail.runtime.event_outbox): once is enough
        self._handled[msg.type] += 1
        if not isinstance(msg, NodeStats):
            self._last_stamp = msg.stamp  # sim "now", for stats and counters
        fn(msg, receive_time, key)

    def log_rejection(self, key: str, reason: str, receive_time: float) -> None:
        """Count a payload rejected at the edge (SchemaError.reason) and log the count."""
        self._rejected[reason] += 1
        self._at(self._last_stamp, receive_time)
        self.stream.log(self._counter_path(paths.TELEMETRY, f"rejected.{reason}"),
                        rr.Scalars(float(self._rejected[reason])))

    def log_counters(self, counters: Mapping[str, int], receive_time: float) -> None:
        """Log this recording's own counters (e.g. its bus's BusStats) as telemetry/<name>.

        Buffered like NodeStats (`TelemetryConfig.counter_batch_s`)."""
        self._add_counters(paths.TELEMETRY, counters, receive_time)

    def flush_counters(self) -> None:
        """Send the buffered counter rows now (`close` does it too)."""
        self._counter_rows.send(self.stream)

    def counts(self) -> TelemetryCounts:
        """A snapshot of what was handled, logged and rejected."""
        return TelemetryCounts(dict(self._handled), dict(self._logged), self._unmatched,
                               dict(self._rejected), self._invalid_constraints,
                               self._events.duplicates)

    def close(self) -> None:
        """Flush the stream to its sinks and disconnect them (the file is complete after)."""
        self.flush_counters()
        self.stream.flush()
        self.stream.disconnect()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ---- static styling ----------------------------------------------------------------

    def log_static(self) -> None:
        """Styling logged once (static): frame convention, colours, radii, series names."""
        s = self.stream
        s.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        s.log(paths.TCP_ACTUAL, rr.Points3D.from_fields(radii=_TRAIL_UI, colors=_BLUE),
              static=True)
        s.log(paths.TCP_FRAME, rr.TransformAxes3D(0.05), static=True)
        s.log(paths.OPERATOR_COMMAND, rr.Points3D.from_fields(radii=_COMMAND_UI), static=True)
        s.log(paths.SETPOINT, rr.Points3D.from_fields(radii=_SETPOINT_UI), static=True)
        s.log(paths.SIM_TCP, rr.Points3D.from_fields(radii=_TRUTH_UI, colors=_PURPLE),
              static=True)
        s.log(paths.CONSTRAINT_PATH, rr.LineStrips3D.from_fields(radii=_LINE_UI, colors=_RED),
              static=True)
        s.log(paths.CONSTRAINT_AXIS, rr.Arrows3D.from_fields(radii=_LINE_UI, colors=_RED),
              static=True)
        self._arm.log_static(s)
        series = {
            paths.JOINT_Q: _JOINT_NAMES,
            paths.JOINT_TAU_MEASURED: _JOINT_NAMES,
            paths.JOINT_TAU_COMMAND: _JOINT_NAMES,
            paths.OPERATOR_BUTTONS: _BUTTON_NAMES,
            paths.WRENCH_FORCE: ["|f| peak [N]"],
            paths.WRENCH_TORQUE: ["|n| peak [Nm]"],
            paths.DEVIATION_MM: ["deviation [mm]"],
            paths.DEVIATION_REFERENCE_MM: ["deviation from reference [mm]"],
            paths.LATENCY_TORQUE_MS: ["state -> torque peak [ms]"],
            paths.LATENCY_TCP_MS: ["state -> tcp peak [ms]"],
            paths.LATENCY_SETPOINT_MS: ["command -> setpoint [ms]"],
            paths.TCP_SPEED: ["|v| [m/s]"],
            paths.SETPOINT_ALPHA: ["alpha"],
        }
        for path, names in series.items():
            s.log(path, rr.SeriesLines(names=names), static=True)
        c = self.config
        thresholds = {
            paths.FORCE_HAPTIC: (f"haptic warning {c.haptic_force_N:g} N", _ORANGE),
            paths.FORCE_STOP: (f"protective stop {c.stop_force_N:g} N", _RED),
            paths.MOMENT_HAPTIC: (f"haptic warning {c.haptic_moment_Nm:g} Nm", _ORANGE),
            paths.MOMENT_STOP: (f"protective stop {c.stop_moment_Nm:g} Nm", _RED),
        }
        for path, (name, colour) in thresholds.items():
            s.log(path, rr.SeriesLines(names=[name], colors=[colour], widths=[1.0]),
                  static=True)
        # one point per estimate (rare: refits, then the final one), so markers, not lines
        dot, low, high = (rr.components.MarkerShape.Circle, rr.components.MarkerShape.Down,
                          rr.components.MarkerShape.Up)
        estimate: dict[str, tuple[list[str], list[tuple[int, int, int]],
                                  list[rr.components.MarkerShape]]] = {
            paths.IDENT_RADIUS_CM: (["r [cm]"], [_RED], [dot]),
            paths.IDENT_RADIUS_95_CM: (["r - 95 %", "r + 95 %"], [_GREY, _GREY], [low, high]),
            paths.IDENT_PITCH: (["h [mm/rad]"], [_RED], [dot]),
            paths.IDENT_PITCH_95: (["h - 95 %", "h + 95 %"], [_GREY, _GREY], [low, high]),
            paths.IDENT_AXIS: (["S x", "S y", "S z"], [_RED, _GREEN, _BLUE], [dot] * 3),
            paths.IDENT_AXIS_95_DEG: (["axis 95 % bound [deg]"], [_ORANGE], [dot]),
            paths.IDENT_SAMPLES: (["N samples"], [_GREY], [dot]),
            paths.IDENT_MED: (["MED"], [_PURPLE], [dot]),
            paths.IDENT_SV_RATIO: (["sigma2/sigma1"], [_CYAN], [dot]),
        }
        for path, (names, colours, markers) in estimate.items():
            s.log(path, rr.SeriesPoints(names=names, colors=colours, markers=markers,
                                        marker_sizes=[4.0] * len(names)), static=True)

    # ---- one log_<thing>() per stream --------------------------------------------------

    def log_joint_state(self, msg: JointState, receive_time: float, key: str = "") -> None:
        """Joint positions and measured torques (decimated); robot status on change."""
        self._state_rx.note(msg.seq, receive_time)
        if msg.status != self._last_status:
            self._at(msg.stamp, receive_time)
            level = rr.TextLogLevel.INFO if msg.status == "ok" else rr.TextLogLevel.WARN
            self.stream.log(paths.ROBOT_STATUS, rr.TextLog(f"robot status: {msg.status}",
                                                           level=level))
            self._last_status = msg.status
        if not self._keep(key or msg.type):
            return
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.JOINT_Q, rr.Scalars(msg.q))
        self.stream.log(paths.JOINT_TAU_MEASURED, rr.Scalars(msg.tau_measured))
        self._arm.log_pose(self.stream, msg.q)
        self._logged[msg.type] += 1

    def log_wrench(self, msg: Wrench, receive_time: float, key: str = "") -> None:
        """Force and moment norms, each the peak over the decimation window."""
        force = self._peak(paths.WRENCH_FORCE)
        torque = self._peak(paths.WRENCH_TORQUE)
        force.add(float(np.linalg.norm(msg.force)))
        torque.add(float(np.linalg.norm(msg.torque)))
        if not self._keep(key or msg.type):
            return
        self._at(msg.stamp, receive_time)
        self._log_peak(paths.WRENCH_FORCE)
        self._log_peak(paths.WRENCH_TORQUE)
        last = self._thresholds_at
        if last is None or not 0 <= msg.stamp - last < self.config.threshold_period_s:
            self._log_thresholds()
            self._thresholds_at = msg.stamp
        self._logged[msg.type] += 1

    def _log_thresholds(self) -> None:
        """The haptic and protective-stop thresholds as rows beside the wrench norms (a
        time-series view draws a constant as a line through its rows)."""
        c = self.config
        for path, value in ((paths.FORCE_HAPTIC, c.haptic_force_N),
                            (paths.FORCE_STOP, c.stop_force_N),
                            (paths.MOMENT_HAPTIC, c.haptic_moment_Nm),
                            (paths.MOMENT_STOP, c.stop_moment_Nm)):
            self.stream.log(path, rr.Scalars(value))

    def log_tcp_state(self, msg: TcpState, receive_time: float, key: str = "") -> None:
        """TCP trail point, frame and speed (decimated); deviation from the constraint path;
        the constraint in force drawn again every `TelemetryConfig.constraint_period_s`."""
        self._answer(self._state_rx, msg.answers_state_seq, receive_time, paths.LATENCY_TCP_MS)
        if not self._keep(key or msg.type):
            return
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.TCP_ACTUAL, rr.Points3D([_position(msg.pose)]))
        self.stream.log(paths.TCP_FRAME, rr.Transform3D(translation=msg.pose.position,
                                                        quaternion=rr.Quaternion(xyzw=msg.pose.quaternion_xyzw)))
        self.stream.log(paths.TCP_SPEED, rr.Scalars(float(np.linalg.norm(msg.twist[:3]))))
        self._log_peak(paths.LATENCY_TCP_MS)
        if self._drawing is not None and not (
                0 <= msg.stamp - self._drawn_at < self.config.constraint_period_s):
            self._draw_constraint(msg.stamp)
        if self._deviation is not None:
            self.stream.log(paths.DEVIATION_MM, rr.Scalars(1e3 * self._deviation(msg.pose)))
        if self._reference is not None:
            self.stream.log(paths.DEVIATION_REFERENCE_MM,
                            rr.Scalars(1e3 * self._reference(msg.pose)))
        self._logged[msg.type] += 1

    def log_torque_command(self, msg: TorqueCommand, receive_time: float, key: str = "") -> None:
        """Commanded joint torques and the state -> command latency (decimated, peak)."""
        self._answer(self._state_rx, msg.answers_state_seq, receive_time,
                     paths.LATENCY_TORQUE_MS)
        if not self._keep(key or msg.type):
            return
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.JOINT_TAU_COMMAND, rr.Scalars(msg.tau))
        self._log_peak(paths.LATENCY_TORQUE_MS)
        self._logged[msg.type] += 1

    def log_operator_command(self, msg: OperatorCommand, receive_time: float,
                             key: str = "") -> None:
        """Desired TCP position (green when enabled and fresh) and the buttons (0/1)."""
        self._command_rx.note(msg.seq, receive_time)
        self._at(msg.stamp, receive_time)
        live = msg.buttons.enable and not msg.stale
        self.stream.log(paths.OPERATOR_COMMAND,
                        rr.Points3D([_position(msg.pose)], colors=_GREEN if live else _GREY))
        b = msg.buttons
        self.stream.log(paths.OPERATOR_BUTTONS, rr.Scalars(
            [float(b.enable), float(b.clutch), float(b.identify), float(b.constrained)]))
        self._logged[msg.type] += 1

    def log_haptic(self, msg: HapticFeedback, receive_time: float, key: str = "") -> None:
        """A vibration request sent to the operator."""
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.OPERATOR_HAPTIC, rr.TextLog(
            f"haptic {msg.reason}: strength {msg.strength:.2f} for {msg.duration_s:.2f} s",
            level=rr.TextLogLevel.WARN))
        self._logged[msg.type] += 1

    def log_setpoint(self, msg: Setpoint, receive_time: float, key: str = "") -> None:
        """Projected setpoint position (orange when constrained), alpha, command latency."""
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.SETPOINT, rr.Points3D(
            [_position(msg.pose_des)], colors=_ORANGE if msg.constrained else _CYAN))
        if msg.constrained:
            self.stream.log(paths.SETPOINT_ALPHA, rr.Scalars(msg.alpha))
        self._answer(self._command_rx, msg.answers_command_seq, receive_time,
                     paths.LATENCY_SETPOINT_MS)
        self._log_peak(paths.LATENCY_SETPOINT_MS)
        self._logged[msg.type] += 1

    def log_constraint(self, msg: ConstraintEstimate, receive_time: float, key: str = "") -> None:
        """Screw axis arrow, predicted path polyline (eq. 16) and the fit's quality.

        An estimate whose line is not a valid ConstraintLine (e.g. a zero direction) is
        reported on constraint/info and counted; the previous constraint stays in use.
        """
        try:
            line = constraint_line(msg)
        except ValueError as exc:
            self._invalid_constraints += 1
            self._at(msg.stamp, receive_time)
            self.stream.log(paths.CONSTRAINT_INFO, rr.TextLog(
                f"constraint #{msg.seq} ({msg.kind}) not drawable: {exc}",
                level=rr.TextLogLevel.WARN))
            return
        self._deviation = _Deviation(line, self.config.deviation_half_width)
        positions = line.pose_at(path_alphas(line, self.config))[:, :3, 3]
        origin = msg.point if msg.point is not None else msg.t0.position
        label: str = msg.kind
        if msg.radius is not None:
            label += f" r={100 * msg.radius:.1f} cm"
        if msg.pitch is not None:
            label += f" h={1000 * msg.pitch:.1f} mm/rad"
        self._at(msg.stamp, receive_time)
        self._drawing = (
            rr.Arrows3D(origins=[origin], vectors=[self.config.axis_length_m * np.array(msg.axis)],
                        labels=[label]),
            rr.LineStrips3D([positions]))
        self._draw_constraint(msg.stamp)
        self.stream.log(paths.CONSTRAINT_INFO, rr.TextLog(
            f"constraint #{msg.seq}: {label}, MED {msg.med:.4g}, N={msg.samples_used}, "
            f"sigma2/sigma1 {msg.singular_value_ratio:.3g}, axis +/- "
            f"{msg.uncertainty.axis_deg:.2f} deg", level=rr.TextLogLevel.INFO))
        self.stream.log(paths.IDENT_MED, rr.Scalars(msg.med))
        self.stream.log(paths.IDENT_SV_RATIO, rr.Scalars(msg.singular_value_ratio))
        self._log_estimate(msg)
        self._logged[msg.type] += 1

    def _draw_constraint(self, stamp: float) -> None:
        """The constraint in force (axis, path) at the current time (`_at` was called)."""
        assert self._drawing is not None
        axis, path = self._drawing
        self.stream.log(paths.CONSTRAINT_AXIS, axis)
        self.stream.log(paths.CONSTRAINT_PATH, path)
        self._drawn_at = stamp

    def _log_estimate(self, msg: ConstraintEstimate) -> None:
        """The estimate and its 95 % intervals as points over time (one per estimate)."""
        u = msg.uncertainty
        s = self.stream
        s.log(paths.IDENT_AXIS, rr.Scalars(list(msg.axis)))
        s.log(paths.IDENT_AXIS_95_DEG, rr.Scalars(u.axis_deg))
        s.log(paths.IDENT_SAMPLES, rr.Scalars(float(msg.samples_used)))
        self._log_with_interval(paths.IDENT_RADIUS_CM, paths.IDENT_RADIUS_95_CM, 100.0,
                                msg.radius, u.radius_m)
        self._log_with_interval(paths.IDENT_PITCH, paths.IDENT_PITCH_95, 1000.0,
                                msg.pitch, u.pitch_m_per_rad)

    def _log_with_interval(self, path: str, interval_path: str, scale: float,
                           value: float | None, half_width: float | None) -> None:
        """`value` * `scale` at `path`, and value -+ half_width (scaled) at `interval_path`
        when both are known (None: not logged)."""
        if value is None:
            return
        v = scale * value
        self.stream.log(path, rr.Scalars(v))
        if half_width is not None:
            self.stream.log(interval_path, rr.Scalars([v - scale * half_width,
                                                       v + scale * half_width]))

    def log_mode(self, msg: ControllerMode, receive_time: float, key: str = "") -> None:
        """The control law in force (N1..N4, C1..C4, hold) and whether it is enabled."""
        self._at(msg.stamp, receive_time)
        state = "enabled" if msg.enabled else "disabled"
        self.stream.log(paths.MODE, rr.TextLog(
            f"mode {msg.mode} {state} (requested by {msg.requested_by})",
            level=rr.TextLogLevel.INFO if msg.enabled else rr.TextLogLevel.WARN))
        self._logged[msg.type] += 1

    def log_safety_event(self, msg: SafetyEvent, receive_time: float, key: str = "") -> None:
        """A safety event as a text log line; the level follows its kind."""
        self._at(msg.stamp, receive_time)
        values = ", ".join(f"{k}={v:.4g}" for k, v in sorted(msg.values.items()))
        text = f"{msg.kind} from {msg.source}: {msg.detail}" + (f" [{values}]" if values else "")
        self.stream.log(paths.SAFETY, rr.TextLog(text, level=_SAFETY_LEVEL[msg.kind]))
        self._logged[msg.type] += 1

    def log_ground_truth(self, msg: SimGroundTruth, receive_time: float, key: str = "") -> None:
        """Simulator ground truth (decimated): TCP position, fixture joints, realised pitch."""
        if not self._keep(key or msg.type):
            return
        self._at(msg.stamp, receive_time)
        self.stream.log(paths.SIM_TCP, rr.Points3D([_position(msg.tcp_pose)]))
        for name, value in sorted(msg.fixture_q.items()):
            self.stream.log(self._counter_path(paths.SIM_FIXTURE, name), rr.Scalars(value))
        if msg.realised_pitch is not None:
            self.stream.log(paths.SIM_PITCH, rr.Scalars(msg.realised_pitch))
        self._logged[msg.type] += 1

    def log_node_stats(self, msg: NodeStats, receive_time: float, key: str = "") -> None:
        """Each counter of a node as a scalar at stats/<service>/<counter>.

        Nodes stamp NodeStats with their own wall clock (screwrail.runtime.node), not sim
        time, so on sim_time they are placed at the latest stamp of the other streams.
        Rows are buffered and sent every `TelemetryConfig.counter_batch_s` of receive time.
        """
        prefix = f"{paths.STATS}/{rr.escape_entity_path_part(msg.service)}"
        self._add_counters(prefix, msg.counters, receive_time)
        self._logged[msg.type] += 1

    # ---- helpers -----------------------------------------------------------------------

    def _at(self, stamp: float, receive_time: float) -> None:
        """Set both timelines (per thread in Rerun, so set before every log)."""
        if self._t_first is None:
            self._t_first = receive_time
        self.stream.set_time(paths.SIM_TIME, duration=stamp)
        self.stream.set_time(paths.RECEIVE_TIME, duration=receive_time - self._t_first)

    def _add_counters(self, prefix: str, counters: Mapping[str, int], receive_time: float
                      ) -> None:
        if self._t_first is None:
            self._t_first = receive_time
        rel = receive_time - self._t_first
        for name, value in sorted(counters.items()):
            self._counter_rows.add(self._counter_path(prefix, name), self._last_stamp, rel,
                                   float(value))
        since = self._counter_rows.since
        if since is not None and rel - since >= self.config.counter_batch_s:
            self.flush_counters()

    def _keep(self, stream_key: str) -> bool:
        """True for the 1st, (N+1)th, ... message of a decimated stream."""
        n = self._seen[stream_key]
        self._seen[stream_key] = n + 1
        return n % self.config.decimation == 0

    def _peak(self, path: str) -> _Peak:
        peak = self._peaks.get(path)
        if peak is None:
            peak = self._peaks[path] = _Peak()
        return peak

    def _log_peak(self, path: str) -> None:
        value = self._peak(path).take()
        if value is not None:
            self.stream.log(path, rr.Scalars(value))

    def _answer(self, clock: _AnswerClock, seq: int, receive_time: float, path: str) -> None:
        age = clock.age(seq, receive_time)
        if age is None:
            self._unmatched += 1
        else:
            self._peak(path).add(1e3 * age)

    @staticmethod
    def _counter_path(prefix: str, name: str) -> str:
        return f"{prefix}/{rr.escape_entity_path_part(name)}"
