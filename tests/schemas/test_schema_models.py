"""Round trips and model basics for every message type."""

from __future__ import annotations

import json

import numpy as np
import pydantic
import pytest

import schemas as s

ROBOT = "indy7"


def test_samples_cover_every_message_type(samples):
    assert set(samples) == set(s.MESSAGE_TYPES)


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_round_trip_is_exact(cls, samples, key_for_msg):
    msg = samples[cls]
    payload = s.encode(msg)
    back = s.decode(key_for_msg(msg), payload)
    assert type(back) is cls
    assert back == msg
    assert s.encode(back) == payload


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_round_trip_over_many_random_values(cls, make_samples):
    for seed in range(20):
        msg = make_samples(seed)[cls]
        assert s.decode_as(cls, s.encode(msg)) == msg


@pytest.mark.parametrize("cls", s.MESSAGE_TYPES, ids=s.type_name)
def test_wire_header(cls, samples):
    wire = json.loads(s.encode(samples[cls]))
    assert wire["type"] == s.type_name(cls)
    assert wire["schema_version"] == s.SCHEMA_VERSION == 1
    assert isinstance(wire["seq"], int) and isinstance(wire["stamp"], float)


def test_type_names_are_unique_and_lookup_works():
    names = [s.type_name(c) for c in s.MESSAGE_TYPES]
    assert len(set(names)) == len(names) == 12
    for cls in s.MESSAGE_TYPES:
        assert s.message_class(s.type_name(cls)) is cls
    with pytest.raises(KeyError, match="known"):
        s.message_class("nope")


def test_numpy_inputs_become_plain_float_tuples():
    raw: dict[str, object] = {"seq": np.int64(3), "stamp": np.float64(0.25),
                              "tau": np.arange(6.0), "answers_state_seq": 2}
    msg = s.TorqueCommand.model_validate(raw)
    assert msg.tau == (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    assert all(type(x) is float for x in msg.tau)
    assert s.decode_as(s.TorqueCommand, s.encode(msg)) == msg
    typed = s.TorqueCommand(seq=3, stamp=0.25, tau=s.vec(np.arange(6.0)), answers_state_seq=2)
    assert typed == msg
    pose = s.Pose.from_pq(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    assert pose.quaternion_xyzw == (0.0, 0.0, 0.0, 1.0)


def test_messages_are_frozen(samples):
    msg = samples[s.JointState]
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        msg.seq = 5  # type: ignore[misc]


def test_python_construction_validates_too():
    with pytest.raises(pydantic.ValidationError, match="finite"):
        s.Wrench(seq=0, stamp=0.0, force=(0.0, float("nan"), 0.0), torque=(0, 0, 0), state_seq=0)
    with pytest.raises(pydantic.ValidationError, match="Extra inputs"):
        s.Wrench(seq=0, stamp=0.0, force=(0, 0, 0), torque=(0, 0, 0), state_seq=0,
                 frame="x")  # type: ignore[call-arg]


def test_stats_service_must_match_key(samples):
    msg = samples[s.NodeStats]
    other_key = s.key_for(s.NodeStats, ROBOT, "reshaper")
    with pytest.raises(s.InvalidFieldError, match="service") as info:
        s.decode(other_key, s.encode(msg))
    assert info.value.field == "service"


def test_decode_as_checks_the_key(samples):
    msg = samples[s.Wrench]
    payload = s.encode(msg)
    wrench_key = s.key_for(s.Wrench, ROBOT)
    assert s.decode_as(s.Wrench, payload, key=wrench_key) == msg
    with pytest.raises(s.WrongTypeError) as info:
        s.decode_as(s.JointState, payload, key=wrench_key)
    assert info.value.reason == "wrong_key"
    stats = samples[s.NodeStats]
    with pytest.raises(s.InvalidFieldError, match="service"):
        s.decode_as(s.NodeStats, s.encode(stats), key=s.key_for(s.NodeStats, ROBOT, "reshaper"))
