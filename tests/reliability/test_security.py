"""Security: every listener on loopback unless configured; Zenoh user/password authentication
and access control (screwrail.runtime.access_control) let only the table's publishers publish,
in particular only the controller on cmd/torque and only the bridge on operator/command."""

from __future__ import annotations

import ipaddress
import json
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from reliability_harness import (
    ROBOT,
    Observer,
    Processes,
    Stack,
    client_bus,
    every_key,
    free_port,
    max_abs,
    observe,
    valid_samples,
    wait_port,
)

import schemas as s
from schemas.keys import SERVICES, resolve
from screwrail.bus import ZenohBus, ZenohSettings
from screwrail.runtime.access_control import (
    IDENTITIES,
    TlsFiles,
    client_config,
    write_deployment,
)

START_TIMEOUT = 150.0
ROUND = 10**6
"""seq stride of one publication round (the per-round seq stays below it)."""
ROGUE = 10**6
"""seq offset of the rogue session's commands in the TLS test."""
CONTROL_ROUNDS = 10
"""The controller's commands that must arrive in the TLS test (the positive control)."""


def _message_for(key: str, cls: type[s.Message], seq: int) -> s.Message:
    if cls is s.NodeStats:
        svc = resolve(key).service
        assert svc is not None
        return s.NodeStats(seq=seq, stamp=0.0, service=svc, counters={})
    return valid_samples()[cls].model_copy(update={"seq": seq})


def _router(procs: Processes, config: Path | None, port: int,
            listen: str | None = None) -> str:
    ep = f"tcp/127.0.0.1:{port}"
    args = ["run", "router", "--listen", listen or ep]
    if config is not None:
        args += ["--zenoh-config", str(config)]
    procs.spawn("router", args)
    wait_port(port, proc=procs.proc("router"))
    return ep


@pytest.mark.slow
def test_access_control_lets_only_the_tables_publishers_publish(
    procs: Processes, zport: int, tmp_path: Path
) -> None:
    """Each of the seven service identities publishes a valid message on every key; a reader
    receives exactly the (key, publisher) pairs schemas.keys allows. Unauthenticated and
    wrong-password sessions are refused."""
    dep = write_deployment(tmp_path / "acl")
    ep = _router(procs, dep.router, zport)
    keys = every_key()
    lock = threading.Lock()
    got: set[tuple[str, int]] = set()

    def on_msg(key: str, msg: s.Message) -> None:
        with lock:
            got.add((key, msg.seq))

    buses = {svc: client_bus(ep, dep.client(svc)) for svc in SERVICES}
    reader = client_bus(ep, dep.client("telemetry"))  # its own session: no local delivery
    try:
        reader.subscribe(f"screwrail/{ROBOT}/**", on_msg)
        # until the subscription's declaration has reached every publisher's session: each
        # one's own stats key (allowed to it) gets probes until the reader has one of them
        probe = 10**9
        deadline = time.monotonic() + 60
        for j, svc in enumerate(SERVICES):
            key = s.key_for(s.NodeStats, ROBOT, svc)
            while (key, probe + j) not in got and time.monotonic() < deadline:
                buses[svc].publish(key, s.NodeStats(seq=probe + j, stamp=0.0, service=svc,
                                                    counters={}))
                time.sleep(0.1)
        # Rounds of every (key, publisher) pair, until every allowed pair of a round after
        # the first has arrived: each denied pair of the earlier rounds was published before
        # that, on the same key (same priority and path), so had it got through it would have
        # arrived too. seq = ROUND * round + 1000 * key index + publisher index.
        allowed_pairs = {(key, j) for key, _ in keys for j, svc in enumerate(SERVICES)
                         if svc in resolve(key).publishers}

        def arrived_in(rnd: int) -> set[tuple[str, int]]:
            with lock:
                return {(key, seq % 1000) for key, seq in got if seq // ROUND == rnd}

        published = 0
        deadline = time.monotonic() + 60
        while True:
            for i, (key, cls) in enumerate(keys):
                for j, svc in enumerate(SERVICES):
                    buses[svc].publish(key, _message_for(key, cls, ROUND * published
                                                         + 1000 * i + j))
            published += 1
            if published >= 2 and any(allowed_pairs <= arrived_in(r)
                                      for r in range(1, published)):
                break
            assert time.monotonic() < deadline, (
                f"after {published} rounds no later round arrived whole; missing "
                f"{sorted(allowed_pairs - arrived_in(published - 1))[:5]}")
            time.sleep(0.2)
        with lock:
            received = {(key, seq % ROUND) for key, seq in got if seq < probe}
            rounds = {seq // ROUND for key, seq in got if seq < probe}
        expected = {(key, 1000 * i + j) for i, (key, _) in enumerate(keys)
                    for j in range(len(SERVICES)) if (key, j) in allowed_pairs}
        assert rounds <= set(range(published))
        assert expected - received == set(), "allowed publications were dropped"
        assert received - expected == set(), "denied publications got through"
        torque = {seq % 1000 for key, seq in received if key.endswith("/cmd/torque")}
        assert torque == {SERVICES.index("controller")}
        op = {seq % 1000 for key, seq in received if key.endswith("/operator/command")}
        assert op == {SERVICES.index("operator_bridge")}
    finally:
        for b in [*buses.values(), reader]:
            b.close()
    for bad in (None, str(tmp_path / "wrong.json5")):
        if bad is not None:
            Path(bad).write_text('{"transport": {"auth": {"usrpwd": '
                                 '{"user": "controller", "password": "wrong"}}}}')
        with pytest.raises(ConnectionError):
            ZenohBus(ZenohSettings(connect=(ep,), config_file=bad, connect_timeout_s=2.0))


@pytest.mark.slow
def test_rogue_torque_commands_never_reach_the_simulator(
    procs: Processes, zport: int, tmp_path: Path
) -> None:
    """The real simulator and controller behind an access-controlled router (each with its own
    credentials, lock-step hold): sessions authenticated as every other service flood
    cmd/torque with maximal torques answering the coming states and a huge seq (which, if
    delivered, would also lock the controller out as 'out of order'). The simulator never
    sees one: the arm holds still, its out-of-order counter stays 0, no event is raised."""
    dep = write_deployment(tmp_path / "acl")
    ep = _router(procs, dep.router, zport)
    stack = Stack(ep, clock="lockstep", tick_every=0)
    for svc in ("simulator", "controller"):
        procs.spawn(svc, stack.args(svc), env={"ZENOH_CONFIG": dep.client(svc)})
    obs = Observer()
    rogues = [svc for svc in SERVICES if svc != "controller"]
    with client_bus(ep, dep.client("telemetry")) as bus:
        observe(bus, obs)
        obs.wait(lambda: obs.step() >= 300, START_TIMEOUT, "300 steps", procs.logs)
        q0 = obs.last.q if obs.last else ()
        step0 = obs.step()
        sessions = [client_bus(ep, dep.client(svc)) for svc in rogues]
        try:
            key = s.key_for(s.TorqueCommand, ROBOT)
            for n in range(200):
                k = obs.step()
                for i, b in enumerate(sessions):
                    b.publish(key, s.TorqueCommand(
                        seq=2**62 + 1000 * n + i, stamp=0.0, tau=(300.0, 300.0, 150.0, 50.0,
                                                                  50.0, 50.0),
                        answers_state_seq=k + 1))
                time.sleep(0.002)
        finally:
            for b in sessions:
                b.close()
        obs.wait_steps(500, 60, "steps after the flood")
        # the simulator's and the controller's counters then include the whole flood
        obs.wait_fresh_stats(("simulator", "controller"), 60)
        obs.wait_steps(50, 30)
        after = obs.states_since(step0)
        drift = max(max_abs(row.q, q0) for row in after)
        assert drift < 1e-3, f"the arm moved {drift} rad"
        assert all(row.status == "ok" for row in after)
        assert obs.events == []
        sim = obs.stats["simulator"].counters
        assert sim.get("commands_out_of_order", 0) == 0, sim
        assert obs.counter("controller", "commands") > 0


def _non_loopback_sockets(pids: list[int]) -> list[str]:
    bad = []
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for c in conns:
            listening = c.status == psutil.CONN_LISTEN or (c.type == 2 and not c.raddr)
            if listening and not ipaddress.ip_address(c.laddr.ip).is_loopback:
                bad.append(f"pid {pid}: {c}")
    return bad


@pytest.mark.slow
def test_every_listener_of_screwrail_up_binds_loopback(procs: Processes, tmp_path: Path) -> None:
    """`screwrail up` (the whole stack from docker-compose.yml): every listening TCP socket
    and every bound UDP socket of every process is on a loopback address, and the router's
    and the bridge's listeners exist. Its router refuses a session without credentials; the
    observer logs in with the run's supervisor identity (the path the launcher logs)."""
    zport, oport = free_port(), free_port()
    procs.spawn("up", ["up", "--port", str(zport), "--operator-port", str(oport),
                       "--duration", "300"])
    ep = f"tcp/127.0.0.1:{zport}"
    wait_port(zport, proc=procs.proc("up"), timeout=60)
    # access control is on by default: the run's credentials, as the launcher tells them
    deadline = time.monotonic() + START_TIMEOUT
    said = r"ZENOH_CONFIG=(\S+) screwrail enable"
    while (found := re.search(said, procs.log("up", 10**6))) is None:
        assert time.monotonic() < deadline, procs.log("up")
        time.sleep(0.2)
    supervisor = found.group(1)
    with pytest.raises(ConnectionError):  # no credentials: refused
        ZenohBus(ZenohSettings(connect=(ep,), connect_timeout_s=2.0))
    obs = Observer()
    with client_bus(ep, supervisor) as bus:
        observe(bus, obs)
        obs.wait(lambda: obs.step() >= 100 and obs.operator_commands > 0, START_TIMEOUT,
                 "the stack running", procs.logs)
        root = psutil.Process(procs.proc("up").pid)
        tree = [root, *root.children(recursive=True)]
        pids = [p.pid for p in tree]
        names = " ".join(" ".join(p.cmdline()[3:6]) for p in tree[1:])
        for svc in ("router", "simulator", "controller", "reshaper", "identifier",
                    "operator_bridge", "emulated_operator"):
            assert svc in names, f"{svc} not running: {names}"
        assert _non_loopback_sockets(pids) == []
        listening = {(c.laddr.ip, c.laddr.port) for pid in pids
                     for c in psutil.Process(pid).net_connections(kind="tcp")
                     if c.status == psutil.CONN_LISTEN}
        assert ("127.0.0.1", zport) in listening, listening
        assert ("127.0.0.1", oport) in listening, listening


def _make_certs(d: Path) -> tuple[str, str, str]:
    """A CA and a router certificate for localhost / 127.0.0.1 (openssl); PEM paths."""
    d.mkdir(parents=True, exist_ok=True)

    def run(*args: str) -> None:
        res = subprocess.run(["openssl", *args], cwd=d, capture_output=True, text=True,
                             timeout=60)
        assert res.returncode == 0, res.stderr

    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes")
    run("req", "-x509", *ec, "-days", "2", "-subj", "/CN=screwrail-test-ca",
        "-keyout", "ca.key", "-out", "ca.pem")
    run("req", *ec, "-subj", "/CN=router", "-addext",
        "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", "router.key",
        "-out", "router.csr")
    run("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-days", "2", "-copy_extensions", "copy", "-out", "router.pem")
    return str(d / "ca.pem"), str(d / "router.pem"), str(d / "router.key")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")
def test_tls_with_authentication_and_access_control(
    procs: Processes, zport: int, tmp_path: Path
) -> None:
    """The generated TLS settings work: a router on tls/127.0.0.1 with access control; the
    controller (over TLS, verifying the router's certificate by name) reaches a reader; the
    reshaper's torque command does not; a client without the CA cannot connect."""
    ca, cert, key = _make_certs(tmp_path / "tls")
    dep = write_deployment(tmp_path / "acl", tls=TlsFiles(ca, cert, key))
    tls_ep = f"tls/localhost:{zport}"
    procs.spawn("router", ["run", "router", "--listen", f"tls/127.0.0.1:{zport}",
                           "--zenoh-config", str(dep.router)])
    wait_port(zport, proc=procs.proc("router"))
    got: list[tuple[str, int]] = []
    lock = threading.Lock()

    def on_msg(k: str, m: s.Message) -> None:
        with lock:
            got.append((k, m.seq))

    key_tau = s.key_for(s.TorqueCommand, ROBOT)
    with client_bus(tls_ep, dep.client("simulator")) as reader, \
            client_bus(tls_ep, dep.client("controller")) as ctl, \
            client_bus(tls_ep, dep.client("reshaper")) as rogue:
        reader.subscribe(key_tau, on_msg)
        # Rounds of (controller, reshaper) torque commands until the controller's commands
        # of CONTROL_ROUNDS rounds have arrived: the reshaper's of every earlier round were
        # published before those, on the same key, so had they got through they would have
        # arrived as well (this also waits out the subscription's propagation).
        rounds = 0
        deadline = time.monotonic() + 60
        while True:
            with lock:
                controls = [seq for _, seq in got if seq < ROGUE]
            if len(controls) >= CONTROL_ROUNDS:
                break
            assert time.monotonic() < deadline, f"{len(controls)} of the controller's " \
                f"commands arrived in {rounds} rounds"
            ctl.publish(key_tau, s.TorqueCommand(seq=rounds, stamp=0.0, tau=(0.0,) * 6,
                                                 answers_state_seq=rounds))
            rogue.publish(key_tau, s.TorqueCommand(seq=ROGUE + rounds, stamp=0.0,
                                                   tau=(0.0,) * 6, answers_state_seq=rounds))
            rounds += 1
            time.sleep(0.05)
    with lock:
        seqs = sorted(seq for _, seq in got)
    assert [q for q in seqs if q >= ROGUE] == [], "the reshaper's torque commands got through"
    assert len(seqs) >= CONTROL_ROUNDS and seqs == sorted(set(seqs)) and seqs[-1] < rounds
    # the first controls may precede the subscription's arrival; after that none is lost
    assert seqs == list(range(seqs[0], seqs[-1] + 1)), seqs
    no_ca = tmp_path / "no_ca.json5"
    no_ca.write_text(json.dumps(client_config("controller", dep.passwords["controller"])))
    with pytest.raises(ConnectionError):
        ZenohBus(ZenohSettings(connect=(tls_ep,), config_file=str(no_ca),
                               connect_timeout_s=2.0))


def test_acl_cli_writes_private_files_for_every_service(tmp_path: Path) -> None:
    """`python -m screwrail.runtime.access_control DIR --robot indy7`: router.json5,
    credentials.txt and one file per service, all mode 0600, each service's file holding only
    its own credentials, the rules scoped to the robot, torque publishable only by the
    controller."""
    out = tmp_path / "acl"
    res = subprocess.run([sys.executable, "-m", "screwrail.runtime.access_control", str(out),
                          "--robot", ROBOT], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    files = {p.name for p in out.iterdir()}
    assert files == {"router.json5", "credentials.txt", *(f"{svc}.json5" for svc in IDENTITIES)}
    for p in out.iterdir():
        assert p.stat().st_mode & 0o777 == 0o600, p
    users = [line.split(":", 1)[0] for line in (out / "credentials.txt").read_text().split()]
    assert sorted(users) == sorted(IDENTITIES)
    for svc in IDENTITIES:
        cfg = json.loads((out / f"{svc}.json5").read_text())
        assert cfg["transport"]["auth"]["usrpwd"]["user"] == svc
    acl = json.loads((out / "router.json5").read_text())["access_control"]
    assert acl["default_permission"] == "deny"
    torque = f"screwrail/{ROBOT}/cmd/torque"
    allowed = {p["subjects"][0] for p in acl["policies"] for r in acl["rules"]
               if r["id"] in p["rules"] and torque in r["key_exprs"] and r["flows"] == ["ingress"]}
    # the controller, and the grouping that hosts its stage in the simulator's loop; never
    # the simulator's own identity
    assert allowed == {"user_controller", "user_simulator_controller"}
