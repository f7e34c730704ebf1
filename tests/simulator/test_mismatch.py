"""The mismatch model states itself and rejects nonsense."""

from __future__ import annotations

import pytest

from services.simulator.mismatch import DEFAULT, IDEAL, MISMATCHES, ModelMismatch


def test_description_states_every_parameter() -> None:
    text = DEFAULT.description()
    for needle in (
        "viscous",
        "Coulomb",
        "payload",
        "0.30 kg",
        "low-pass 100.0 Hz",
        "delay 2 ms",
        "grasp stiffness (30000.0, 300.0)",
    ):
        assert needle in text, needle
    assert "rigid" in IDEAL.description()
    assert set(MISMATCHES) == {"ideal", "default", "gentle", "realistic", "realistic_elastic"}


def test_rejects_invalid_values() -> None:
    with pytest.raises(ValueError, match="joint_coulomb"):
        ModelMismatch("x", joint_coulomb=(-1.0, 0, 0, 0, 0, 0))
    with pytest.raises(ValueError, match="link_scale"):
        ModelMismatch("x", link_scale=(1.0, 0.0, 1, 1, 1, 1))
    with pytest.raises(ValueError, match="timeconst"):
        ModelMismatch("x", attachment_solref=(0.001, 1.0))
