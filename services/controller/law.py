"""The one interface of the motion laws: nominal-model terms + setpoint -> joint torque."""

from __future__ import annotations

from typing import Protocol

from services.controller.records import ControlSetpoint, LawOutput, ModelTerms


class ControlLaw(Protocol):
    """A motion law evaluated on the NOMINAL robot's state (τ_c of docs/architecture.md).

    Laws may keep small internal state (e.g. the virtual fixture's tracked path parameter);
    ``reset`` clears it. ``dt`` [s] is the control period.
    """

    def torque(self, terms: ModelTerms, setpoint: ControlSetpoint, dt: float) -> LawOutput:
        """Joint torque τ (6,) [Nm] for this step."""
        ...

    def reset(self) -> None:
        """Forget internal state (controller start/restart)."""
        ...
