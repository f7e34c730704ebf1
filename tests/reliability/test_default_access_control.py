"""The default deployment enforces access control: the router process `screwrail up` starts,
with the files `screwrail up` writes for a run and the environment the compose file gives
it, refuses a session without credentials, so nothing anonymous reaches cmd/torque, while
the controller's identity publishes cmd/torque (the positive control). Turned off with the
one variable, the same anonymous session publishes: the check can fail."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from reliability_harness import ROBOT, Processes, client_bus, free_port, valid_samples, wait_port

import schemas as s
from screwrail.bus import ZenohBus, ZenohSettings
from screwrail.runtime.access_control import ACCESS_CONTROL_VARIABLE
from screwrail.runtime.compose import services
from screwrail.runtime.launcher import run_credentials

TORQUE_KEY = f"screwrail/{ROBOT}/cmd/torque"
DEADLINE_S = 60.0


def _router(procs: Processes, variables: dict[str, str]) -> str:
    """The compose router service as `screwrail up` runs it (its command and environment)."""
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    router = next(sv for sv in services(variables | {"ZENOH_LISTEN": ep}) if sv.name == "router")
    procs.spawn("router", list(router.command[1:]), env=dict(router.environment))
    wait_port(port, proc=procs.proc("router"))
    return ep


def _torque(seq: int) -> s.Message:
    return valid_samples()[s.TorqueCommand].model_copy(update={"seq": seq})


def _arrives(publisher: ZenohBus, reader_seqs: set[int], lock: threading.Lock,
             base: int) -> bool:
    """Publish torque commands from `publisher` until one reaches the reader (True) or the
    deadline passes (False)."""
    deadline = time.monotonic() + DEADLINE_S
    k = 0
    while time.monotonic() < deadline:
        publisher.publish(TORQUE_KEY, _torque(base + k))
        k += 1
        time.sleep(0.1)
        with lock:
            if any(base <= q < base + k for q in reader_seqs):
                return True
    return False


def _reader(ep: str, config: str) -> tuple[ZenohBus, set[int], threading.Lock]:
    got: set[int] = set()
    lock = threading.Lock()
    bus = client_bus(ep, config)

    def on_msg(key: str, msg: s.Message) -> None:
        with lock:
            got.add(msg.seq)

    bus.subscribe(TORQUE_KEY, on_msg)
    return bus, got, lock


def _only_the_second_publishes_torque(procs: Processes, ep: str, refused: str, allowed: str,
                                      got: set[int], lock: threading.Lock, who: str) -> None:
    """`refused`'s identity publishes 20 torque commands (seq < 1000), then `allowed`'s
    publishes until one arrives: only the allowed ones may reach the reader."""
    with client_bus(ep, refused) as rogue:
        for k in range(20):
            rogue.publish(TORQUE_KEY, _torque(k))
        with client_bus(ep, allowed) as permitted:
            assert _arrives(permitted, got, lock, 1000), procs.log("router")
    with lock:
        assert not {q for q in got if q < 1000}, f"a {who} torque command got through"


@pytest.mark.slow
def test_by_default_only_the_controller_identity_publishes_torque(
    procs: Processes, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(ACCESS_CONTROL_VARIABLE, raising=False)
    variables = run_credentials()
    ep = _router(procs, variables)
    reader, got, lock = _reader(ep, variables["ZENOH_CONFIG_TELEMETRY"])
    try:
        # no credentials: refused when it connects, so it cannot publish at all
        with pytest.raises(ConnectionError):
            ZenohBus(ZenohSettings(connect=(ep,), connect_timeout_s=2.0))
        # another service's identity connects but its torque commands are dropped; the
        # controller's, published after them on the same key, arrive
        _only_the_second_publishes_torque(procs, ep, variables["ZENOH_CONFIG_RESHAPER"],
                                          variables["ZENOH_CONFIG_CONTROLLER"], got, lock,
                                          "reshaper")
    finally:
        reader.close()


@pytest.mark.slow
def test_turned_off_an_anonymous_session_publishes_torque(
    procs: Processes, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv(ACCESS_CONTROL_VARIABLE, "off")
    variables = run_credentials()
    ep = _router(procs, variables)
    reader, got, lock = _reader(ep, variables["ZENOH_CONFIG_TELEMETRY"])
    try:
        with client_bus(ep) as anonymous:
            assert _arrives(anonymous, got, lock, 0), procs.log("router")
    finally:
        reader.close()


@pytest.mark.slow
def test_the_real_time_grouping_identity_publishes_torque_and_the_simulator_alone_cannot(
    procs: Processes, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The co-located grouping's process (the controller's stage in the simulator's loop)
    logs in as ``simulator_controller`` and may publish the controller's keys; the split
    stack's simulator identity still may not publish torque."""
    monkeypatch.delenv(ACCESS_CONTROL_VARIABLE, raising=False)
    variables = run_credentials()
    ep = _router(procs, variables)
    reader, got, lock = _reader(ep, variables["ZENOH_CONFIG_TELEMETRY"])
    try:
        _only_the_second_publishes_torque(procs, ep, variables["ZENOH_CONFIG_SIMULATOR"],
                                          variables["ZENOH_CONFIG_SIMULATOR_CONTROLLER"], got,
                                          lock, "simulator")
    finally:
        reader.close()
