"""The stages, by name, and those a driver's loop can host: one registry above the runtime.

`stage_class(name)`: the stage of each service (docs/runtime.md, "Stages").

A hosted stage runs inside the driver's period (ros2_control's controller manager calls its
controllers' ``update(time, period)`` in the hardware loop the same way): the driver hands it
the state it just measured and applies the torque it returns in the same period, with no
codec and no process boundary. Its remote inputs (setpoints, estimates, modes) arrive over
the bus and are drained at each period; its outputs are published by the driver.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from schemas import Message

Array = NDArray[np.float64]


class HostedStage(Protocol):
    """What a driver's loop needs of a stage it hosts."""

    service: str
    """The service the stage stands for (its NodeStats are published under this name)."""
    remote_inputs: dict[type[Message], Callable[[Any], str | None] | None]
    """Message kinds drained from the bus at each period, with their edge check."""
    setpoint_ages: Any
    """[s] ages of the remote setpoints it used, newest last (a bounded window)."""

    def handle(self, msg: Message, now: float) -> list[Message]: ...

    def control(self, seq: int, stamp: float, q: Array, dq: Array, wrench: Array,
                status: str, now: float) -> tuple[Array | None, list[Message]]: ...

    def all_counters(self) -> dict[str, int]: ...


def hosted_controller(scenario: str, mode: str | None = None,
                      setpoint_max_age_s: float = 0.2, dt: float = 1e-3) -> HostedStage:
    """The controller's stage as the real-time stack runs it (the controller service's
    settings for `scenario`: its configuration, and the follow-up one once a constraint is
    identified)."""
    from screwrail.runtime.scenarios import get_scenario
    from services.controller.stage import ControllerStage, ControllerStageConfig

    sc = get_scenario(scenario)
    follow = sc.follow_up
    cfg = ControllerStageConfig(
        mode=mode or sc.mode,
        mode_after_estimate=follow.mode if follow is not None and not mode else None,
        tick_every=0, setpoint_max_age_s=setpoint_max_age_s, dt=dt, tcp_every=10)
    return ControllerStage(cfg, lockstep=False)


HOSTABLE: dict[str, Callable[..., HostedStage]] = {"controller": hosted_controller}
"""Stage name -> factory(scenario, mode=None, setpoint_max_age_s=0.2, dt=1e-3)."""


STAGES: dict[str, str] = {
    "controller": "services.controller.stage:ControllerStage",
    "reshaper": "services.reshaper.stage:ReshaperStage",
    "operator_bridge": "services.operator_bridge.stage:BridgeStage",
    "identifier": "services.identifier.stage:IdentifierStage",
}
"""Service name -> its stage class (module:class, imported on demand)."""


def stage_class(name: str) -> type:
    """The stage class of service `name` (ValueError for a service without one)."""
    import importlib

    try:
        module, cls = STAGES[name].split(":")
    except KeyError:
        raise ValueError(f"no stage named {name!r}; stages: {sorted(STAGES)}") from None
    out = getattr(importlib.import_module(module), cls)
    assert isinstance(out, type)
    return out
