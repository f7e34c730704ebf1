"""Coverage-guided fuzzing of every edge parser (atheris / libFuzzer), from a checked-in corpus.

    .venv/bin/python -m bench.fuzz --seconds 300                 # every target, in turn
    .venv/bin/python -m bench.fuzz --seconds 30 --target codec   # one target
    .venv/bin/python -m bench.fuzz --seconds 0                   # replay the corpus only

Each target feeds one input (bytes) to one edge exactly as the product receives it, and lets
through only the edge's documented outcome. An *escape* is anything else: any exception other
than the documented error, or a broken invariant (an accepted message that does not survive a
round trip; an exit code other than 0 or 2; a bad-input exit without a message).

Targets (edge; documented outcome):
- codec: `schemas.decode` on every key of the key table (the first byte picks the key; the
  last choice reads the key from the input, as a `**` subscriber receives it); a Message
  that survives a round trip, or a `SchemaError`.
- frame: `parse_frame_line` and `FrameValidator.check` on device-frame lines; a finite
  `DeviceFrame` or a `Rejection` with a documented reason, never an exception.
- demonstration: `screwrail identify FILE.csv --json` (the CSV reader and the fit behind
  it); exit 0 with a JSON type, or exit 2 with one error line on stderr.
- operator_stream: the operator bridge's TCP read loop on a socket pair (split, validate,
  map, emit); lines rejected and counted, every command a publishable OperatorCommand,
  nothing raised.
- compose: `screwrail.runtime.compose.services` on a compose file; a service list of
  strings, or `ComposeError`.
- zenoh_config: `ZenohSettings.to_config` on a json5 config file and a ZENOH_CONNECT value
  (first line); a zenoh.Config, or `zenoh.ZError`.

Per target the run starts by replaying the seed corpus `tests/fuzz/corpus/<target>/`
(deterministic), then fuzzes for `--seconds` in a child process on a working copy of the
corpus, and prints one JSON object per target: inputs run, escapes (and their distinct
kinds), corpus size before and after, the load average. Each distinct escape is saved to
`out/fuzz/<target>/escapes/`; `--add-escapes` copies them into the seed corpus, where the
replay in `tests/fuzz/test_fuzz_targets.py` keeps them as regression cases.
`--write-seeds` regenerates the seed corpus's generated files (`seed-*`).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CORPUS_ROOT = REPO / "tests" / "fuzz" / "corpus"
OUT_ROOT = REPO / "out" / "fuzz"
TARGET_NAMES = ("codec", "frame", "demonstration", "operator_stream", "compose", "zenoh_config")

# What each target's child process instruments for coverage (module-name prefixes).
INSTRUMENT: dict[str, tuple[str, ...]] = {
    "codec": ("schemas",),
    "frame": ("services.operator_bridge",),
    "demonstration": ("services.identifier", "se3", "schemas"),
    "operator_stream": ("services.operator_bridge", "schemas.convert", "schemas"),
    "compose": ("screwrail.runtime.compose", "yaml"),
    "zenoh_config": ("screwrail.bus", "screwrail.runtime.config"),
}
MAX_LEN = {"codec": 8192, "frame": 2048, "demonstration": 16384, "operator_stream": 8192,
           "compose": 16384, "zenoh_config": 8192}
"""Largest input libFuzzer generates per target [bytes]."""

_SCRATCH = Path("/dev/shm") if Path("/dev/shm").is_dir() else Path(tempfile.gettempdir())


class BrokenInvariant(AssertionError):  # noqa: N818 - an escape kind, not an error class
    """An edge returned, but not its documented outcome (a broken invariant)."""


# ---- targets --------------------------------------------------------------------------
# Each make_* imports the edge lazily (so a child process can instrument it first) and
# returns a function of one input that returns on the documented outcome and raises
# otherwise.


def make_codec() -> Callable[[bytes], None]:
    import schemas as s

    keys = [
        s.key_for(spec.message, "indy7", "controller" if spec.per_service else None)
        for spec in s.KEYS
    ]

    def codec(data: bytes) -> None:
        if not data:
            return
        choice, payload = data[0] % (len(keys) + 1), data[1:]
        if choice == len(keys):  # the key itself from the input (telemetry subscribes to **)
            raw, _, payload = payload.partition(b"\n")
            key = raw.decode("utf-8", "replace")
        else:
            key = keys[choice]
        try:
            msg = s.decode(key, payload)
        except s.SchemaError as err:
            if not (isinstance(err.reason, str) and err.reason and isinstance(err.field, str)):
                raise BrokenInvariant(f"SchemaError without reason/field: {err!r}") from None
            return
        again = s.decode(key, s.encode(msg))
        if again != msg:
            raise BrokenInvariant(f"accepted message does not round-trip: {msg!r} -> {again!r}")

    return codec


def make_frame() -> Callable[[bytes], None]:
    import math

    from services.operator_bridge.protocol import DeviceFrame
    from services.operator_bridge.validation import (
        REJECTION_REASONS,
        FrameValidator,
        Rejection,
        parse_frame_line,
    )

    validator = FrameValidator()

    def frame(data: bytes) -> None:
        for line in data.split(b"\n")[:8]:
            for result in (parse_frame_line(line), validator.check(line)):
                if isinstance(result, Rejection):
                    if result.reason not in REJECTION_REASONS:
                        raise BrokenInvariant(f"undocumented rejection reason {result.reason!r}")
                elif isinstance(result, DeviceFrame):
                    values = (result.t_device, *result.position, *result.quat_xyzw)
                    if not all(math.isfinite(v) for v in values):
                        raise BrokenInvariant(f"accepted frame with non-finite values: {result!r}")
                else:
                    raise BrokenInvariant(f"parse returned {type(result).__name__}")

    return frame


def make_demonstration() -> Callable[[bytes], None]:
    from services.identifier import cli

    path = _SCRATCH / f"screwrail-fuzz-demo-{os.getpid()}.csv"

    def demonstration(data: bytes) -> None:
        path.write_bytes(data)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(["identify", str(path), "--json"])
        if code == 0:
            obj = json.loads(out.getvalue())
            if obj.get("type") not in ("prismatic", "revolute", "helical", "unknown"):
                shown = out.getvalue()[:200]
                raise BrokenInvariant(f"exit 0 without an identified type: {shown!r}")
        elif code == cli.EXIT_BAD_INPUT:
            text = err.getvalue()
            if not text.startswith("screwrail identify: error: ") or text.count("\n") != 1:
                raise BrokenInvariant(f"exit 2 without one error line: {text[:200]!r}")
        else:
            raise BrokenInvariant(f"exit code {code}")

    return demonstration


class _StepClock:
    """A deterministic server clock: each reading is 20 ms after the previous one."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        self.t += 0.02
        return self.t


def make_operator_stream() -> Callable[[bytes], None]:
    import numpy as np

    from schemas import Buttons, OperatorCommand, encode
    from schemas.convert import pose_msg
    from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig
    from services.operator_bridge.server import BridgeServer, ServerConfig, _Client

    T_tcp = np.eye(4)
    T_tcp[:3, 3] = (0.5, 0.1, 0.4)
    T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])

    def operator_stream(data: bytes) -> None:
        problems: list[str] = []

        def on_command(cmd: BridgeCommand) -> None:
            try:  # what the bridge node publishes for each command
                b = cmd.buttons
                encode(OperatorCommand(
                    seq=cmd.seq, stamp=cmd.t, pose=pose_msg(cmd.T_base_tcp),
                    buttons=Buttons(enable=b.enable and not cmd.tripped, clutch=b.clutch,
                                    identify=cmd.identifying, constrained=cmd.constrained),
                    stale=cmd.stale, device_seq=cmd.device_seq or 0))
            except Exception as exc:
                problems.append(f"command not publishable: {type(exc).__name__}: {exc}")

        clock = _StepClock()
        server = BridgeServer(
            ClutchMapper(MappingConfig(stale_after=60.0, tcp_pose_max_age=1e9)), on_command,
            ServerConfig(port=0, notice_interval=0.0), clock=clock)
        server.update_tcp_pose(T_tcp)
        ours, theirs = socket.socketpair()
        try:
            theirs.sendall(data)
            theirs.shutdown(socket.SHUT_WR)
            # the server's own read loop, on this thread: split, validate, map, emit
            server._read_loop(_Client(ours, ("fuzz", 0), clock()))
        finally:
            ours.close()
            theirs.close()
        if problems:
            raise BrokenInvariant(problems[0])
        if server.counters().callback_errors:
            raise BrokenInvariant("on_command raised inside the server")

    return operator_stream


def make_compose() -> Callable[[bytes], None]:
    from screwrail.runtime.compose import ComposeError, services

    path = _SCRATCH / f"screwrail-fuzz-compose-{os.getpid()}.yml"
    variables = {"ZENOH_CONNECT": "tcp/127.0.0.1:7447", "ROBOT_ID": "indy7", "EMPTY": ""}

    def compose(data: bytes) -> None:
        path.write_bytes(data)
        try:
            specs = services(variables, ("telemetry",), path)
        except ComposeError:
            return
        for spec in specs:
            if not (isinstance(spec.name, str) and spec.command
                    and all(isinstance(c, str) for c in spec.command)
                    and all(isinstance(k, str) and isinstance(v, str)
                            for k, v in spec.environment.items())):
                raise BrokenInvariant(f"service spec with non-string parts: {spec!r}")

    return compose


def make_zenoh_config() -> Callable[[bytes], None]:
    import zenoh

    from screwrail.bus import ZenohSettings, split_endpoints

    path = _SCRATCH / f"screwrail-fuzz-zenoh-{os.getpid()}.json5"

    def zenoh_config(data: bytes) -> None:
        connect_line, _, body = data.partition(b"\n")
        path.write_bytes(body)
        connect = split_endpoints(connect_line.decode("utf-8", "replace"))
        settings = ZenohSettings(mode="client", connect=connect, config_file=str(path))
        # The config's first byte picks a router (listen) or a client (connect).
        if body[:1] == b"r":
            settings = ZenohSettings(mode="router", connect=(), listen=connect,
                                     config_file=str(path))
        with contextlib.suppress(zenoh.ZError):
            settings.to_config()

    return zenoh_config


MAKERS: dict[str, Callable[[], Callable[[bytes], None]]] = {
    "codec": make_codec,
    "frame": make_frame,
    "demonstration": make_demonstration,
    "operator_stream": make_operator_stream,
    "compose": make_compose,
    "zenoh_config": make_zenoh_config,
}


# ---- running inputs -------------------------------------------------------------------


@dataclass
class Escape:
    """One input that escaped, and how."""

    kind: str  # exception type and the innermost frame in the repository
    detail: str
    data: bytes = field(repr=False)

    @property
    def digest(self) -> str:
        return hashlib.sha1(self.data).hexdigest()[:16]


def _kind(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    inside = [f for f in frames if str(REPO) in f.filename and "/.venv/" not in f.filename
              and not f.filename.endswith("bench/fuzz.py")]
    where = inside[-1] if inside else (frames[-1] if frames else None)
    at = "" if where is None else f" at {Path(where.filename).name}:{where.lineno}"
    return f"{type(exc).__name__}{at}"


def run_one(target: Callable[[bytes], None], data: bytes) -> Escape | None:
    """Run one input; the Escape if it escaped, else None."""
    try:
        target(data)
    except (KeyboardInterrupt, SystemExit) as exc:
        if isinstance(exc, KeyboardInterrupt):
            raise
        return Escape(_kind(exc), f"SystemExit({exc.code!r})", data)
    except BaseException as exc:  # noqa: BLE001 - the point: anything else is an escape
        return Escape(_kind(exc), f"{type(exc).__name__}: {str(exc)[:300]}", data)
    return None


def corpus_files(name: str, root: Path = CORPUS_ROOT) -> list[Path]:
    """The seed corpus of a target, in a stable order."""
    folder = root / name
    return sorted(p for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []


def replay(name: str, files: Iterable[Path] | None = None) -> list[tuple[Path, Escape]]:
    """Run every corpus file of `name` through its target (deterministic)."""
    target = MAKERS[name]()
    out = []
    for path in corpus_files(name) if files is None else files:
        esc = run_one(target, path.read_bytes())
        if esc is not None:
            out.append((path, esc))
    return out


# ---- the fuzzing child ----------------------------------------------------------------


_NUMBER_TOKENS = ("1e308", "-1e308", "1e200", "1e154", "5e-324", "-0.0", "1e-170", "1e100", "2e9",
                  "9223372036854775807", "9223372036854775808", "NaN", "Infinity")


def dictionary(name: str) -> list[bytes]:
    """libFuzzer dictionary entries of a target: its field names and numbers at the edges of
    the ranges (libFuzzer splices them into inputs)."""
    words: set[str] = set(_NUMBER_TOKENS)
    if name in ("codec", "operator_stream", "frame"):
        import schemas as s
        from schemas.limits import LIMITS

        for cls in s.MESSAGE_TYPES:
            words.update(json.dumps(f) for f in cls.model_json_schema().get("properties", {}))
        words.update(f"{x:g}" for lim in LIMITS for x in (lim.low, lim.high))
        words.update(json.dumps(k) for k in ("type", "version", "seq", "t", "pos", "quat",
                                             "buttons", "enable", "clutch", "identify",
                                             "constrain", "frame"))
    if name == "demonstration":
        from services.identifier.demonstration import POSE_COLUMNS, WRENCH_COLUMNS

        words.update(POSE_COLUMNS + WRENCH_COLUMNS)
    if name == "compose":
        words.update(("services:", "command:", "environment:", "depends_on:", "profiles:",
                      "restart:", "<<: *", "&a", "*a", "${", ":-", "$$", "!!binary", "[", "{"))
    return [w.encode() for w in sorted(words)]


def _worker(name: str, seconds: float, work: Path, stats_path: Path, escapes_dir: Path) -> None:
    import logging

    import atheris

    logging.disable(logging.CRITICAL)  # rejected inputs are logged by the edges: millions
    with atheris.instrument_imports(include=list(INSTRUMENT[name])):
        target = MAKERS[name]()
    escapes_dir.mkdir(parents=True, exist_ok=True)
    state: dict[str, Any] = {"target": name, "inputs": 0, "escapes": 0, "kinds": {}}
    deadline = time.monotonic() + seconds
    next_write = [0.0]

    def write_stats() -> None:
        tmp = stats_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(state))
        tmp.replace(stats_path)

    def one(data: bytes) -> None:
        state["inputs"] += 1
        esc = run_one(target, data)
        if esc is not None:
            state["escapes"] += 1
            kinds = state["kinds"]
            if esc.kind not in kinds:
                kinds[esc.kind] = {"count": 0, "file": esc.digest, "detail": esc.detail}
                (escapes_dir / esc.digest).write_bytes(data)
            kinds[esc.kind]["count"] += 1
        now = time.monotonic()
        if now >= next_write[0]:
            next_write[0] = now + 1.0
            write_stats()
            if now >= deadline:
                os._exit(0)

    write_stats()
    dict_path = stats_path.with_name("dictionary.txt")
    dict_path.write_text("".join(f"{json.dumps(w.decode())}\n" for w in dictionary(name)))
    atheris.Setup(
        [sys.argv[0], str(work), f"-dict={dict_path}", f"-max_len={MAX_LEN[name]}", "-timeout=60",
         f"-max_total_time={int(seconds) + 5}", "-print_final_stats=0", "-verbosity=0"],
        one,
    )
    atheris.Fuzz()


def fuzz(
    name: str, seconds: float, *, add_escapes: bool = False, out_root: Path = OUT_ROOT
) -> dict[str, Any]:
    """Replay the corpus of `name`, then fuzz it for `seconds` in a child process (its
    working corpus, escapes and log under `out_root`/`name`)."""
    seeds = corpus_files(name)
    replayed = replay(name, seeds)
    result: dict[str, Any] = {
        "target": name, "seconds": seconds, "corpus_seed": len(seeds),
        "replay_escapes": [{"file": p.name, "kind": e.kind, "detail": e.detail}
                           for p, e in replayed],
    }
    if seconds > 0:
        out = out_root / name
        work = out / "corpus"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        for p in seeds:
            shutil.copy(p, work / p.name)
        stats_path = out / "stats.json"
        stats_path.unlink(missing_ok=True)
        escapes_dir = out / "escapes"
        shutil.rmtree(escapes_dir, ignore_errors=True)
        t0 = time.monotonic()
        with (out / "worker.log").open("wb") as log_file:
            proc = subprocess.run(
                [sys.executable, "-m", "bench.fuzz", "--worker", name, "--seconds",
                 str(seconds), "--work", str(work), "--stats", str(stats_path),
                 "--escapes", str(escapes_dir)],
                cwd=REPO, stdout=subprocess.DEVNULL, stderr=log_file, check=False,
            )
        wall = time.monotonic() - t0
        stats = json.loads(stats_path.read_text()) if stats_path.exists() else {}
        result.update(
            inputs=stats.get("inputs", 0),
            escapes=stats.get("escapes", 0),
            escape_kinds=stats.get("kinds", {}),
            corpus_size=sum(1 for p in work.iterdir() if p.is_file()),
            wall_s=round(wall, 1),
            worker_exit=proc.returncode,
        )
        if proc.returncode != 0:
            result["worker_log"] = (out / "worker.log").read_text(errors="replace")[-2000:]
        if add_escapes and escapes_dir.is_dir():
            for p in escapes_dir.iterdir():
                shutil.copy(p, CORPUS_ROOT / name / f"escape-{p.name}")
    result["load_avg"] = [round(x, 2) for x in os.getloadavg()]
    return result


# ---- seeds ----------------------------------------------------------------------------


def _seed_messages() -> list[Any]:
    import math

    import schemas as s

    pose = s.Pose(position=(0.5, 0.1, 0.4), quaternion_xyzw=(1.0, 0.0, 0.0, 0.0))
    rho = 0.1
    line = (rho * 0.6, 0.0, 0.0, 0.8, 0.0, 0.0)
    v6 = (0.1, -0.2, 0.3, 1.0 / 3.0, 1e-17, 2.5)
    return [
        s.JointState(seq=7, stamp=1.5, q=v6, dq=(0.0,) * 6, tau_measured=v6, status="ok",
                     sim_step=7),
        s.Wrench(seq=7, stamp=1.5, force=(1.0, -2.0, 30.5), torque=(0.1, 0.2, -0.3),
                 state_seq=7),
        s.TcpState(seq=7, stamp=1.5, pose=pose, twist=v6, answers_state_seq=7),
        s.TorqueCommand(seq=7, stamp=1.5, tau=v6, answers_state_seq=7),
        s.OperatorCommand(seq=3, stamp=1.5, pose=pose, stale=False, device_seq=9,
                          buttons=s.Buttons(enable=True, clutch=False, identify=False,
                                            constrained=True)),
        s.HapticFeedback(seq=1, stamp=1.5, strength=0.8, duration_s=0.5,
                         reason="wrench_warning"),
        s.Setpoint(seq=3, stamp=1.5, t0=pose, lambda_des=v6, pose_des=pose, constrained=True,
                   alpha=0.25, line=line, lambda_bar=(0.0,) * 6, rho=rho,
                   answers_command_seq=3),
        s.ConstraintEstimate(
            seq=0, stamp=1.5, t0=pose, line=line, lambda_bar=v6, rho=rho, kind="helical",
            axis=(1.0, 0.0, 0.0), point=(0.1, 0.2, 0.3), pitch=0.03 / (2 * math.pi),
            radius=0.077, med=0.01, samples_used=100, singular_value_ratio=0.02,
            uncertainty=s.Uncertainty(axis_deg=1.5, radius_m=0.002, pitch_m_per_rad=0.0004)),
        s.ControllerMode(seq=0, stamp=1.5, mode="C4", enabled=True, requested_by="supervisor"),
        s.SafetyEvent(seq=0, stamp=1.5, kind="protective_stop", source="controller",
                      detail="force above protective limit",
                      values={"force_norm_N": 51.5, "limit_N": 50.0}),
        s.SimGroundTruth(seq=7, stamp=1.5, tcp_pose=pose, fixture_q={"hinge": -0.4},
                         realised_pitch=0.0046, state_seq=7),
        s.NodeStats(seq=2, stamp=1.5, service="controller",
                    counters={"rejected.wrong_type": 2, "late_commands": 0}),
    ]


def _frame_lines() -> list[bytes]:
    from services.operator_bridge.protocol import Buttons, DeviceFrame, encode_frame

    lines = []
    for k in range(4):
        frame = DeviceFrame(seq=k, t_device=0.02 * k, position=(0.01 * k, 0.0, 0.1),
                            quat_xyzw=(0.0, 0.0, 0.0, 1.0),
                            buttons=Buttons(enable=k > 0, clutch=k == 2, identify=k == 3,
                                            constrain=False))
        lines.append(encode_frame(frame).rstrip(b"\n"))
    return lines


def _demonstration_csv(kind: str, n: int, wrenches: bool) -> bytes:
    import numpy as np

    import se3
    from services.identifier.synthetic import BENCH_NOISE, make_truth, synthesize

    truth = {
        "revolute": make_truth("revolute", [0, 0, 1.0], 0.3, 0.0, np.deg2rad(40)),
        "prismatic": make_truth("prismatic", [1.0, 0, 0], None, None, 0.3),
        "helical": make_truth("helical", [0, 0, 1.0], 0.05, 0.004, np.deg2rad(360)),
    }[kind]
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(0), n=n)
    p, q = se3.pq_from_pose(demo.poses)
    head = "t,x,y,z,qx,qy,qz,qw" + (",fx,fy,fz,mx,my,mz" if wrenches else "")
    rows = []
    for i in range(n):
        vals = [demo.t[i], *p[i], *q[i]] + (list(demo.wrenches[i]) if wrenches else [])
        rows.append(",".join(f"{float(v):.6g}" for v in vals))
    return ("\n".join([head, *rows]) + "\n").encode()


def seeds() -> dict[str, dict[str, bytes]]:
    """The generated seed corpus: {target: {file name: bytes}}."""
    import schemas as s
    from screwrail.runtime.access_control import client_config, router_config

    keys = [spec.message for spec in s.KEYS]
    codec = {}
    for msg in _seed_messages():
        i = keys.index(type(msg))
        codec[f"seed-{msg.type}"] = bytes([i]) + s.encode(msg)
    codec["seed-key-from-input"] = (bytes([len(keys)]) + b"screwrail/indy7/stats/reshaper\n"
                                    + s.encode(_seed_messages()[-1]))
    frames = _frame_lines()
    frame = {f"seed-frame-{i}": line for i, line in enumerate(frames)}
    frame["seed-frames"] = b"\n".join(frames)
    demonstration = {
        "seed-revolute-wrench": _demonstration_csv("revolute", 40, True),
        "seed-prismatic": _demonstration_csv("prismatic", 30, False),
        "seed-helical-wrench": _demonstration_csv("helical", 40, True),
        # the header-less layout: whitespace-separated x y z qx qy qz qw
        "seed-whitespace": b"\n".join(
            b" ".join(line.split(b",")[1:8])
            for line in _demonstration_csv("revolute", 30, False).splitlines()[1:]) + b"\n",
    }
    stream = {
        "seed-stream": b"\n".join(frames) + b"\n",
        "seed-stream-crlf-blank": b"\r\n".join(frames[:2]) + b"\r\n\n  \n" + frames[2] + b"\n",
        "seed-stream-garbage": frames[0] + b"\n{not json\n\xff\xfe\n" + frames[1] + b"\n",
    }
    compose_text = (REPO / "docker-compose.yml").read_bytes()
    compose = {
        "seed-docker-compose": compose_text,
        "seed-minimal": (b"services:\n  a:\n    command: [\"x\", \"${ROBOT_ID:-r}\"]\n"
                         b"    environment: {K: $$HOME, E: ${EMPTY-d}}\n"
                         b"    depends_on: [b]\n  b:\n    command: [\"y\"]\n"
                         b"    profiles: [\"telemetry\"]\n"),
    }
    zcfg = {
        "seed-client": b"tcp/127.0.0.1:7447\n" + json.dumps(client_config("ctl", "pw")).encode(),
        "seed-router": b"tcp/127.0.0.1:7447\n" + json.dumps(
            router_config("/tmp/dict", "pw")).encode(),
        "seed-empty": b"tcp/127.0.0.1:7447,tcp/[::1]:7448\n{}",
        "seed-json5": b"udp/127.0.0.1:7447\n{mode: 'client', // comment\n "
                      b"connect: {endpoints: ['tcp/127.0.0.1:1']},}\n",
    }
    return {"codec": codec, "frame": frame, "demonstration": demonstration,
            "operator_stream": stream, "compose": compose, "zenoh_config": zcfg}


def write_seeds(root: Path = CORPUS_ROOT) -> None:
    for name, files in seeds().items():
        folder = root / name
        folder.mkdir(parents=True, exist_ok=True)
        for p in folder.glob("seed-*"):
            p.unlink()
        for fname, data in files.items():
            (folder / fname).write_bytes(data)


# ---- command line ---------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.fuzz", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="fuzzing time per target [s] (0: replay the corpus only)")
    parser.add_argument("--target", action="append", choices=TARGET_NAMES,
                        help="target to run (repeatable; default: all, in turn)")
    parser.add_argument("--out", type=Path, default=OUT_ROOT,
                        help=f"working folder (default {OUT_ROOT.relative_to(REPO)})")
    parser.add_argument("--add-escapes", action="store_true",
                        help="copy each escape found into the seed corpus")
    parser.add_argument("--write-seeds", action="store_true",
                        help="regenerate the generated seed files and exit")
    parser.add_argument("--worker", choices=TARGET_NAMES, help=argparse.SUPPRESS)
    parser.add_argument("--work", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--stats", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--escapes", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker(args.worker, args.seconds, args.work, args.stats, args.escapes)
        return 0
    if args.write_seeds:
        write_seeds()
        return 0
    failed = False
    for name in args.target or TARGET_NAMES:
        result = fuzz(name, args.seconds, add_escapes=args.add_escapes, out_root=args.out)
        failed |= bool(result["replay_escapes"] or result.get("escapes"))
        print(json.dumps(result), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
