"""Every class of invalid input raises the right SchemaError subclass, naming the field."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

import schemas as s
from schemas.codec import MAX_PAYLOAD_BYTES

ROBOT = "indy7"


def wire(msg: s.Message) -> dict[str, Any]:
    return json.loads(s.encode(msg))


def dumps(d: dict[str, Any]) -> bytes:
    return json.dumps(d, allow_nan=True).encode()


def reject(cls: type[s.Message], payload: bytes, error: type[s.SchemaError]) -> s.SchemaError:
    key = s.key_for(cls, ROBOT, "controller" if cls is s.NodeStats else None)
    with pytest.raises(error) as info:
        s.decode(key, payload)
    err = info.value
    assert isinstance(err, s.SchemaError)
    assert err.key == key and key in str(err)
    assert err.message_type == s.type_name(cls)
    assert err.reason and err.reason in str(err)
    return err


# (message type, path to a float inside the wire dict)
FLOAT_SITES = [
    (s.JointState, ("q", 0)),
    (s.JointState, ("tau_measured", 5)),
    (s.JointState, ("stamp",)),
    (s.Wrench, ("force", 2)),
    (s.TcpState, ("pose", "position", 1)),
    (s.TcpState, ("twist", 4)),
    (s.OperatorCommand, ("pose", "quaternion_xyzw", 3)),
    (s.Setpoint, ("lambda_des", 0)),
    (s.Setpoint, ("alpha",)),
    (s.ConstraintEstimate, ("rho",)),
    (s.ConstraintEstimate, ("uncertainty", "axis_deg")),
    (s.SafetyEvent, ("values", "force_norm_N")),
    (s.SimGroundTruth, ("fixture_q", "slide")),
    (s.HapticFeedback, ("strength",)),
]


def field_name(path: tuple[str | int, ...]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def put(d: Any, path: tuple[str | int, ...], value: Any) -> None:
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(("cls", "path"), FLOAT_SITES, ids=lambda x: str(x))
def test_non_finite_rejected_and_named(cls, path, bad, samples):
    d = wire(samples[cls])
    put(d, path, bad)
    err = reject(cls, dumps(d), s.InvalidFieldError)
    assert err.reason == "non_finite"
    assert err.field == field_name(path)
    assert field_name(path) in str(err)


VECTOR_FIELDS = [
    (s.Wrench, ("torque",), 3),
    (s.TcpState, ("twist",), 6),
    (s.TcpState, ("pose", "position"), 3),
    (s.Setpoint, ("t0", "quaternion_xyzw"), 4),
    (s.ConstraintEstimate, ("line",), 6),
    (s.ConstraintEstimate, ("point",), 3),
]


@pytest.mark.parametrize("delta", [-1, +1, -100])
@pytest.mark.parametrize(("cls", "path", "n"), VECTOR_FIELDS, ids=lambda x: str(x))
def test_wrong_vector_length_rejected_and_named(cls, path, n, delta, samples):
    d = wire(samples[cls])
    put(d, path, [0.5] * max(0, n + delta))
    err = reject(cls, dumps(d), s.InvalidFieldError)
    assert err.reason == "wrong_length"
    assert err.field == field_name(path)


# ---- joint vectors: n = the robot's joint count ----------------------------------------


def joint_message(cls: type[s.Message], n: int) -> s.Message:
    """A valid message of `cls` (JointState or TorqueCommand) with n joints."""
    v = tuple(0.1 * (k + 1) for k in range(n))
    if cls is s.JointState:
        return s.JointState(seq=4, stamp=1.0, q=v, dq=v, tau_measured=v, status="ok",
                            sim_step=4)
    return s.TorqueCommand(seq=4, stamp=1.0, tau=v, answers_state_seq=3)


JOINT_TYPES = [s.JointState, s.TorqueCommand]


@pytest.mark.parametrize("cls", JOINT_TYPES, ids=s.type_name)
def test_joint_fields_are_the_key_tables(cls):
    fields = s.spec_for(cls).joints
    assert s.joint_fields(cls) == fields
    assert fields == (("q", "dq", "tau_measured") if cls is s.JointState else ("tau",))
    assert all(s.joint_fields(c) == () for c in s.MESSAGE_TYPES if c not in JOINT_TYPES)


@pytest.mark.parametrize("n", range(1, s.MAX_JOINTS + 1))
@pytest.mark.parametrize("cls", JOINT_TYPES, ids=s.type_name)
def test_any_joint_count_up_to_the_bound_round_trips(cls, n):
    msg = joint_message(cls, n)
    key = s.key_for(cls, ROBOT)
    assert s.decode(key, s.encode(msg)) == msg
    assert s.decode(key, s.encode(msg), joints=n) == msg
    assert s.decode_as(cls, s.encode(msg), key=key, joints=n) == msg


@pytest.mark.parametrize("n", [0, s.MAX_JOINTS + 1])
@pytest.mark.parametrize("cls", JOINT_TYPES, ids=s.type_name)
def test_joint_count_outside_the_bound_rejected(cls, n):
    d = wire(joint_message(cls, 6))
    for name in s.spec_for(cls).joints:
        d[name] = [0.5] * n
    err = reject(cls, dumps(d), s.InvalidFieldError)
    assert err.reason == "wrong_length"
    assert err.field == s.spec_for(cls).joints[0]


@pytest.mark.parametrize("n", [5, 7, 1, s.MAX_JOINTS])
@pytest.mark.parametrize("cls", JOINT_TYPES, ids=s.type_name)
def test_other_joint_count_than_the_robots_refused(cls, n):
    """A receiver serving a 6-joint robot refuses n != 6, naming both counts."""
    key = s.key_for(cls, ROBOT)
    payload = s.encode(joint_message(cls, n))
    for decoded in (lambda: s.decode(key, payload, joints=6),
                    lambda: s.decode_as(cls, payload, key=key, joints=6),
                    lambda: s.decode_as(cls, payload, joints=6)):
        with pytest.raises(s.InvalidFieldError) as info:
            decoded()
        err = info.value
        assert err.reason == "wrong_joint_count"
        assert err.field == s.spec_for(cls).joints[0]
        assert f"{n} joints" in str(err) and "has 6" in str(err)


@pytest.mark.parametrize("delta", [-1, +1])
@pytest.mark.parametrize("name", ["q", "dq", "tau_measured"])
def test_joint_fields_of_different_lengths_rejected_and_named(name, delta):
    d = wire(joint_message(s.JointState, 6))
    d[name] = [0.5] * (6 + delta)
    err = reject(s.JointState, dumps(d), s.InvalidFieldError)
    assert err.reason == "wrong_length"
    assert err.field == name
    assert f"{6 + delta} values" in str(err)


@pytest.mark.parametrize("scale", [1 + 2e-6, 1 - 2e-6, 0.0, 2.0])
@pytest.mark.parametrize(
    ("cls", "path"),
    [
        (s.TcpState, ("pose",)),
        (s.OperatorCommand, ("pose",)),
        (s.Setpoint, ("pose_des",)),
        (s.ConstraintEstimate, ("t0",)),
        (s.SimGroundTruth, ("tcp_pose",)),
    ],
)
def test_non_unit_quaternion_rejected_and_named(cls, path, scale, samples):
    d = wire(samples[cls])
    qpath = (*path, "quaternion_xyzw")
    q = d
    for p in qpath:
        q = q[p]
    put(d, qpath, [c * scale for c in q])
    err = reject(cls, dumps(d), s.InvalidFieldError)
    assert err.reason == "non_unit_quaternion"
    assert err.field == field_name(qpath)


@pytest.mark.parametrize("scale", [1 + 5e-7, 1 - 5e-7])
def test_quaternion_within_tolerance_accepted(scale, samples):
    d = wire(samples[s.TcpState])
    d["pose"]["quaternion_xyzw"] = [c * scale for c in d["pose"]["quaternion_xyzw"]]
    msg = s.decode(s.key_for(s.TcpState, ROBOT), dumps(d))
    assert isinstance(msg, s.TcpState)


@pytest.mark.parametrize("version", [0, 2, -1, 10**6, "1", 1.0, True, None, [1]])
@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_unknown_version_rejected(cls, version, samples):
    d = wire(samples[cls])
    d["schema_version"] = version
    err = reject(cls, dumps(d), s.UnknownVersionError)
    assert err.field == "schema_version" and "schema_version" in str(err)


def test_unknown_version_wins_over_other_errors(samples):
    d = wire(samples[s.JointState])
    d["schema_version"] = 2
    d["q"] = [1.0]
    d["new_field_of_v2"] = 1
    reject(s.JointState, dumps(d), s.UnknownVersionError)


@pytest.mark.parametrize("field", ["schema_version", "type"])
def test_header_required_on_the_wire(field, samples):
    d = wire(samples[s.Wrench])
    del d[field]
    err = reject(s.Wrench, dumps(d), s.SchemaError)
    assert err.reason == "missing_field" and err.field == field


@pytest.mark.parametrize("key_cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_valid_message_of_another_type_is_wrong_type(key_cls, samples):
    for other_cls, other in samples.items():
        if other_cls is key_cls:
            continue
        err = reject(key_cls, s.encode(other), s.WrongTypeError)
        assert err.field == "type"
        assert repr(s.type_name(other_cls)) in str(err)


def test_unknown_type_string_is_wrong_type(samples):
    d = wire(samples[s.JointState])
    d["type"] = "joint_state_v2"
    reject(s.JointState, dumps(d), s.WrongTypeError)


@pytest.mark.parametrize(
    "payload",
    [b"", b"\x00\x01\x02", b"\xff\xfe{}", b"{", b'{"type": "joint_state"', b"not json", b"nan",
     b'{"a":1}{"b":2}', "{\"type\": \"\udc80\"}".encode("utf-8", "surrogatepass")],
)
def test_garbage_bytes_are_decode_errors(payload):
    err = reject(s.JointState, payload, s.DecodeError)
    assert err.reason == "invalid_json"


@pytest.mark.parametrize("payload", [b"[]", b"1", b'"joint_state"', b"null", b"true"])
def test_non_object_json_is_decode_error(payload):
    err = reject(s.JointState, payload, s.DecodeError)
    assert err.reason == "not_an_object"


def test_non_bytes_payload_is_decode_error():
    with pytest.raises(s.DecodeError) as info:
        s.decode(s.key_for(s.JointState, ROBOT), "a str")  # type: ignore[arg-type]
    assert info.value.reason == "not_bytes"


def test_memoryview_and_bytearray_payloads_decode(samples):
    payload = s.encode(samples[s.JointState])
    key = s.key_for(s.JointState, ROBOT)
    assert s.decode(key, memoryview(payload)) == s.decode(key, bytearray(payload))


def test_oversized_payload_rejected_unread(samples):
    d = wire(samples[s.SafetyEvent])
    d["detail"] = "x" * MAX_PAYLOAD_BYTES
    err = reject(s.SafetyEvent, dumps(d), s.PayloadTooLargeError)
    assert str(MAX_PAYLOAD_BYTES) in str(err)
    # Garbage is not even parsed when it is too large.
    reject(s.SafetyEvent, b"\xff" * (MAX_PAYLOAD_BYTES + 1), s.PayloadTooLargeError)


def test_payload_at_the_limit_is_parsed(samples):
    d = wire(samples[s.JointState])
    payload = dumps(d)
    padded = payload[:-1] + b" " * (MAX_PAYLOAD_BYTES - len(payload)) + b"}"
    assert len(padded) == MAX_PAYLOAD_BYTES
    assert s.decode(s.key_for(s.JointState, ROBOT), padded) == samples[s.JointState]


def test_encode_refuses_oversized_messages():
    msg = s.SafetyEvent(seq=0, stamp=0.0, kind="fault", source="controller",
                        detail="x" * 1000, values={f"v{i}": 1.0 for i in range(32)})
    assert len(s.encode(msg)) < MAX_PAYLOAD_BYTES  # the models' own limits keep it small
    big = s.NodeStats.model_construct(
        seq=0, stamp=0.0, service="controller", counters={f"c{i:07d}": 1 for i in range(10_000)}
    )
    with pytest.raises(s.PayloadTooLargeError):
        s.encode(big)


@pytest.mark.parametrize(
    ("cls", "path", "value", "reason"),
    [
        (s.JointState, ("seq",), -1, "invalid_value"),
        (s.JointState, ("seq",), 1.5, "invalid_value"),
        (s.JointState, ("seq",), "3", "invalid_value"),
        (s.JointState, ("stamp",), "0.5", "invalid_value"),
        (s.JointState, ("status",), "running", "invalid_value"),
        (s.JointState, ("q", 2), "0.1", "invalid_value"),
        (s.JointState, ("q", 2), None, "invalid_value"),
        (s.JointState, ("sim_step",), 2**63, "invalid_value"),
        (s.OperatorCommand, ("buttons", "enable"), 1, "invalid_value"),
        (s.OperatorCommand, ("stale",), "false", "invalid_value"),
        (s.HapticFeedback, ("strength",), 1.5, "haptic_strength_out_of_range"),
        (s.ConstraintEstimate, ("kind",), "spherical", "invalid_value"),
        (s.ConstraintEstimate, ("rho",), 0.0, "rho_out_of_range"),
        (s.ControllerMode, ("mode",), "N5", "invalid_value"),
        (s.SafetyEvent, ("kind",), "oops", "invalid_value"),
        (s.NodeStats, ("counters", "late_commands"), -3, "invalid_value"),
    ],
    ids=lambda x: str(x),
)
def test_invalid_values_named(cls, path, value, reason, samples):
    d = wire(samples[cls])
    put(d, path, value)
    err = reject(cls, dumps(d), s.InvalidFieldError)
    assert err.reason == reason
    assert err.field == field_name(path)


def test_missing_and_unexpected_fields_named(samples):
    d = wire(samples[s.TorqueCommand])
    del d["answers_state_seq"]
    err = reject(s.TorqueCommand, dumps(d), s.InvalidFieldError)
    assert (err.reason, err.field) == ("missing_field", "answers_state_seq")
    d = wire(samples[s.TorqueCommand])
    d["gravity_included"] = True
    err = reject(s.TorqueCommand, dumps(d), s.InvalidFieldError)
    assert (err.reason, err.field) == ("unexpected_field", "gravity_included")


def test_bad_mapping_key_named(samples):
    d = wire(samples[s.NodeStats])
    d["counters"]["bad key with spaces"] = 1
    err = reject(s.NodeStats, dumps(d), s.InvalidFieldError)
    assert err.field.startswith("counters")


def test_unknown_keys_rejected(samples):
    payload = s.encode(samples[s.JointState])
    for key in ["screwrail/indy7/state/joints", "other/indy7/state/joint", "screwrail/indy7",
                "screwrail/in dy7/state/joint", "screwrail/indy7/stats/Bad-Name",
                "screwrail/indy7/stats/a/b", ""]:
        with pytest.raises(s.UnknownKeyError) as info:
            s.decode(key, payload)
        assert info.value.reason == "unknown_key"


def test_largest_valid_messages_fit_the_limit():
    names = [f"{i:03d}" + "n" * 61 for i in range(256)]
    stats = s.NodeStats(seq=s.base.SEQ_MAX, stamp=1.2345678901234567e-300, service="c" * 32,
                        counters={n: s.base.SEQ_MAX for n in names})
    event = s.SafetyEvent(seq=0, stamp=0.0, kind="fault", source="controller",
                          detail="\U0001f916" * 1024,
                          values={f"{i:02d}" + "v" * 62: -1.2345678901234567e-300
                                  for i in range(32)})
    for msg in (stats, event):
        payload = s.encode(msg)
        assert len(payload) <= MAX_PAYLOAD_BYTES
        assert s.decode_as(type(msg), payload) == msg
