"""Telemetry settings: decimation and how the constraint is drawn."""

from __future__ import annotations

from dataclasses import dataclass

from services.controller.safety import HAPTIC_FORCE_N, HAPTIC_MOMENT_NM
from services.simulator.safety import ProtectiveLimits

_STOP = ProtectiveLimits()


@dataclass(frozen=True)
class TelemetryConfig:
    """Knobs of `Telemetry` (one obvious place; docs/telemetry.md).

    decimation: log every Nth message of each 1 kHz stream (joint state, TCP state, wrench,
        torque command, sim ground truth); 10 turns 1 kHz into 100 Hz. Wrench norms and
        answer latencies are the peak over the skipped messages, so no spike is lost.
    trail_s: how much TCP / command history the default 3-D view shows [s of sim_time].
    path_samples: points of the predicted constraint path polyline.
    path_margin: the path is drawn over the demonstrated span (0 .. 2 alpha(lambda_bar)),
        widened by this fraction of the span on each side.
    min_path_span: smallest drawn span of the path parameter alpha (rho-scaled units).
    axis_length_m: length of the screw-axis arrow [m].
    constraint_period_s: the constraint in force (axis and path) is drawn again with a
        logged TCP sample at least this often [s of sim_time]: the 3-D view shows what was
        logged in its last `trail_s`, so a constraint drawn once would leave the scene
        `trail_s` after its estimate while still in force. Must be below `trail_s`.
    deviation_half_width: bracket of the closest-point search around the last alpha
        (services.metrics.track_closest_alphas re-centres it when the minimum hits an edge).
    answer_window: how many recent seq -> receive time entries are kept for latencies.
    flush_tick_s: Rerun batches rows into one chunk per entity for at most this long [s]
        of wall time before writing (live viewers lag by up to this much).
    flush_rows: ... or until an entity has this many rows pending: 100 is 1 s of a logged
        100 Hz stream at full rate. Each chunk costs ~0.7 kB of framing in a file and work
        of its own in a viewer. Flushed by a 1 s tick only, a lock-step stack at 0.08x real
        time wrote chunks of 7 rows, and the web viewer under software rendering replayed
        its stream 3-4 times slower than with chunks by rows (docs/telemetry.md). By rows,
        a chunk holds ~1 s of simulated time at any pace (at full rate, as a 1 s tick).
    counter_batch_s: NodeStats and telemetry's own counters are buffered and written as one
        chunk per counter every this many seconds of receive time [s] (and at close).
    event_dedupe: how many recent safety-event keys (key, source, seq, stamp) are kept to
        drop the copies a publisher's outbox re-publishes after a router outage.
    haptic_force_N, haptic_moment_Nm: the controller's haptic-warning thresholds on |f| and
        |n| (services.controller.safety), drawn beside the measured wrench.
    stop_force_N, stop_moment_Nm: the protective-stop limits on |f| and |n| (the simulator's
        services.simulator.safety.ProtectiveLimits; a driver with other limits: pass its).
    threshold_period_s: the thresholds are logged with a wrench sample at most once per
        this much sim_time [s] (a constant needs a few points to draw a line, not 100 Hz).
    """

    decimation: int = 10
    trail_s: float = 10.0
    path_samples: int = 200
    path_margin: float = 0.25
    min_path_span: float = 1.0
    axis_length_m: float = 0.2
    constraint_period_s: float = 1.0
    deviation_half_width: float = 1.0
    answer_window: int = 4096
    flush_tick_s: float = 5.0
    flush_rows: int = 100
    counter_batch_s: float = 10.0
    event_dedupe: int = 1024
    haptic_force_N: float = HAPTIC_FORCE_N
    haptic_moment_Nm: float = HAPTIC_MOMENT_NM
    stop_force_N: float = _STOP.force
    stop_moment_Nm: float = _STOP.torque
    threshold_period_s: float = 0.1

    def __post_init__(self) -> None:
        if self.decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {self.decimation}")
        if self.path_samples < 2:
            raise ValueError(f"path_samples must be >= 2, got {self.path_samples}")
        if self.answer_window < 1:
            raise ValueError(f"answer_window must be >= 1, got {self.answer_window}")
        if self.event_dedupe < 1:
            raise ValueError(f"event_dedupe must be >= 1, got {self.event_dedupe}")
        if self.flush_rows < 1:
            raise ValueError(f"flush_rows must be >= 1, got {self.flush_rows}")
        for name in ("trail_s", "min_path_span", "axis_length_m", "deviation_half_width",
                     "flush_tick_s", "counter_batch_s", "haptic_force_N", "haptic_moment_Nm",
                     "stop_force_N", "stop_moment_Nm", "threshold_period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 < self.constraint_period_s < self.trail_s:
            raise ValueError(f"constraint_period_s must be in (0, trail_s = {self.trail_s}), "
                             f"got {self.constraint_period_s}")
        if self.path_margin < 0:
            raise ValueError(f"path_margin must be >= 0, got {self.path_margin}")


DEFAULT_CONFIG = TelemetryConfig()
"""The defaults (decimation 10 -> 100 Hz)."""
