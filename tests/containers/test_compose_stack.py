"""The stack in containers on a real Docker engine: `make images`, then
`docker compose --profile telemetry up --exit-code-from summary`, the door task to its end.

Needs a Docker engine and the compose plugin (`make ci-deps` as root sets both up). Without
one the test is skipped, except under CI=true, where a missing engine is a failure. Traffic
stays on the compose network; the image build is offline (docker/images.sh).

With the stack's defaults (access control on), probe containers on the compose network show
that a session without credentials is refused, so it cannot publish cmd/torque, while one
with the controller's credentials (its generated volume) publishes cmd/torque.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from datetime import datetime
from pathlib import Path

import pytest
import rerun.chunk as rrc

from services.telemetry import paths

pytestmark = [pytest.mark.containers, pytest.mark.timeout(1200)]

REPO = Path(__file__).resolve().parents[2]
PROJECT = "screwrail-containers-test"
IMAGES_TIMEOUT_S = 600.0  # [s] wall: a rebuild of the source layers; the base and wheels kept
UP_TIMEOUT_S = 900.0  # [s] wall: the end (14 s simulated) took 10 min at load 14 on 2 cores
SERVICES = ("router", "simulator", "controller", "reshaper", "identifier",
            "operator_bridge", "emulated_operator", "telemetry", "summary")
PROBE_TIMEOUT_S = 240.0  # [s] wall: a probe container's start, imports and bounded wait
TORQUE_KEY = "screwrail/indy7/cmd/torque"
# the probes, run in containers of the image on the compose network: a reader (the telemetry
# identity) counts the torque commands it receives; a publisher sends 600 at 10 Hz (or is
# refused when it connects), with the credentials in ZENOH_CONFIG or none
READER = f"""
import sys, threading, time
from screwrail.bus import ZenohBus
got, lock, done = set(), threading.Lock(), threading.Event()
def on(key, msg):
    with lock:
        got.add(msg.seq)
    if msg.seq >= 1000:
        done.set()
with ZenohBus.connect("tcp/router:7447", config_file=sys.argv[1]) as bus:
    bus.subscribe("{TORQUE_KEY}", on)
    print("reader: subscribed", flush=True)
    ok = done.wait(180)
with lock:
    anonymous = sorted(q for q in got if q < 1000)
print("reader: controller", ok, "anonymous", anonymous, flush=True)
sys.exit(0 if ok and not anonymous else 1)
"""
PUBLISHER = f"""
import os, sys, time
from schemas import TorqueCommand
from screwrail.bus import ZenohSettings, ZenohBus
base = int(sys.argv[1])
try:
    bus = ZenohBus(ZenohSettings(connect=("tcp/router:7447",), connect_timeout_s=10.0,
                                 config_file=os.environ.get("ZENOH_CONFIG") or None))
except ConnectionError as exc:
    print("publisher: refused:", exc, flush=True)
    sys.exit(3)
with bus:
    for k in range(600):
        bus.publish("{TORQUE_KEY}", TorqueCommand(seq=base + k, stamp=0.0, tau=[0.0] * 6,
                                                  answers_state_seq=0))
        time.sleep(0.1)
print("publisher: published", flush=True)
"""
# what a stack run logs of the blueprint's 3-D scene (services/telemetry/blueprint.py)
SCENE_PATHS = (paths.TCP_ACTUAL, paths.TCP_FRAME, paths.OPERATOR_COMMAND, paths.SETPOINT,
               paths.CONSTRAINT_AXIS, paths.CONSTRAINT_PATH, paths.SIM_TCP)


def _run(cmd: list[str], timeout: float, env: dict[str, str] | None = None
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


def _engine_missing() -> str | None:
    if shutil.which("docker") is None:
        return "no docker command"
    try:
        if _run(["docker", "info"], 30).returncode != 0:
            return "no Docker engine answers (as root: make ci-deps)"
        if _run(["docker", "compose", "version"], 30).returncode != 0:
            return "no docker compose plugin (as root: make ci-deps)"
    except subprocess.TimeoutExpired:
        return "docker info did not answer within 30 s"
    return None


@pytest.fixture(scope="module")
def engine() -> None:
    why = _engine_missing()
    if why is None:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true and {why}")
    pytest.skip(why)


def _compose(*args: str) -> list[str]:
    return ["docker", "compose", "-p", PROJECT, "--profile", "telemetry", *args]


def _finished_at(container: str) -> datetime:
    text = _run(["docker", "inspect", "--format", "{{.State.FinishedAt}}", container],
                30).stdout.strip()
    # RFC 3339 with nanoseconds: keep microseconds for fromisoformat
    head, _, frac = text.rstrip("Z").partition(".")
    return datetime.fromisoformat(f"{head}.{(frac + '000000')[:6]}+00:00")


def test_compose_stack_runs_the_door_task_to_its_end(engine: None, tmp_path: Path) -> None:
    built = _run(["make", "images"], IMAGES_TIMEOUT_S)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]

    out = tmp_path / "out"
    out.mkdir()
    out.chmod(0o755)  # root's: the container user (uid 1000) may write only once opened
    env = {**os.environ, "SCREWRAIL_OUT": str(out)}
    _run(_compose("down", "-v", "--remove-orphans"), 120, env)
    try:
        up = _run(_compose("up", "--exit-code-from", "summary"), UP_TIMEOUT_S, env)
        log = up.stdout + up.stderr
        assert up.returncode == 0, log[-6000:]
        assert "progress: demonstrate + identify" in log, log[-3000:]
        assert "steps/s" in log

        # the summary: same format as the demo's, with the verdict
        summary = json.loads((out / "summary.json").read_text())
        screw = summary["screw"]
        assert summary["scenario"] == "door_task" and summary["ended"]
        assert screw["kind"] == "revolute"
        assert screw["axis_error_deg"] <= 1.0
        assert screw["axis_location_error_mm"] <= 5.0
        assert summary["safety"]["protective_stops"] == 0
        assert summary["verdict"]["passed"], summary["verdict"]
        assert summary["deviation_from_constraint"]["n"] > 0

        # the recording loads and holds the blueprint's scene
        reader = rrc.RrdReader(out / "stack.rrd")
        assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
        entities = {c.entity_path for c in reader.stream().to_chunks()}
        missing = [p for p in SCENE_PATHS if f"/{p}" not in entities]
        assert not missing, f"not in out/stack.rrd: {missing} (has {sorted(entities)})"

        # every service exited 0, all within 10 s of the simulator's end
        ps = _run(_compose("ps", "-a", "--format", "json"), 60, env)
        assert ps.returncode == 0, ps.stderr
        rows = [json.loads(line) for line in ps.stdout.splitlines() if line.strip()]
        state = {r["Service"]: (r["State"], r["ExitCode"], r["Name"]) for r in rows}
        assert sorted(state) == sorted(SERVICES)
        bad = {s: v for s, v in state.items() if v[0] != "exited" or v[1] != 0}
        assert not bad, bad
        sim_end = _finished_at(state["simulator"][2])
        late = {s: (_finished_at(v[2]) - sim_end).total_seconds() for s, v in state.items()}
        assert max(late.values()) <= 10.0, late

        _check_access_control(env)
    finally:
        _run(_compose("down", "-v", "--remove-orphans"), 120, env)


def _probe(name: str, volume: str | None, *argv: str, detach: bool = False,
           env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """A container of the image on the compose network, with `volume` (an identity's
    credentials, read-only) mounted where the compose services mount it."""
    cmd = ["docker", "run", "--name", name, "--network", f"{PROJECT}_default"]
    if detach:
        cmd.append("-d")
    if volume is not None:
        cmd += ["-v", f"{PROJECT}_zenoh_{volume}:/etc/screwrail/zenoh/{volume}:ro",
                "-e", f"ZENOH_CONFIG=/etc/screwrail/zenoh/{volume}/{volume}.json5"]
    cmd += ["screwrail:latest", "python", *argv]
    return _run(cmd, PROBE_TIMEOUT_S, env)


def _check_access_control(env: dict[str, str]) -> None:
    """With the stack's defaults (its router, its generated credentials): a container on the
    compose network without credentials is refused, so it cannot publish cmd/torque; one
    with the controller's credentials publishes cmd/torque (the positive control)."""
    router = _run(_compose("up", "-d", "--wait", "router"), PROBE_TIMEOUT_S, env)
    assert router.returncode == 0, router.stdout[-2000:] + router.stderr[-2000:]
    names = [f"{PROJECT}-probe-{n}" for n in ("reader", "anonymous", "controller")]
    try:
        reader = _probe(names[0], "telemetry", "-c", READER,
                        "/etc/screwrail/zenoh/telemetry/telemetry.json5", detach=True)
        assert reader.returncode == 0, reader.stderr
        deadline = time.monotonic() + PROBE_TIMEOUT_S
        while "reader: subscribed" not in _run(["docker", "logs", names[0]], 30).stdout:
            assert time.monotonic() < deadline, _run(["docker", "logs", names[0]], 30).stdout
            time.sleep(0.5)
        anonymous = _probe(names[1], None, "-c", PUBLISHER, "0")
        assert anonymous.returncode == 3, anonymous.stdout + anonymous.stderr
        assert "publisher: refused" in anonymous.stdout
        controller = _probe(names[2], "controller", "-c", PUBLISHER, "1000", detach=True)
        assert controller.returncode == 0, controller.stderr
        waited = _run(["docker", "wait", names[0]], PROBE_TIMEOUT_S)
        log = _run(["docker", "logs", names[0]], 30).stdout
        assert waited.stdout.strip() == "0", log
        assert "reader: controller True anonymous []" in log, log
    finally:
        _run(["docker", "rm", "-f", *names], 60)


DRIVER_PROJECT = "screwrail-containers-driver"
# a probe with the supervisor's identity: re-enables (as `screwrail enable` does) until a
# state the driver reports "ok" applied a torque command it saw from the controller
DRIVER_PROBE = """
import sys, threading, time
from screwrail.bus import ZenohBus
from screwrail.runtime.enable import request_enable
lock, sent, seen = threading.Lock(), [], {}
def on(key, msg):
    with lock:
        if msg.type == "torque_command":
            sent.append(tuple(msg.tau))
        elif msg.type == "joint_state" and msg.status == "ok":
            tau = tuple(msg.tau_measured)
            if any(max(abs(a - b) for a, b in zip(tau, s)) < 1e-9 for s in sent[-200:]):
                seen["applied"] = msg.seq
        elif msg.type == "node_stats" and msg.service == "simulator":
            seen["counters"] = dict(msg.counters)
with ZenohBus.connect("tcp/router:7447", config_file=sys.argv[1]) as bus:
    bus.subscribe("screwrail/indy7/**", on)
    deadline = time.monotonic() + 180
    k = 0
    while time.monotonic() < deadline:
        with lock:
            if "applied" in seen and "counters" in seen:
                break
        request_enable(bus, "indy7", "N1", k, requested_by="re_enable")
        k += 1
        time.sleep(1.0)
with lock:
    print("driver probe:", seen, flush=True)
    # commands_received: a counter of the stand-alone driver's (the simulator has none)
    ok = "applied" in seen and seen.get("counters", {}).get("commands_received", 0) > 0
sys.exit(0 if ok else 1)
"""


def test_driver_override_runs_the_stack_on_the_stand_alone_driver(engine: None) -> None:
    """docker-compose.driver.yml: the `simulator` service runs the stand-alone MuJoCo torque
    driver (drivers/mujoco_torque), the controller stays its own service; the controller's
    torque commands reach the driver over the network path and are applied."""
    files = ["-f", "docker-compose.yml", "-f", "docker-compose.driver.yml"]
    compose = ["docker", "compose", "-p", DRIVER_PROJECT, *files]
    cfg = _run([*compose, "config", "--format", "json"], 60)
    assert cfg.returncode == 0, cfg.stderr
    svcs = json.loads(cfg.stdout)["services"]
    assert svcs["simulator"]["command"] == ["screwrail", "run", "mujoco_driver"]
    assert "controller" in svcs and svcs["controller"]["command"][2] == "controller"
    built = _run(["make", "images"], IMAGES_TIMEOUT_S)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    _run([*compose, "down", "-v", "--remove-orphans"], 120)
    name = f"{DRIVER_PROJECT}-probe"
    try:
        up = _run([*compose, "up", "-d", "--wait", "router", "simulator", "controller"],
                  PROBE_TIMEOUT_S)
        assert up.returncode == 0, up.stdout[-3000:] + up.stderr[-3000:]
        probe = _run(["docker", "run", "--name", name, "--network", f"{DRIVER_PROJECT}_default",
                      "-v", f"{DRIVER_PROJECT}_zenoh_supervisor:/etc/screwrail/zenoh/supervisor:ro",
                      "screwrail:latest", "python", "-c", DRIVER_PROBE,
                      "/etc/screwrail/zenoh/supervisor/supervisor.json5"], PROBE_TIMEOUT_S)
        logs = _run([*compose, "logs", "simulator"], 60).stdout
        assert probe.returncode == 0, probe.stdout + probe.stderr + logs[-3000:]
        # the stand-alone driver (its start-up line), not the simulator
        assert "MuJoCo indy7 (6 joints)" in logs, logs[-3000:]
    finally:
        _run(["docker", "rm", "-f", name], 60)
        _run([*compose, "down", "-v", "--remove-orphans"], 120)
