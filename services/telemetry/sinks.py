"""Where a recording goes: an .rrd file, a spawned viewer, a running viewer, or several."""

from __future__ import annotations

import logging
import uuid
from datetime import timedelta
from pathlib import Path

import rerun as rr

from services.telemetry.blueprint import default_blueprint
from services.telemetry.config import DEFAULT_CONFIG, TelemetryConfig

log = logging.getLogger(__name__)

APPLICATION_ID = "screwrail"


def open_recording(
    *,
    record: str | Path | None = None,
    spawn: bool = False,
    connect: str | None = None,
    recording_id: str | None = None,
    application_id: str = APPLICATION_ID,
    config: TelemetryConfig = DEFAULT_CONFIG,
) -> rr.RecordingStream:
    """A RecordingStream writing to `record` (.rrd) and/or a viewer, with the default blueprint.

    spawn: start a local viewer process and stream to it (needs the `rerun` binary and a
        display; never used on CI). connect: stream to a running viewer at this gRPC URL
        (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
    At least one output is required. Call `Telemetry.close()` (or stream.flush() +
    stream.disconnect()) at the end so the file is complete.
    """
    if record is None and not spawn and connect is None:
        raise ValueError("open_recording needs an output: record=FILE.rrd, spawn or connect")
    batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=config.flush_tick_s),
                                    flush_num_rows=config.flush_rows)
    stream = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()),
                                batcher_config=batcher)
    blueprint = default_blueprint(config)
    sinks: list[rr.FileSink | rr.GrpcSink] = []
    if record is not None:
        path = Path(record)
        path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(path)))
        log.info("recording to %s", path)
    if spawn:
        stream.spawn(connect=False)
    if spawn or connect is not None:
        sinks.append(rr.GrpcSink(connect))  # None: Rerun's default local viewer URL
        log.info("streaming to the viewer at %s", connect or "the default local URL")
    stream.set_sinks(*sinks, default_blueprint=blueprint)
    return stream
