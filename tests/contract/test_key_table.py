"""The key table (schemas/keys.py) lists the driver ("simulator") where the contract needs it."""

from __future__ import annotations

from schemas import ControllerMode, JointState, SafetyEvent, TorqueCommand, Wrench, spec_for


def test_driver_publishes_state_and_events() -> None:
    for cls in (JointState, Wrench, SafetyEvent):
        assert "simulator" in spec_for(cls).publishers, spec_for(cls)


def test_driver_subscribes_to_torque_commands() -> None:
    assert "simulator" in spec_for(TorqueCommand).subscribers


def test_driver_listed_as_subscriber_of_controller_mode() -> None:
    """Contract, safety item 4: the driver accepts re-enables on controller/mode, and the
    key table must list it as a subscriber of that key."""
    spec = spec_for(ControllerMode)
    assert "simulator" in spec.subscribers, (
        f"schemas/keys.py: controller/mode subscribers are {spec.subscribers}; the driver "
        "('simulator') is missing")
