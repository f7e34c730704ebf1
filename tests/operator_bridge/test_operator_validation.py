"""Frame parsing/validation: every malformed input -> a Rejection with a stable reason."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from services.operator_bridge import validation as v
from services.operator_bridge.protocol import Buttons, DeviceFrame, encode_frame
from services.operator_bridge.validation import FrameValidator, Rejection, parse_frame_line


def good(**over: object) -> dict:
    obj: dict = {
        "type": "frame",
        "version": 1,
        "seq": 3,
        "t": 12.5,
        "pos": [0.1, -0.2, 1.3],
        "quat": [0.0, 0.0, 0.0, 1.0],
        "buttons": {"enable": True, "clutch": False, "identify": False, "constrain": False},
    }
    obj.update(over)
    return obj


def line(obj: object) -> bytes:
    return json.dumps(obj).encode()


def test_valid_frame_round_trips_through_encoder() -> None:
    q = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    f = DeviceFrame(7, 1.25, (0.1, 0.2, 0.3), q, Buttons(enable=True))
    out = parse_frame_line(encode_frame(f).rstrip(b"\n"))
    assert out == f


def test_near_unit_quaternion_is_accepted_and_normalised() -> None:
    out = parse_frame_line(line(good(quat=[0.0, 0.0, 0.0, 1.0005])))
    assert isinstance(out, DeviceFrame)
    assert out.quat_xyzw[3] == 1.0


def test_extra_fields_are_ignored() -> None:
    assert isinstance(parse_frame_line(line(good(device="vive", extra=[1, 2]))), DeviceFrame)


BUTTONS_MISSING_CLUTCH = {"enable": True, "identify": False, "constrain": False}


@pytest.mark.parametrize(
    ("raw", "reason"),
    [
        (b"x" * 1025, v.LINE_TOO_LONG),
        (b"\xff\xfe{}", v.NOT_UTF8),
        (b'{"type": "frame",', v.BAD_JSON),
        (b"[" * 1000, v.BAD_JSON),
        (b"[1, 2, 3]", v.NOT_OBJECT),
        (b"42", v.NOT_OBJECT),
        (line({k: x for k, x in good().items() if k != "type"}), v.MISSING_FIELD),
        (line({k: x for k, x in good().items() if k != "quat"}), v.MISSING_FIELD),
        (line(good(buttons=BUTTONS_MISSING_CLUTCH)), v.MISSING_FIELD),
        (line(good(type="pose")), v.UNKNOWN_TYPE),
        (line(good(type="hello")), v.UNKNOWN_TYPE),
        (line(good(version=2)), v.UNSUPPORTED_VERSION),
        (line(good(version=True)), v.UNSUPPORTED_VERSION),
        (line(good(version="1")), v.UNSUPPORTED_VERSION),
        (line(good(seq=1.5)), v.BAD_FIELD),
        (line(good(seq=True)), v.BAD_FIELD),
        (line(good(seq=-1)), v.OUT_OF_RANGE),
        (line(good(seq=2**64)), v.OUT_OF_RANGE),
        (line(good(t="now")), v.BAD_FIELD),
        (line(good(pos=[0.0, 0.0])), v.BAD_FIELD),
        (line(good(pos={"x": 0})), v.BAD_FIELD),
        (line(good(pos=[0.0, True, 0.0])), v.BAD_FIELD),
        (line(good(buttons=[True, False])), v.BAD_FIELD),
        (line(good(buttons={**BUTTONS_MISSING_CLUTCH, "clutch": 1})), v.BAD_FIELD),
        (b'{"type":"frame","version":1,"seq":1,"t":NaN,"pos":[0,0,0],"quat":[0,0,0,1],'
         b'"buttons":{"enable":true,"clutch":false,"identify":false,"constrain":false}}',
         v.NON_FINITE),
        (line(good(pos=[0.0, float("inf"), 0.0])), v.NON_FINITE),
        (line(good(quat=[float("nan"), 0.0, 0.0, 1.0])), v.NON_FINITE),
        (line(good(t=1e999)), v.NON_FINITE),
        (line(good(t=10**400)), v.OUT_OF_RANGE),
        (line(good(pos=[11.0, 0.0, 0.0])), v.OUT_OF_RANGE),
        (line(good(quat=[0.0, 0.0, 0.0, 0.0])), v.NON_UNIT_QUATERNION),
        (line(good(quat=[0.0, 0.0, 0.5, 0.5])), v.NON_UNIT_QUATERNION),
        (line(good(quat=[1.0, 1.0, 1.0, 1.0])), v.NON_UNIT_QUATERNION),
    ],
)
def test_malformed_lines_are_rejected_with_stable_reason(raw: bytes, reason: str) -> None:
    out = parse_frame_line(raw)
    assert isinstance(out, Rejection), out
    assert out.reason == reason, out
    assert out.reason in v.REJECTION_REASONS
    assert out.detail


def test_rejection_carries_seq_hint_when_decodable() -> None:
    out = parse_frame_line(line(good(seq=9, quat=[0, 0, 0, 2])))
    assert isinstance(out, Rejection) and out.seq == 9


def test_validator_rejects_time_and_seq_going_backwards_and_counts() -> None:
    val = FrameValidator()
    assert isinstance(val.check(line(good(seq=1, t=1.0))), DeviceFrame)
    r1 = val.check(line(good(seq=2, t=0.5)))
    r2 = val.check(line(good(seq=3, t=1.0)))  # equal time is not progress either
    r3 = val.check(line(good(seq=1, t=2.0)))
    assert isinstance(r1, Rejection) and r1.reason == v.TIME_BACKWARDS
    assert isinstance(r2, Rejection) and r2.reason == v.TIME_BACKWARDS
    assert isinstance(r3, Rejection) and r3.reason == v.SEQ_NOT_INCREASING
    # rejected frames did not advance the state: seq 2 at t 1.1 is fine, then a gap
    assert isinstance(val.check(line(good(seq=2, t=1.1))), DeviceFrame)
    assert isinstance(val.check(line(good(seq=5, t=1.2))), DeviceFrame)
    assert val.accepted == 3 and val.seq_gaps == 1
    assert dict(val.rejected) == {v.TIME_BACKWARDS: 2, v.SEQ_NOT_INCREASING: 1}
    val.reset()  # new connection: history forgotten, counters kept
    assert isinstance(val.check(line(good(seq=0, t=0.0))), DeviceFrame)
    assert sum(val.rejected.values()) == 3


def test_random_bytes_never_raise_and_are_rejected() -> None:
    rng = np.random.default_rng(20261212)
    val = FrameValidator()
    for _ in range(3000):
        raw = rng.integers(0, 256, size=int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        out = val.check(raw)
        assert isinstance(out, Rejection)
        assert out.reason in v.REJECTION_REASONS
    assert sum(val.rejected.values()) == 3000 and val.accepted == 0
