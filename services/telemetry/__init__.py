"""telemetry: every topic of the key table, logged to a Rerun recording and/or a live viewer.

    from services.telemetry import Telemetry, open_recording
    with Telemetry(open_recording(record="out/run.rrd")) as tm:
        tm.handle(key, msg, receive_time)      # any schemas message, e.g. from an experiment

The core (`core.Telemetry`) never reads a clock: time comes from the message stamps (the
``sim_time`` timeline) and from the caller (``receive_time``). `node.TelemetryNode` feeds
it from the bus. Entity paths and timelines are listed in `paths`; docs/telemetry.md.
"""

from services.telemetry.blueprint import default_blueprint
from services.telemetry.config import TelemetryConfig
from services.telemetry.core import Telemetry, TelemetryCounts
from services.telemetry.sinks import open_recording

__all__ = ["Telemetry", "TelemetryConfig", "TelemetryCounts", "default_blueprint", "open_recording"]
