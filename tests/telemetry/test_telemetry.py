"""Telemetry: feed the core a schema-valid synthetic door session, open the .rrd, check it.

Recordings are read back with Rerun 0.41's chunk API (rr.chunk.RrdReader); the older
rr.dataframe module is gone in 0.41 and ChunkStore.reader() needs datafusion, not installed.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.chunk as rrc

import se3
from schemas import (
    KEYS,
    ConstraintEstimate,
    JointState,
    Message,
    NodeStats,
    Pose,
    Uncertainty,
    key_for,
    type_name,
)
from schemas.constraint import ConstraintKind
from screwrail.bus import InMemoryBus, ZenohBus, open_router
from screwrail.runtime.config import NodeConfig
from services.metrics import constraint_line_from_screw
from services.telemetry import Telemetry, TelemetryConfig, open_recording, paths
from services.telemetry import node as node_module
from services.telemetry.cli import register
from services.telemetry.core import path_alphas
from services.telemetry.node import SERVICE, TelemetryNode
from services.telemetry.synthetic import DoorSession, door_line, door_messages

SESSION = DoorSession(duration_s=1.0)
F32 = 1e-6  # [m] Rerun stores positions as float32: ~3e-8 m resolution at 0.5 m


class Column:
    """One entity's temporal rows: sim_time [s] and one component's values."""

    def __init__(self, times: list[float], values: list[Any]) -> None:
        self.times = np.array(times)
        self.values = values


def read(path: Path) -> tuple[rrc.LazyStore, list[rrc.Chunk]]:
    reader = rrc.RrdReader(path)
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1, "the default blueprint is stored with the file"
    return reader.store(), reader.stream().to_chunks()


def column(chunks: list[rrc.Chunk], entity: str, component: str) -> Column:
    """Temporal rows of `entity` that carry `component`, ordered by sim_time."""
    rows: list[tuple[float, Any]] = []
    for chunk in chunks:
        if chunk.entity_path != f"/{entity}" or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        times = batch.column(paths.SIM_TIME).cast("int64").to_pylist()
        values = batch.column(component).to_pylist()
        rows += [(t * 1e-9, v) for t, v in zip(times, values, strict=True) if v is not None]
    rows.sort(key=lambda r: r[0])
    return Column([t for t, _ in rows], [v for _, v in rows])


def scalars(chunks: list[rrc.Chunk], entity: str) -> Column:
    col = column(chunks, entity, "Scalars:scalars")
    return Column(list(col.times), [v[0] if len(v) == 1 else v for v in col.values])


def record(tmp_path: Path, session: DoorSession, config: TelemetryConfig,
           name: str = "run.rrd") -> tuple[Path, Telemetry, list[tuple[str, Message, float]]]:
    path = tmp_path / name
    messages = list(door_messages(session))
    with Telemetry(open_recording(record=path, config=config), config) as telemetry:
        for key, msg, receive_time in messages:
            telemetry.handle(key, msg, receive_time)
    return path, telemetry, messages


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]:
    return record(tmp_path_factory.mktemp("telemetry"), SESSION, TelemetryConfig())


def test_recording_has_every_stream_and_timeline(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, telemetry, messages = recording
    store, _ = read(path)
    schema = store.schema()
    timelines = {c.name for c in schema.index_columns()}
    assert {paths.SIM_TIME, paths.RECEIVE_TIME, "log_time"} <= timelines
    expected = {
        paths.TCP_ACTUAL, paths.TCP_FRAME, paths.OPERATOR_COMMAND, paths.SETPOINT,
        paths.CONSTRAINT_AXIS, paths.CONSTRAINT_PATH, paths.CONSTRAINT_INFO,
        paths.WRENCH_FORCE, paths.WRENCH_TORQUE, paths.DEVIATION_MM, paths.MODE, paths.SAFETY,
        paths.JOINT_Q, paths.JOINT_TAU_COMMAND, paths.LATENCY_TORQUE_MS,
        paths.LATENCY_SETPOINT_MS, paths.SIM_TCP, f"{paths.STATS}/controller/late_commands",
        f"{paths.SIM_FIXTURE}/door_hinge",
    }
    assert {f"/{p}" for p in expected} <= set(schema.entity_paths())
    reader = rrc.RrdReader(path)
    layout = reader.store(store=reader.blueprints()[0]).schema().entity_paths()
    views = [p for p in layout if p.startswith("/view/") and p.count("/") == 2]
    # 3-D, text log, deviation, force, 3 estimate plots, 8 tabs (blueprint.default_blueprint)
    assert len(views) == 15
    assert sum(p.endswith("/VisibleTimeRanges") for p in layout) == 1  # the 3-D trail window
    handled = telemetry.counts().handled
    assert sum(handled.values()) == len(messages)
    assert set(handled) == {type_name(spec.message) for spec in KEYS}  # every key's type
    assert paths.OPERATOR_HAPTIC in {p.lstrip("/") for p in schema.entity_paths()}


def test_time_range_and_decimation(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, telemetry, messages = recording
    _, chunks = read(path)
    tcp = column(chunks, paths.TCP_ACTUAL, "Points3D:positions")
    n = SESSION.steps
    d = TelemetryConfig().decimation
    stamps = [m.stamp for _, m, _ in messages if m.type == "tcp_state"]
    assert len(stamps) == n
    assert tcp.times.tolist() == pytest.approx(stamps[::d], abs=1e-9)  # 1st, (d+1)th, ...
    assert tcp.times[0] == 0.0
    assert tcp.times[-1] == pytest.approx(stamps[(n - 1) // d * d], abs=1e-9)
    assert telemetry.counts().logged["tcp_state"] == math.ceil(n / d)
    # 50 Hz streams are not decimated
    commands = column(chunks, paths.OPERATOR_COMMAND, "Points3D:positions")
    assert len(commands.times) == sum(1 for _, m, _ in messages if m.type == "operator_command")


def test_decimation_setting_changes_the_row_count(tmp_path: Path) -> None:
    session = replace(SESSION, duration_s=0.2)
    for decimation in (1, 7):
        path, _, _ = record(tmp_path, session, TelemetryConfig(decimation=decimation),
                            f"d{decimation}.rrd")
        _, chunks = read(path)
        q = scalars(chunks, paths.JOINT_Q)
        assert len(q.times) == math.ceil(session.steps / decimation)
        assert all(len(v) == 6 for v in q.values)


def test_wrench_peak_survives_decimation(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, _, _ = recording
    _, chunks = read(path)
    force = scalars(chunks, paths.WRENCH_FORCE)
    d = TelemetryConfig().decimation
    assert SESSION.spike_step % d != 0, "the spike must fall on a skipped sample"
    # the window ending at the next logged sample reports the spike
    next_logged = (SESSION.spike_step // d + 1) * d / SESSION.rate_hz
    k = int(np.argmax(force.values))
    assert force.values[k] == pytest.approx(SESSION.spike_force_N)
    assert force.times[k] == pytest.approx(next_logged)
    others = [v for i, v in enumerate(force.values) if i != k]
    assert max(others) < 3.5  # 2 + sin(t) elsewhere


def test_deviation_reads_the_radial_offset(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, _, _ = recording
    _, chunks = read(path)
    dev = scalars(chunks, paths.DEVIATION_MM)
    assert len(dev.times) > 10
    assert dev.times[0] >= SESSION.constraint_at_s  # only once a constraint is known
    assert np.allclose(dev.values, 1e3 * SESSION.offset_m, atol=1e-3)


def test_constraint_axis_and_predicted_path(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, _, _ = recording
    _, chunks = read(path)
    strips = column(chunks, paths.CONSTRAINT_PATH, "LineStrips3D:strips")
    assert strips.times.tolist() == pytest.approx([SESSION.constraint_at_s])
    points = np.array(strips.values[0][0])
    config = TelemetryConfig()
    assert points.shape == (config.path_samples, 3)
    hinge = np.array(SESSION.hinge)
    radial = np.linalg.norm(points[:, :2] - hinge[:2], axis=1)
    assert np.allclose(radial, SESSION.radius_m, atol=F32)  # a circle about the hinge
    line = door_line(SESSION)
    assert np.allclose(points[:, 2], line.T0[2, 3], atol=F32)
    # the drawn span covers the demonstrated opening (0 .. opening_rad), with margin
    alphas = path_alphas(line, config)
    demonstrated = 2 * float(line.alpha_of(line.lambda_bar))
    assert alphas[0] < 0 < demonstrated < alphas[-1]
    arrow = column(chunks, paths.CONSTRAINT_AXIS, "Arrows3D:vectors")
    assert np.allclose(arrow.values[0], [[0, 0, config.axis_length_m]])


def test_the_constraint_in_force_stays_in_the_scenes_trailing_window(tmp_path: Path) -> None:
    """Drawn again every `constraint_period_s` of sim_time (with a logged TCP sample): the 3-D
    view shows the last `trail_s`, so one drawing would leave it while still in force."""
    session = replace(SESSION, duration_s=3.2)
    path = tmp_path / "again.rrd"
    config = TelemetryConfig(constraint_period_s=1.0)
    with Telemetry(open_recording(record=path, config=config), config) as telemetry:
        for key, msg, receive_time in door_messages(session):
            telemetry.handle(key, msg, receive_time)
    _, chunks = read(path)
    strips = column(chunks, paths.CONSTRAINT_PATH, "LineStrips3D:strips")
    assert strips.times.tolist() == pytest.approx([0.5, 1.5, 2.5], abs=0.011)
    assert all(np.array_equal(v, strips.values[0]) for v in strips.values)
    arrows = column(chunks, paths.CONSTRAINT_AXIS, "Arrows3D:vectors")
    assert arrows.times.tolist() == strips.times.tolist()
    with pytest.raises(ValueError, match="constraint_period_s"):
        TelemetryConfig(constraint_period_s=TelemetryConfig().trail_s)


def test_latencies_events_and_mode(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, telemetry, _ = recording
    _, chunks = read(path)
    torque = scalars(chunks, paths.LATENCY_TORQUE_MS)
    assert np.allclose(torque.values, 1e3 * SESSION.torque_delay_s)
    setpoint = scalars(chunks, paths.LATENCY_SETPOINT_MS)
    assert np.allclose(setpoint.values, 1e3 * SESSION.setpoint_delay_s)
    assert telemetry.counts().unmatched_answers == 0
    safety = column(chunks, paths.SAFETY, "TextLog:text")
    assert len(safety.values) == 1 and "haptic_warning from controller" in str(safety.values[0])
    mode = column(chunks, paths.MODE, "TextLog:text")
    assert mode.values == [["mode C4 enabled (requested by supervisor)"]]


def test_node_over_a_bus_counts_rejections(tmp_path: Path) -> None:
    """The node on the in-process bus (the real screwrail.bus code path, no Zenoh)."""
    session = replace(SESSION, duration_s=0.1)
    path = tmp_path / "node.rrd"
    ticks = iter(range(10**6))
    bus = InMemoryBus()
    core = Telemetry(open_recording(record=path))
    node = TelemetryNode(NodeConfig(SERVICE, robot=session.robot), bus, core,
                         clock=lambda: 1e-3 * next(ticks))
    sent = list(door_messages(session))
    for key, msg, _ in sent:
        bus.publish(key, msg)
    joint_key = key_for(JointState, session.robot)
    bus.publish_raw(joint_key, b"not json")
    bus.publish_raw(joint_key, b'{"type": "wrench"}')
    node.publish_stats()
    node.shutdown()  # final NodeStats, as serve() does
    node.close_recording()
    bus.close()
    counts = core.counts()
    # every valid message plus the node's own NodeStats came back through the bus
    assert sum(counts.handled.values()) == len(sent) + 2
    assert counts.handled["node_stats"] == 2 + sum(1 for _, m, _ in sent if m.type == "node_stats")
    _, chunks = read(path)
    invalid = scalars(chunks, f"{paths.TELEMETRY}/bus.rejected.invalid_json")
    assert invalid.values == [1.0, 1.0]  # logged by both publish_stats calls
    wrong = scalars(chunks, f"{paths.STATS}/telemetry/bus.rejected.wrong_type")
    assert wrong.values == [1.0, 1.0]  # the node's own NodeStats, back through the bus
    own = scalars(chunks, f"{paths.STATS}/telemetry/messages")
    assert own.values[0] >= len(sent)
    # NodeStats carry the node's wall clock; on sim_time they sit at the last sim stamp
    last_stamp = max(m.stamp for _, m, _ in sent)
    assert own.times.tolist() == [last_stamp, last_stamp]
    tcp = column(chunks, paths.TCP_ACTUAL, "Points3D:positions")
    assert len(tcp.times) == math.ceil(session.steps / TelemetryConfig().decimation)


def test_outputs_and_config_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs an output"):
        open_recording()
    with pytest.raises(ValueError, match="decimation"):
        TelemetryConfig(decimation=0)
    telemetry = Telemetry(open_recording(record=tmp_path / "x.rrd"))
    with pytest.raises(TypeError, match="known: "):
        telemetry.handle("screwrail/indy7/state/joint", Message(seq=0, stamp=0.0, type="x"), 0.0)
    telemetry.close()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _without_mode(core: Telemetry) -> int:
    return sum(n for t, n in core.counts().handled.items() if t != "controller_mode")


def test_node_over_real_zenoh(tmp_path: Path) -> None:
    """Router, telemetry node and a publisher as Zenoh sessions on loopback."""
    session = replace(SESSION, duration_s=0.05)
    sent = list(door_messages(session))
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    path = tmp_path / "zenoh.rrd"
    router = open_router([endpoint])
    try:
        with ZenohBus.connect(endpoint) as sub_bus, ZenohBus.connect(endpoint) as pub_bus:
            core = Telemetry(open_recording(record=path))
            node = TelemetryNode(NodeConfig(SERVICE, robot=session.robot), sub_bus, core)
            mode_key, mode_msg, _ = sent[0]
            deadline = time.monotonic() + 10  # bounded wait for the subscription to propagate
            while not core.counts().handled and time.monotonic() < deadline:
                pub_bus.publish(mode_key, mode_msg)
                time.sleep(0.05)
            assert core.counts().handled, "nothing reached telemetry through the router in 10 s"
            # the probe above may still have mode messages in flight: count the others
            expected = sum(1 for _, m, _ in sent if m.type != "controller_mode")
            for key, msg, _ in sent[1:]:
                pub_bus.publish(key, msg)
            pub_bus.publish_raw(key_for(JointState, session.robot), b"\xff")
            deadline = time.monotonic() + 20
            while (_without_mode(core) < expected
                   or not sub_bus.stats.get("rejected.invalid_json")) and (
                    time.monotonic() < deadline):
                time.sleep(0.05)
            got = _without_mode(core)
            node.publish_stats()
            node.close_recording()
    finally:
        router.close()
    assert got == expected  # lossless, nothing extra
    assert sub_bus.stats.get("rejected.invalid_json") == 1
    _, chunks = read(path)
    assert scalars(chunks, f"{paths.TELEMETRY}/bus.rejected.invalid_json").values == [1.0]
    tcp = column(chunks, paths.TCP_ACTUAL, "Points3D:positions")
    assert len(tcp.times) == math.ceil(session.steps / TelemetryConfig().decimation)


def test_rerun_cli_verifies_the_recording(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    path, _, _ = recording
    rerun_cli = Path(sys.executable).parent / "rerun"
    done = subprocess.run([str(rerun_cli), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "verified without error" in done.stdout + done.stderr


def test_cli_synthetic_writes_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "cli.rrd"
    args = parser.parse_args(["telemetry", "synthetic", "--duration", "0.1", "--decimation",
                              "5", "--record", str(out)])
    assert args.handler(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bytes"] == out.stat().st_size > 0
    _, chunks = read(out)
    assert len(column(chunks, paths.TCP_ACTUAL, "Points3D:positions").times) == 20


def test_run_refuses_without_an_output() -> None:
    parser = argparse.ArgumentParser()
    node_module.add_arguments(parser)
    args = parser.parse_args(["--robot", "r2", "--connect", "tcp/127.0.0.1:1"])
    args.record = None  # TELEMETRY_RECORD may be set in the environment
    assert node_module.run(args) == 2, "no output given: refused before touching the bus"


def _estimate(T0: np.ndarray, line: np.ndarray, lambda_bar: np.ndarray, kind: ConstraintKind,
              axis: np.ndarray, point: np.ndarray | None, pitch: float | None,
              radius: float | None) -> ConstraintEstimate:
    p, q = se3.pq_from_pose(T0)
    return ConstraintEstimate(
        seq=3, stamp=1.5, t0=Pose(position=tuple(p.tolist()), quaternion_xyzw=tuple(q.tolist())),
        line=tuple(line.tolist()), lambda_bar=tuple(lambda_bar.tolist()), rho=0.1, kind=kind,
        axis=tuple(axis.tolist()), point=None if point is None else tuple(point.tolist()),
        pitch=pitch, radius=radius,
        uncertainty=Uncertainty(axis_deg=0.5, radius_m=None, pitch_m_per_rad=None),
        med=0.01, samples_used=100, singular_value_ratio=0.02)


def _drawn_path(tmp_path: Path, msg: ConstraintEstimate) -> tuple[np.ndarray, Telemetry]:
    path = tmp_path / "c.rrd"
    with Telemetry(open_recording(record=path)) as telemetry:
        telemetry.handle(key_for(ConstraintEstimate, "indy7"), msg, 0.0)
    _, chunks = read(path)
    strips = column(chunks, paths.CONSTRAINT_PATH, "LineStrips3D:strips")
    return np.array(strips.values[0][0]) if strips.values else np.zeros((0, 3)), telemetry


T0_TILTED = se3.pose_from_pq([0.45, 0.1, 0.35], se3.matrix_to_quat(se3.so3_exp([0.3, -0.2, 0.5])))


def test_prismatic_path_is_a_segment_along_the_axis(tmp_path: Path) -> None:
    axis = np.array([0.6, 0.0, 0.8])
    truth = constraint_line_from_screw(T0_TILTED, axis, None, 0.0)
    line = se3.ConstraintLine(T0_TILTED, truth.line, 1.5 * truth.line)  # demonstrated alpha 3
    msg = _estimate(T0_TILTED, line.line, line.lambda_bar, "prismatic", axis, None, None, None)
    points, _ = _drawn_path(tmp_path, msg)
    offsets = points - T0_TILTED[:3, 3]
    assert np.allclose(np.cross(offsets, axis), 0.0, atol=F32)  # on the line through T0
    travel = offsets @ axis
    assert travel[0] < 0.0 < 2 * 1.5 * 0.1 < travel[-1]  # alpha 0..3 = 0..0.3 m, widened


def test_helical_path_rises_by_the_pitch(tmp_path: Path) -> None:
    axis, centre, h, r = np.array([0.0, 0.0, 1.0]), np.array([0.4, 0.0, 0.35]), 0.015, 0.105
    T0 = se3.pose_from_pq(centre + [r, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    truth = constraint_line_from_screw(T0, axis, centre, h)
    line = se3.ConstraintLine(T0, truth.line, 4.0 * truth.line)  # about a turn demonstrated
    msg = _estimate(T0, line.line, line.lambda_bar, "helical", axis, centre, h, r)
    points, _ = _drawn_path(tmp_path, msg)
    rel = points - centre
    assert np.allclose(np.hypot(rel[:, 0], rel[:, 1]), r, atol=F32)
    theta = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))  # 0 at T0; the first sample is > -pi
    assert np.allclose(rel[:, 2], h * theta, atol=F32)
    assert theta[-1] - theta[0] > 2 * math.pi  # more than a turn: no branch trouble


def test_undrawable_estimate_is_reported_not_raised(tmp_path: Path) -> None:
    zero = np.zeros(6)
    msg = _estimate(np.eye(4), zero, zero, "unknown", np.array([0.0, 0.0, 1.0]), None, None,
                    None)
    points, telemetry = _drawn_path(tmp_path, msg)
    assert points.shape == (0, 3)
    assert telemetry.counts().invalid_constraints == 1


def test_reference_deviation_and_status_changes(tmp_path: Path) -> None:
    session = replace(SESSION, duration_s=0.3)
    path = tmp_path / "ref.rrd"
    messages = list(door_messages(session))
    with Telemetry(open_recording(record=path), reference=door_line(session)) as telemetry:
        for key, msg, receive_time in messages:
            if isinstance(msg, JointState) and 100 <= msg.seq < 150:
                msg = msg.model_copy(update={"status": "safe_hold"})
            telemetry.handle(key, msg, receive_time)
    _, chunks = read(path)
    ref = scalars(chunks, paths.DEVIATION_REFERENCE_MM)
    # known from the start (no estimate needed), on every logged TCP sample
    assert len(ref.times) == math.ceil(session.steps / TelemetryConfig().decimation)
    assert np.allclose(ref.values, 1e3 * session.offset_m, atol=1e-3)
    status = column(chunks, paths.ROBOT_STATUS, "TextLog:text")
    assert [v[0] for v in status.values] == [
        "robot status: ok", "robot status: safe_hold", "robot status: ok"]
    assert status.times.tolist() == pytest.approx([0.0, 0.1, 0.15])


def test_node_counters_are_batched_into_few_chunks(tmp_path: Path) -> None:
    path = tmp_path / "stats.rrd"
    config = TelemetryConfig(counter_batch_s=2.5)
    key = key_for(NodeStats, "indy7", "controller")
    with Telemetry(open_recording(record=path, config=config), config) as telemetry:
        telemetry.handle(*next(iter(door_messages(SESSION)))[:2], 0.0)  # sim stamp 0
        for i in range(10):
            msg = NodeStats(seq=i, stamp=1e6 + i, service="controller",
                            counters={"late_commands": i, "bus.received": 100 * i})
            telemetry.handle(key, msg, float(i))
    _, chunks = read(path)
    late = [c for c in chunks if c.entity_path == f"/{paths.STATS}/controller/late_commands"]
    assert [c.num_rows for c in late] == [4, 4, 2]  # flushed at 3 s and 7 s, rest at close
    col = scalars(chunks, f"{paths.STATS}/controller/late_commands")
    assert col.values == [float(i) for i in range(10)]
    assert col.times.tolist() == [0.0] * 10  # wall-clock stamps kept off sim_time
    received = scalars(chunks, f"{paths.STATS}/controller/bus.received")
    assert received.values == [100.0 * i for i in range(10)]


def test_the_arm_is_drawn_where_the_robot_model_puts_it(recording: tuple[Path, Telemetry, list[
        tuple[str, Message, float]]]) -> None:
    """Every link's primitive is stored once (static) under robot/arm/<frame>; each logged
    joint state moves the frames to the poses of an independent FK evaluation (the robot
    model's `fk` per frame), to float32 resolution."""
    from robots import indy7

    path, _, messages = recording
    _, chunks = read(path)
    static = {c.entity_path for c in chunks if c.is_static}
    prims = indy7.visual_primitives()
    assert {f"/{paths.ARM}/{p.frame}/{p.name}" for p in prims} <= static
    states = [m for _, m, _ in messages if isinstance(m, JointState)]
    model = indy7.RobotModel()
    for frame in ("link0", "link3", "link6", "ft_sensor"):
        col = column(chunks, f"{paths.ARM}/{frame}", "Transform3D:translation")
        assert len(col.times) >= 2
        for t, translation in zip(col.times[:3], col.values[:3], strict=False):
            q = next(s.q for s in states if abs(s.stamp - t) < 1e-9)
            expected = model.fk(np.array(q), frame)[:3, 3]
            assert np.allclose(np.array(translation, dtype=float), expected, atol=F32), frame


def blueprint_views(path: Path) -> dict[str, list[str]]:
    """The stored blueprint's views: display name -> entity path filter lines."""
    reader = rrc.RrdReader(path)
    names: dict[str, list[str]] = {}
    queries: dict[str, list[str]] = {}
    into: dict[str, list[str]]
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        for component, into in (("ViewBlueprint:display_name", names),
                                ("ViewContents:query", queries)):
            if component in batch.schema.names:
                view = chunk.entity_path.removesuffix("/ViewContents")
                into[view] = batch.column(component).to_pylist()[-1]  # the latest row
    return {name[0]: [q.removeprefix("+ ") for q in queries.get(view, [])]
            for view, name in names.items()}


def test_force_is_drawn_against_the_configured_thresholds(recording: tuple[
        Path, Telemetry, list[tuple[str, Message, float]]]) -> None:
    """The thresholds are the controller's haptic warning and the simulator's protective
    stop, logged as rows beside the force from its first sample to its last (a line in the
    time-series view), at most every `threshold_period_s` of sim_time."""
    from services.controller.safety import HAPTIC_FORCE_N, HAPTIC_MOMENT_NM
    from services.simulator.safety import ProtectiveLimits

    path, _, _ = recording
    _, chunks = read(path)
    force = scalars(chunks, paths.WRENCH_FORCE)
    period = TelemetryConfig().threshold_period_s
    for entity, value in ((paths.FORCE_HAPTIC, HAPTIC_FORCE_N),
                          (paths.FORCE_STOP, ProtectiveLimits().force),
                          (paths.MOMENT_HAPTIC, HAPTIC_MOMENT_NM),
                          (paths.MOMENT_STOP, ProtectiveLimits().torque)):
        line = scalars(chunks, entity)
        assert line.values == [value] * len(line.values), entity
        assert line.times[0] == force.times[0]
        assert force.times[-1] - line.times[-1] < period
        gaps = np.diff(line.times)
        assert np.all(gaps >= period - 1e-9) and np.all(gaps < period + 0.011), gaps
        assert set(line.times) <= set(force.times)  # logged with a force sample
    views = blueprint_views(path)
    name = next(n for n in views if n.startswith("contact force"))
    assert sorted(views[name]) == sorted(f"/{p}" for p in (
        paths.WRENCH_FORCE, paths.FORCE_HAPTIC, paths.FORCE_STOP))
    legend = [c.to_record_batch().column("SeriesLines:names").to_pylist() for c in chunks
              if c.is_static and c.entity_path == f"/{paths.FORCE_STOP}"]
    assert legend == [[[f"protective stop {ProtectiveLimits().force:g} N"]]]


def test_thresholds_follow_the_config(tmp_path: Path) -> None:
    config = TelemetryConfig(stop_force_N=80.0, haptic_force_N=25.0, threshold_period_s=0.2)
    path, _, _ = record(tmp_path, DoorSession(duration_s=0.5), config)
    _, chunks = read(path)
    assert set(scalars(chunks, paths.FORCE_STOP).values) == {80.0}
    haptic = scalars(chunks, paths.FORCE_HAPTIC)
    assert set(haptic.values) == {25.0}
    assert len(haptic.times) == 3  # 0, 0.2, 0.4 s of a 0.5 s session


def test_the_identifiers_estimate_and_uncertainty_over_time(tmp_path: Path) -> None:
    """The real identifier's refits of a synthetic helical demonstration (its wire messages,
    as the identifier node publishes them) become points over sim_time: radius and pitch
    with their 95 % intervals, the axis and its 95 % bound, N, MED, sigma2/sigma1."""
    from services.identifier.identify import identify
    from services.identifier.stage import estimate_msg
    from services.identifier.synthetic import NoiseModel, make_truth, synthesize

    truth = make_truth("helical", (0.2, -0.3, 1.0), radius=0.12, pitch=0.01,
                       travel=np.deg2rad(90.0))
    demo = synthesize(truth, NoiseModel(excursion_fraction=0.0), np.random.default_rng(3))
    key = key_for(ConstraintEstimate, "indy7")
    estimates = [estimate_msg(identify(demo.poses[:k], demo.wrenches[:k]), seq,
                              float(demo.t[k - 1]))
                 for seq, k in enumerate((200, 400, 600))]
    path = tmp_path / "estimates.rrd"
    config = TelemetryConfig()
    with Telemetry(open_recording(record=path, config=config), config) as telemetry:
        for msg in estimates:
            telemetry.handle(key, msg, msg.stamp)
    assert telemetry.counts().logged["constraint_estimate"] == 3
    _, chunks = read(path)
    stamps = [e.stamp for e in estimates]
    assert all(e.radius is not None and e.pitch is not None for e in estimates)
    radius = scalars(chunks, paths.IDENT_RADIUS_CM)
    assert radius.times.tolist() == pytest.approx(stamps)
    assert radius.values == pytest.approx([100 * e.radius for e in estimates])  # type: ignore[operator]
    bounds = scalars(chunks, paths.IDENT_RADIUS_95_CM)
    for (lo, hi), e in zip(bounds.values, estimates, strict=True):
        assert e.uncertainty.radius_m is not None and e.radius is not None
        assert (lo, hi) == pytest.approx((100 * (e.radius - e.uncertainty.radius_m),
                                          100 * (e.radius + e.uncertainty.radius_m)))
    pitch = scalars(chunks, paths.IDENT_PITCH)
    assert pitch.values == pytest.approx([1000 * e.pitch for e in estimates])  # type: ignore[operator]
    pitch95 = scalars(chunks, paths.IDENT_PITCH_95)
    for (lo, hi), e in zip(pitch95.values, estimates, strict=True):
        assert e.uncertainty.pitch_m_per_rad is not None and e.pitch is not None
        assert hi - lo == pytest.approx(2000 * e.uncertainty.pitch_m_per_rad)
        assert (lo + hi) / 2 == pytest.approx(1000 * e.pitch)
    axis95 = scalars(chunks, paths.IDENT_AXIS_95_DEG)
    assert axis95.values == pytest.approx([e.uncertainty.axis_deg for e in estimates])
    axis = scalars(chunks, paths.IDENT_AXIS)
    assert np.allclose(np.array(axis.values), [e.axis for e in estimates])
    assert scalars(chunks, paths.IDENT_SAMPLES).values == [float(e.samples_used)
                                                           for e in estimates]
    assert scalars(chunks, paths.IDENT_MED).values == pytest.approx([e.med for e in estimates])
    # the estimate converges on the truth with travel, and its interval covers it at the end
    assert abs(radius.values[-1] - 12.0) < bounds.values[-1][1] - radius.values[-1]
    views = blueprint_views(path)
    estimate_views = {n: q for n, q in views.items() if n.startswith(("identified", "axis 95"))}
    assert sorted(sum(estimate_views.values(), [])) == sorted(f"/{p}" for p in (
        paths.IDENT_RADIUS_CM, paths.IDENT_RADIUS_95_CM, paths.IDENT_PITCH,
        paths.IDENT_PITCH_95, paths.IDENT_AXIS_95_DEG))


def test_a_prismatic_estimate_has_no_radius_or_pitch_points(tmp_path: Path) -> None:
    door = next(m for _, m, _ in door_messages(SESSION) if isinstance(m, ConstraintEstimate))
    slide = door.model_copy(update={
        "kind": "prismatic", "point": None, "pitch": None, "radius": None,
        "uncertainty": Uncertainty(axis_deg=0.4, radius_m=None, pitch_m_per_rad=None)})
    path = tmp_path / "slide.rrd"
    with Telemetry(open_recording(record=path)) as telemetry:
        telemetry.handle(key_for(ConstraintEstimate, "indy7"), slide, slide.stamp)
    _, chunks = read(path)
    assert scalars(chunks, paths.IDENT_AXIS_95_DEG).values == [0.4]
    for entity in (paths.IDENT_RADIUS_CM, paths.IDENT_RADIUS_95_CM, paths.IDENT_PITCH,
                   paths.IDENT_PITCH_95):
        assert scalars(chunks, entity).values == [], entity


def test_a_stream_is_flushed_in_chunks_of_flush_rows(tmp_path: Path) -> None:
    """Chunks of `flush_rows` rows whatever the pace (here much faster than real time, well
    within one tick): the viewer's work per chunk is spread over as much simulated time at
    0.1x as at full rate."""
    path = tmp_path / "rows.rrd"
    config = TelemetryConfig(flush_rows=25, flush_tick_s=600.0)
    session = replace(SESSION, duration_s=1.0)
    with Telemetry(open_recording(record=path, config=config), config) as telemetry:
        for key, msg, receive_time in door_messages(session):
            telemetry.handle(key, msg, receive_time)
    _, chunks = read(path)
    q = [c.num_rows for c in chunks if c.entity_path == f"/{paths.JOINT_Q}"]
    # 1 s at 1 kHz, decimation 10: 101 rows (both ends); without the row threshold one
    # chunk (no tick passed); Rerun may flush an entity a row early now and then
    assert sum(q) == 101 and max(q) == 25 and len(q) <= 101 // 25 + 2, q
    with pytest.raises(ValueError, match="flush_rows"):
        TelemetryConfig(flush_rows=0)
