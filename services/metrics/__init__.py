"""metrics: the experiment metrics, defined once (docs/architecture.md, "Metrics").

Used by experiments, telemetry and tests alike:
- deviation of the TCP position from a constraint path [mm] (ground truth and identified);
- contact force / moment norms [N, Nm] of the F/T wrench;
- counts of protective stops and other safety events.
"""

from services.metrics.contact import (
    PROTECTIVE_STOP,
    EventCounts,
    HasKind,
    WrenchStats,
    count_events,
    count_protective_stops,
    count_status_onsets,
    wrench_stats,
)
from services.metrics.path import (
    Deviation,
    DeviationReport,
    constraint_line_from_screw,
    deviation_report,
    path_deviation,
    track_closest_alphas,
)

__all__ = [
    "PROTECTIVE_STOP",
    "Deviation",
    "DeviationReport",
    "EventCounts",
    "HasKind",
    "WrenchStats",
    "constraint_line_from_screw",
    "count_events",
    "count_protective_stops",
    "count_status_onsets",
    "deviation_report",
    "path_deviation",
    "track_closest_alphas",
    "wrench_stats",
]
