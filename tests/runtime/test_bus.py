"""The bus: in-memory semantics, key expressions, rejection counting, real Zenoh on loopback."""

from __future__ import annotations

import json
import threading
import time

import pytest

from schemas import (
    ConstraintEstimate,
    JointState,
    Message,
    Pose,
    TorqueCommand,
    Uncertainty,
    UnknownKeyError,
    encode,
    key_for,
)
from screwrail.bus import InMemoryBus, ZenohBus, key_matches

ROBOT = "r1"
JS_KEY = key_for(JointState, ROBOT)
TAU_KEY = key_for(TorqueCommand, ROBOT)


def joint_state(seq: int, q0: float = 0.1) -> JointState:
    return JointState(
        seq=seq,
        stamp=seq * 1e-3,
        q=(q0, -0.2, 0.3, 1.0 / 3.0, 1e-17, 2.5),
        dq=(0.0,) * 6,
        tau_measured=(0.0,) * 6,
        status="ok",
        sim_step=seq,
    )


@pytest.mark.parametrize(
    ("expr", "key", "want"),
    [
        ("a/b/c", "a/b/c", True),
        ("a/*/c", "a/b/c", True),
        ("a/*", "a/b/c", False),
        ("a/**", "a/b/c", True),
        ("a/**", "a", True),
        ("a/**/c", "a/c", True),
        ("a/**/c", "a/x/y/c", True),
        ("a/**/c", "a/x/y/d", False),
        ("screwrail/*/stats/*", "screwrail/r1/stats/controller", True),
    ],
)
def test_key_matches(expr: str, key: str, want: bool) -> None:
    assert key_matches(expr, key) is want


def test_in_memory_round_trip_is_exact_and_filtered_by_key() -> None:
    got: list[tuple[str, Message]] = []
    with InMemoryBus() as bus:
        bus.subscribe(f"screwrail/{ROBOT}/state/*", lambda k, m: got.append((k, m)))
        sent = joint_state(3)
        bus.publish(JS_KEY, sent)
        bus.publish(TAU_KEY, TorqueCommand(seq=0, stamp=0.0, tau=(1.0,) * 6, answers_state_seq=3))
    assert got == [(JS_KEY, sent)]  # float fields bit-identical after the JSON round trip


def test_rejections_are_counted_by_reason_and_never_delivered() -> None:
    got: list[Message] = []
    bus = InMemoryBus()
    bus.subscribe(JS_KEY, lambda k, m: got.append(m))
    good = json.loads(encode(joint_state(0)))
    bus.publish_raw(JS_KEY, b"\x00\xffgarbage")
    bus.publish_raw(JS_KEY, json.dumps({**good, "schema_version": 99}).encode())
    bus.publish_raw(JS_KEY, json.dumps({**good, "type": "torque_command"}).encode())
    bus.publish_raw(JS_KEY, encode(joint_state(0)).replace(b"0.1,", b"NaN,", 1))
    bus.publish_raw(JS_KEY, encode(TorqueCommand(seq=0, stamp=0, tau=(0.0,) * 6,
                                                 answers_state_seq=0)))
    bus.publish_raw(JS_KEY, b"x" * 70000)
    assert got == []
    rej = bus.stats.rejected()
    assert rej["invalid_json"] == 1
    assert rej["non_finite"] == 1
    assert rej["unknown_version"] == 1
    assert rej["wrong_type"] == 2
    assert rej["too_large"] == 1
    assert bus.stats.get("received") == 6


def test_out_of_range_payloads_are_counted_by_limit_and_never_delivered() -> None:
    """A line component of 1.67e231 once overflowed the codec's unit-line rule and left the
    bus as an OverflowError; every number now has a range and such a payload is counted."""
    got: list[Message] = []
    bus = InMemoryBus()
    key = key_for(ConstraintEstimate, ROBOT)
    bus.subscribe(key, lambda k, m: got.append(m))
    bus.subscribe(JS_KEY, lambda k, m: got.append(m))
    est = ConstraintEstimate(
        seq=0, stamp=0.0, t0=Pose.from_pq((0.5, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)),
        line=(0.1, 0.0, 0.0, 0.0, 0.0, 0.0), lambda_bar=(0.0,) * 6, rho=0.1, kind="prismatic",
        axis=(1.0, 0.0, 0.0), point=None, pitch=None, radius=None,
        uncertainty=Uncertainty(axis_deg=0.5, radius_m=None, pitch_m_per_rad=None),
        med=0.001, samples_used=100, singular_value_ratio=0.01,
    )
    wire = json.loads(encode(est))
    wire["line"][0] = 1.67e231
    bus.publish_raw(key, json.dumps(wire).encode())
    good = json.loads(encode(joint_state(0)))
    bus.publish_raw(JS_KEY, json.dumps({**good, "q": [1e9] + good["q"][1:]}).encode())
    bus.publish(key, est)
    assert got == [est]
    rej = bus.stats.rejected()
    assert rej == {"line_out_of_range": 1, "joint_position_out_of_range": 1}


def joint_vectors(n: int) -> tuple[JointState, TorqueCommand]:
    v = tuple(0.01 * k for k in range(n))
    return (JointState(seq=1, stamp=0.0, q=v, dq=v, tau_measured=v, status="ok", sim_step=1),
            TorqueCommand(seq=1, stamp=0.0, tau=v, answers_state_seq=1))


def test_a_bus_for_a_robot_refuses_another_joint_count() -> None:
    """A bus opened for a 6-joint robot never delivers a 7-joint state or command: counted
    under rejected.wrong_joint_count. One for a 7-joint robot delivers them."""
    got: list[Message] = []
    six = InMemoryBus(joints=6)
    six.subscribe(f"screwrail/{ROBOT}/**", lambda k, m: got.append(m))
    state7, cmd7 = joint_vectors(7)
    six.publish(JS_KEY, state7)
    six.publish(TAU_KEY, cmd7)
    six.publish(JS_KEY, joint_state(2))
    assert [m.seq for m in got] == [2]
    assert six.stats.rejected() == {"wrong_joint_count": 2}
    seven = InMemoryBus(joints=7)
    seven.subscribe(f"screwrail/{ROBOT}/**", lambda k, m: got.append(m))
    seven.publish(JS_KEY, state7)
    seven.publish(TAU_KEY, cmd7)
    seven.publish(JS_KEY, joint_state(3))
    assert got[1:] == [state7, cmd7]
    assert seven.stats.rejected() == {"wrong_joint_count": 1}


@pytest.mark.parametrize("bad", [0, 13, True, 6.0])
def test_a_bus_joint_count_is_checked(bad: object) -> None:
    with pytest.raises(ValueError, match="joint count"):
        InMemoryBus(joints=bad)  # type: ignore[arg-type]


def test_a_decoder_defect_is_counted_and_dropped(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fault injection: were the codec to raise anything but a SchemaError, the payload is
    counted under rejected.decoder_error and dropped; the exception never leaves the bus."""
    import screwrail.bus as bus_module

    real = bus_module.decode

    def defective(key: str, payload: bytes, joints: int | None = None) -> Message:
        msg = real(key, payload, joints=joints)
        if msg.seq == 0:
            raise OverflowError("math range error")
        return msg

    monkeypatch.setattr(bus_module, "decode", defective)
    got: list[int] = []
    bus = InMemoryBus()
    bus.subscribe(JS_KEY, lambda k, m: got.append(m.seq))
    bus.publish(JS_KEY, joint_state(0))
    bus.publish(JS_KEY, joint_state(1))
    assert got == [1]
    assert bus.stats.rejected() == {"decoder_error": 1}
    assert bus.stats.get("callback_errors") == 0


def test_callback_error_is_counted_and_later_messages_still_arrive() -> None:
    got: list[int] = []

    def cb(key: str, msg: Message) -> None:
        if msg.seq == 0:
            raise RuntimeError("boom")
        got.append(msg.seq)

    bus = InMemoryBus()
    bus.subscribe(JS_KEY, cb)
    bus.publish(JS_KEY, joint_state(0))
    bus.publish(JS_KEY, joint_state(1))
    assert got == [1]
    assert bus.stats.get("callback_errors") == 1


def test_publish_on_unknown_key_raises() -> None:
    with pytest.raises(UnknownKeyError):
        InMemoryBus().publish("screwrail/r1/nope", joint_state(0))


def test_subscription_close_stops_delivery() -> None:
    got: list[Message] = []
    bus = InMemoryBus()
    sub = bus.subscribe(JS_KEY, lambda k, m: got.append(m))
    bus.publish(JS_KEY, joint_state(0))
    sub.close()
    bus.publish(JS_KEY, joint_state(1))
    assert [m.seq for m in got] == [0]


def test_zenoh_bus_over_a_real_router(router: str) -> None:
    received: list[Message] = []
    done = threading.Event()
    n = 200

    def cb(key: str, msg: Message) -> None:
        received.append(msg)
        if len(received) == n:
            done.set()

    with ZenohBus.connect(router, joints=6) as sub_bus, ZenohBus.connect(router) as pub_bus:
        sub_bus.subscribe(f"screwrail/{ROBOT}/**", cb)
        # wait (bounded) until the subscription has propagated through the router
        deadline = time.monotonic() + 10
        while not received and time.monotonic() < deadline:
            pub_bus.publish(JS_KEY, joint_state(0))
            time.sleep(0.05)
        assert received, "no sample through the router within 10 s"
        received.clear()
        pub_bus.publish_raw(JS_KEY, b"not json")
        pub_bus.publish(JS_KEY, joint_vectors(7)[0])  # the subscriber's robot has 6 joints
        sent = [joint_state(i, q0=0.1 + i * 1e-9) for i in range(n)]
        for m in sent:
            pub_bus.publish(JS_KEY, m)
        assert done.wait(20), f"received {len(received)} of {n}"
        assert received == sent  # ordered, lossless, bit-identical
        assert sub_bus.stats.get("rejected.invalid_json") == 1
        assert sub_bus.stats.get("rejected.wrong_joint_count") == 1


def test_a_node_bus_is_opened_for_its_robots_joint_count() -> None:
    """NodeConfig's default joint count is the default robot model's (indy7: 6)."""
    from robots.registry import DEFAULT_ROBOT, sidecar
    from screwrail.runtime.config import DEFAULT_JOINTS, NodeConfig

    assert NodeConfig("controller").joints == DEFAULT_JOINTS == sidecar(DEFAULT_ROBOT).n_joints
