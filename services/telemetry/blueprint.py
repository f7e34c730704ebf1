"""The default viewer layout: the 3-D scene beside time-series panels and the event log."""

from __future__ import annotations

import rerun.blueprint as rrb

from services.telemetry import paths
from services.telemetry.config import DEFAULT_CONFIG, TelemetryConfig

SCENE_TARGET = (0.45, 0.0, 0.3)
"""[m] Where the 3-D view looks at first: the task region in front of the arm (base frame)."""
SCENE_EYE = (1.7, -1.3, 1.1)
"""[m] Where the 3-D view's camera starts: the whole arm and its task in view."""


def _plus(*entity_paths: str) -> list[str]:
    return [f"+ /{p}" for p in entity_paths]


def default_blueprint(config: TelemetryConfig = DEFAULT_CONFIG) -> rrb.Blueprint:
    """3-D view (trails over the last `config.trail_s` of sim_time) + time series + logs.

    Right column, top to bottom: the deviation from the identified path; the contact force
    against the haptic-warning and protective-stop thresholds; the identifier's estimate
    (radius, pitch) with its 95 % intervals and the axis bound over time; tabs for the
    moment against its thresholds, the fit's quality, latencies, joints, torques, operator
    buttons and counters.
    """
    trail = rrb.VisibleTimeRange(
        paths.SIM_TIME,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-config.trail_s),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    scene = rrb.Spatial3DView(
        name="scene (base frame)",
        origin="/",
        contents=_plus(
            f"{paths.ARM}/**", paths.TCP_ACTUAL, paths.TCP_FRAME, paths.OPERATOR_COMMAND,
            paths.SETPOINT, paths.CONSTRAINT_AXIS, paths.CONSTRAINT_PATH, paths.SIM_TCP,
        ),
        time_ranges=[trail],
        eye_controls=rrb.EyeControls3D(position=SCENE_EYE, look_target=SCENE_TARGET,
                                       eye_up=(0.0, 0.0, 1.0)),
    )
    force = rrb.TimeSeriesView(
        name="contact force |f| [N] vs haptic and stop thresholds", origin="/",
        contents=_plus(paths.WRENCH_FORCE, paths.FORCE_HAPTIC, paths.FORCE_STOP))
    moment = rrb.TimeSeriesView(
        name="contact moment |n| [Nm] vs haptic and stop thresholds", origin="/",
        contents=_plus(paths.WRENCH_TORQUE, paths.MOMENT_HAPTIC, paths.MOMENT_STOP))
    estimate = rrb.Horizontal(
        rrb.TimeSeriesView(name="identified radius [cm] and 95 % interval", origin="/",
                           contents=_plus(paths.IDENT_RADIUS_CM, paths.IDENT_RADIUS_95_CM)),
        rrb.TimeSeriesView(name="identified pitch [mm/rad] and 95 % interval", origin="/",
                           contents=_plus(paths.IDENT_PITCH, paths.IDENT_PITCH_95)),
        rrb.TimeSeriesView(name="axis 95 % bound [deg]", origin="/",
                           contents=_plus(paths.IDENT_AXIS_95_DEG)),
        name="identifier: estimate and uncertainty",
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="deviation from the constraint [mm]", origin="/",
                           contents=_plus(paths.DEVIATION_MM, paths.DEVIATION_REFERENCE_MM)),
        force,
        estimate,
        rrb.Tabs(
            moment,
            rrb.TimeSeriesView(name="identification fit", origin="/",
                               contents=_plus(paths.IDENT_AXIS, paths.IDENT_MED,
                                              paths.IDENT_SV_RATIO, paths.IDENT_SAMPLES)),
            rrb.TimeSeriesView(name="latency [ms]", origin="/metrics/latency"),
            rrb.TimeSeriesView(name="joints q", origin=f"/{paths.JOINT_Q}"),
            rrb.TimeSeriesView(name="tau command", origin=f"/{paths.JOINT_TAU_COMMAND}"),
            rrb.TimeSeriesView(name="operator", origin="/operator"),
            rrb.TimeSeriesView(name="node counters", origin=f"/{paths.STATS}"),
            rrb.TimeSeriesView(name="telemetry counters", origin=f"/{paths.TELEMETRY}"),
        ),
        row_shares=[1, 1, 1, 1],
    )
    events = rrb.TextLogView(
        name="events",
        origin="/",
        contents=_plus(paths.SAFETY, paths.MODE, paths.CONSTRAINT_INFO, paths.ROBOT_STATUS,
                       paths.OPERATOR_HAPTIC),
    )
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(scene, events, row_shares=[3, 1]), plots,
                       column_shares=[3, 2]),
        rrb.TimePanel(timeline=paths.SIM_TIME),
        collapse_panels=True,
    )
