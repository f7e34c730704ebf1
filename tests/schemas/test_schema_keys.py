"""The key table: complete, consistent, valid Zenoh key expressions, round-trippable."""

from __future__ import annotations

import pytest
import zenoh

import schemas as s
from schemas.keys import ANY_SERVICE, SERVICES

ROBOT = "indy7"

EXPECTED_SUFFIXES = {
    "state/joint": s.JointState,
    "state/wrench": s.Wrench,
    "state/tcp": s.TcpState,
    "cmd/torque": s.TorqueCommand,
    "operator/command": s.OperatorCommand,
    "operator/haptic": s.HapticFeedback,
    "reshaper/setpoint": s.Setpoint,
    "identifier/constraint": s.ConstraintEstimate,
    "controller/mode": s.ControllerMode,
    "events/safety": s.SafetyEvent,
    "sim/ground_truth": s.SimGroundTruth,
    "stats/{service}": s.NodeStats,
}


def test_table_is_the_expected_dataflow():
    assert {k.suffix: k.message for k in s.KEYS} == EXPECTED_SUFFIXES
    assert sorted(s.type_name(k.message) for k in s.KEYS) == sorted(
        s.type_name(c) for c in s.MESSAGE_TYPES
    )


def test_publishers_and_subscribers_are_known_services():
    for spec in s.KEYS:
        assert spec.publishers, spec.suffix
        for who in spec.publishers:
            assert who in SERVICES or (who == ANY_SERVICE and spec.per_service), who
        for who in spec.subscribers:
            assert who in SERVICES, who
        assert spec.rate


def test_realtime_keys_are_the_1khz_motion_path():
    fast = {k.message for k in s.KEYS if k.realtime}
    assert fast == {s.JointState, s.Wrench, s.TcpState, s.TorqueCommand}
    assert all(k.rate == "1 kHz" for k in s.KEYS if k.realtime)


def test_torque_commands_only_from_the_controller():
    assert s.spec_for(s.TorqueCommand).publishers == ("controller",)
    assert s.resolve(s.key_for(s.TorqueCommand, ROBOT)).publishers == ("controller",)


@pytest.mark.parametrize("spec", s.KEYS, ids=lambda k: k.suffix)
def test_key_for_and_resolve_round_trip(spec):
    service = "identifier" if spec.per_service else None
    key = s.key_for(spec.message, ROBOT, service)
    zenoh.KeyExpr(key)  # a valid Zenoh key expression (raises otherwise)
    resolved = s.resolve(key)
    assert (resolved.spec, resolved.robot, resolved.service) == (spec, ROBOT, service)
    assert s.message_type_for(key) is spec.message
    if spec.per_service:
        assert resolved.publishers == ("identifier",)
    sub = zenoh.KeyExpr(s.subscription_for(spec.message))
    assert sub.includes(zenoh.KeyExpr(key))
    assert zenoh.KeyExpr(s.subscription_for(spec.message, ROBOT)).includes(zenoh.KeyExpr(key))
    assert not zenoh.KeyExpr(s.subscription_for(spec.message, "other")).intersects(
        zenoh.KeyExpr(key)
    )
    assert zenoh.KeyExpr(s.all_keys_for(ROBOT)).includes(zenoh.KeyExpr(key))


def test_subscriptions_do_not_overlap():
    subs = [zenoh.KeyExpr(s.subscription_for(k.message)) for k in s.KEYS]
    for i, a in enumerate(subs):
        for b in subs[i + 1 :]:
            assert not a.intersects(b), (a, b)


def test_concrete_keys():
    assert s.key_for(s.JointState, "indy7") == "screwrail/indy7/state/joint"
    assert s.key_for(s.NodeStats, "r-2", "operator_bridge") == (
        "screwrail/r-2/stats/operator_bridge"
    )


@pytest.mark.parametrize(
    ("cls", "robot", "service"),
    [
        (s.JointState, "a/b", None),
        (s.JointState, "*", None),
        (s.JointState, "", None),
        (s.JointState, "indy7", "controller"),
        (s.NodeStats, "indy7", None),
        (s.NodeStats, "indy7", "**"),
        (s.NodeStats, "indy7", "Controller"),
    ],
)
def test_key_for_rejects_bad_parts(cls, robot, service):
    with pytest.raises(s.UnknownKeyError):
        s.key_for(cls, robot, service)


def test_message_without_a_key():
    with pytest.raises(s.UnknownKeyError, match="no key"):
        s.spec_for(s.Message)
