"""BridgeServer over real loopback sockets: hello, commands, refusal, reconnect, fuzz."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from services.operator_bridge import validation as v
from services.operator_bridge.client import ProtocolClient as LineClient
from services.operator_bridge.mapping import MappingConfig
from services.operator_bridge.protocol import (
    MAX_LINE_BYTES,
    PROTOCOL_VERSION,
    Buttons,
    DeviceFrame,
    HapticFrame,
    Hello,
    Refusal,
    RejectNotice,
    encode_frame,
)
from services.operator_bridge.server import ServerConfig


def fr(seq: int, t: float, x: float = 0.0, **buttons: bool) -> bytes:
    q = (0.0, 0.0, 0.0, 1.0)
    return encode_frame(DeviceFrame(seq, t, (x, 0.0, 1.0), q, Buttons(**buttons)))


def test_default_config_binds_loopback_only() -> None:
    assert ServerConfig().host == "127.0.0.1"


def test_hello_then_frames_become_commands(make_server, T_tcp) -> None:
    server, sink = make_server(MappingConfig(position_scale=0.5, stale_after=5.0))
    client = LineClient(server.address)
    hello = client.recv_message()
    assert isinstance(hello, Hello) and hello.version == PROTOCOL_VERSION
    assert hello.max_line_bytes == MAX_LINE_BYTES and hello.stale_after == 5.0
    for i in range(10):
        client.send_raw(fr(i, 0.02 * i, x=0.01 * i, enable=True))
    sink.wait_for(lambda c: len(c) == 10, "10 commands")
    cmds = sink.snapshot()
    assert [c.seq for c in cmds] == list(range(10))
    assert [c.device_seq for c in cmds] == list(range(10))
    assert all(c.engaged and not c.stale for c in cmds)
    np.testing.assert_allclose(cmds[-1].T_base_tcp[:3, 3], T_tcp[:3, 3] + (0.045, 0, 0))
    assert server.counters().frames_accepted == 10 and server.counters().connections == 1
    client.close()


def test_second_client_is_refused_with_message_first_keeps_working(make_server) -> None:
    server, sink = make_server()
    first = LineClient(server.address)
    assert isinstance(first.recv_message(), Hello)
    first.send_raw(fr(0, 0.0, enable=True))
    second = LineClient(server.address)
    msg = second.recv_message()
    assert isinstance(msg, Refusal) and msg.reason == "busy"
    assert "one client at a time" in msg.message
    assert second.recv_line() is None  # closed after the refusal
    first.send_raw(fr(1, 0.02, enable=True))
    sink.wait_for(lambda c: len(c) == 2, "commands from the first client")
    c = server.counters()
    assert c.refusals == 1 and c.connections == 1
    first.close()


def test_disconnect_goes_stale_and_reconnect_works_without_restart(make_server) -> None:
    server, sink = make_server()
    a = LineClient(server.address)
    a.recv_message()
    a.send_raw(fr(0, 5.0, enable=True) + fr(1, 5.02, x=0.1, enable=True))
    sink.wait_for(lambda c: len(c) == 2, "2 commands")
    a.close()
    sink.wait_for(lambda c: len(c) >= 3, "stale command at disconnect")
    after = sink.snapshot()[2:]
    assert all(x.stale and not x.engaged and x.buttons == Buttons() for x in after)
    sink.wait_for(lambda c: len(c) >= 5, "stale holds continuing without a client")
    b = LineClient(server.address)  # same seq/time numbers again: a new session
    assert isinstance(b.recv_message(), Hello)
    b.send_raw(fr(0, 0.0, enable=True))
    sink.wait_for(lambda c: not c[-1].stale, "command after reconnect")
    last = sink.snapshot()[-1]
    assert last.engaged and last.device_seq == 0
    c = server.counters()
    assert c.connections == 2 and c.disconnects == 1 and c.refusals == 0 and c.rejected == {}
    b.close()


def test_silent_client_goes_stale_and_resumes(make_server) -> None:
    server, sink = make_server(MappingConfig(stale_after=0.1, tcp_pose_max_age=1e9))
    a = LineClient(server.address)
    a.recv_message()
    a.send_raw(fr(0, 0.0, enable=True))
    sink.wait_for(lambda c: any(x.stale for x in c), "a stale command")
    stale = [x for x in sink.snapshot() if x.stale]
    assert all(not x.engaged for x in stale)
    n = len(sink.snapshot())
    a.send_raw(fr(1, 0.02, x=0.2, enable=True))
    sink.wait_for(lambda c: any(x.device_seq == 1 for x in c[n:]), "a fresh command")
    fresh = next(x for x in sink.snapshot()[n:] if x.device_seq == 1)
    assert fresh.engaged and not fresh.stale
    a.close()


def test_silent_client_can_be_taken_over(make_server) -> None:
    server, sink = make_server(takeover_after=0.3)
    a = LineClient(server.address)
    a.recv_message()
    time.sleep(0.5)  # a is silent longer than takeover_after
    b = LineClient(server.address)
    assert isinstance(b.recv_message(), Hello)
    assert a.recv_line() is None  # the old connection was closed
    b.send_raw(fr(0, 0.0, enable=True))
    sink.wait_for(lambda c: len(c) >= 1, "a command from the new client")
    assert server.counters().takeovers == 1
    b.close()
    a.close()


def test_haptic_forwarded_to_client_and_dropped_without_client(make_server, wait_until) -> None:
    server, _ = make_server()
    assert server.send_haptic(0.8, 0.3, "wrench_warning") is False
    a = LineClient(server.address)
    a.recv_message()
    wait_until(lambda: server.client_connected, "client registered")
    assert server.send_haptic(0.8, 0.3, "wrench_warning") is True
    msg = a.recv_message()
    assert isinstance(msg, HapticFrame)
    assert (msg.strength, msg.duration, msg.reason) == (0.8, 0.3, "wrench_warning")
    c = server.counters()
    assert c.haptics_sent == 1 and c.haptics_dropped == 1
    a.close()


def test_callback_error_does_not_kill_the_server(make_server, wait_until) -> None:
    calls: list[int] = []

    def boom(cmd) -> None:
        calls.append(cmd.seq)
        if len(calls) == 1:
            raise RuntimeError("downstream broke")

    server, _ = make_server()
    server._on_command = boom  # replace the sink with a failing callback
    a = LineClient(server.address)
    a.recv_message()
    a.send_raw(fr(0, 0.0) + fr(1, 0.02))
    wait_until(lambda: len(calls) == 2, "two callback calls")
    assert server.counters().callback_errors == 1
    a.close()


def test_reject_notice_sent_to_client(make_server) -> None:
    server, sink = make_server()
    a = LineClient(server.address)
    a.recv_message()
    a.send_raw(b'{"type":"frame","version":7}\n')
    msg = a.recv_message()
    assert isinstance(msg, RejectNotice) and msg.reason == v.UNSUPPORTED_VERSION
    assert msg.count == 1
    assert sink.snapshot() == []
    a.close()


# ---- fuzz -----------------------------------------------------------------------------
def _valid_obj(seq: int, t: float) -> dict:
    return json.loads(fr(seq, t, x=0.001 * seq, enable=True))


def _malformed(rng: np.random.Generator, seq: int, t: float, last: tuple[int, float]):
    """One malformed line and the reason it must get (None: one of the decode reasons)."""
    kind = int(rng.integers(0, 11 if last[0] >= 0 else 9))  # ordering needs a valid frame
    obj = _valid_obj(seq, t)
    if kind == 0:  # random bytes, no newline, not blank
        while True:
            raw = rng.integers(0, 256, size=int(rng.integers(1, 200)), dtype=np.uint8).tobytes()
            raw = raw.replace(b"\n", b"")
            if raw.removesuffix(b"\r").strip():
                return raw, None
    if kind == 1:  # truncated JSON
        full = json.dumps(obj).encode()
        return full[: int(rng.integers(1, len(full) - 1))], v.BAD_JSON
    if kind == 2:  # huge line
        return b"{" + b"9" * int(rng.integers(MAX_LINE_BYTES, 20 * MAX_LINE_BYTES)), v.LINE_TOO_LONG
    if kind == 3:  # NaN / Inf somewhere
        where = ["pos", "quat", "t"][int(rng.integers(0, 3))]
        bad = [math.nan, math.inf, -math.inf][int(rng.integers(0, 3))]
        if where == "t":
            obj["t"] = bad
        else:
            obj[where][int(rng.integers(0, len(obj[where])))] = bad
        return json.dumps(obj).encode(), v.NON_FINITE
    if kind == 4:  # bad quaternion
        q = rng.normal(size=4)
        q *= rng.choice([0.0, 0.5, 0.99, 1.01, 3.0]) / np.linalg.norm(q)
        obj["quat"] = q.tolist()
        return json.dumps(obj).encode(), v.NON_UNIT_QUATERNION
    if kind == 5:  # missing field
        del obj[["type", "version", "seq", "t", "pos", "quat", "buttons"][int(rng.integers(0, 7))]]
        return json.dumps(obj).encode(), v.MISSING_FIELD
    if kind == 6:
        obj["type"] = ["pose", "hello", "", None, 3][int(rng.integers(0, 5))]
        return json.dumps(obj).encode(), v.UNKNOWN_TYPE
    if kind == 7:
        obj["version"] = [0, 2, "1", 1.5, None][int(rng.integers(0, 5))]
        return json.dumps(obj).encode(), v.UNSUPPORTED_VERSION
    if kind == 8:  # wrong shapes / types
        obj["pos"] = [0.0, 0.0] if rng.random() < 0.5 else "here"
        return json.dumps(obj).encode(), v.BAD_FIELD
    if kind == 9:  # time going backwards, seq fine
        obj["t"] = last[1] - float(rng.uniform(0.0, 1.0))
        return json.dumps(obj).encode(), v.TIME_BACKWARDS
    obj["seq"] = last[0] - int(rng.integers(0, 3))  # seq repeated or backwards
    return json.dumps(obj).encode(), v.SEQ_NOT_INCREASING


@pytest.mark.parametrize("seed", [1212, 7, 2026])
def test_fuzz_malformed_frames_server_survives_and_counts(make_server, seed: int) -> None:
    rng = np.random.default_rng(seed)
    server, sink = make_server()
    a = LineClient(server.address)
    a.recv_message()
    expected: dict[str, int] = {}
    decode_failures = 0
    valid_seqs: list[int] = []
    seq, t, last = 0, 0.0, (-1, -1.0)
    stream = bytearray()
    for _ in range(600):
        if rng.random() < 0.25:
            stream += fr(seq, t, x=0.001 * seq, enable=True)
            valid_seqs.append(seq)
            last = (seq, t)
        else:
            raw, reason = _malformed(rng, seq, t, last)
            stream += raw + b"\n"
            if reason is None:
                decode_failures += 1
            else:
                expected[reason] = expected.get(reason, 0) + 1
        seq += 1
        t += 0.02
    stream += b"x" * (1 << 20) + b"\n"  # one 1 MiB line
    expected[v.LINE_TOO_LONG] = expected.get(v.LINE_TOO_LONG, 0) + 1
    # send in random chunks so lines straddle recv() boundaries
    i = 0
    while i < len(stream):
        n = int(rng.integers(1, 4096))
        a.send_raw(bytes(stream[i : i + n]))
        i += n
    a.send_raw(fr(seq, t, enable=True))  # a final valid frame: the server is still serving
    valid_seqs.append(seq)
    sink.wait_for(lambda c: any(x.device_seq == seq for x in c), "the final valid frame")
    c = server.counters()
    n_malformed = 600 - (len(valid_seqs) - 1) + 1
    assert c.rejected_total == n_malformed
    for reason, count in expected.items():
        assert c.rejected.get(reason, 0) == count, (reason, c.rejected)
    decode_reasons = (v.NOT_UTF8, v.BAD_JSON, v.NOT_OBJECT)
    other = sum(n for r, n in c.rejected.items() if r not in expected and r not in decode_reasons)
    assert other == 0, c.rejected
    assert sum(c.rejected.get(r, 0) for r in decode_reasons) == decode_failures + expected.get(
        v.BAD_JSON, 0
    )
    # never motion from a malformed line: exactly the valid frames produced commands
    cmds = sink.snapshot()
    assert [x.device_seq for x in cmds if not x.stale] == valid_seqs
    assert c.frames_accepted == len(valid_seqs)
    # and the bridge still accepts a new connection afterwards
    a.close()
    b = LineClient(server.address)
    assert isinstance(b.recv_message(), Hello)
    b.close()
    print(json.dumps({"seed": seed, "lines": 602, "accepted": c.frames_accepted,
                      "rejected_total": c.rejected_total, "rejected": c.rejected}))
