"""Operator command sources of the lock-step composition (experiments.lockstep).

At each tick a source gets the simulated time and the robot's measured TCP pose and answers
with the operator bridge's command (or None before the first one):

- `EmulatedSource`: an emulated operator performing a task (seeded);
- `ScenarioSource`: the operator of a runtime scenario (screwrail/runtime/scenarios.py), as
  `screwrail run emulated_operator` runs it (a scenario without a task holds still);
- `ReplaySource`: a recorded command stream, zero-order hold.

The emulated ones go through exactly what the distributed stack does, minus the socket: the
operator answers the tick's clock line with its device frame (seq = tick, t_device = t), the
frame is encoded as a protocol line, validated and mapped by the device side of the bridge's
stage (services/operator_bridge/stage.py), as the bridge's TCP server does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from screwrail.runtime.emulated_operator import OperatorCore, make_operator, start_anchor
from services.operator_bridge.emulated_client import (
    DEVICE_HOME,
    EMULATOR_MAPPING,
    device_frame_for,
)
from services.operator_bridge.emulated_operator import (
    EmulatedOperator,
    OperatorProfile,
    OperatorSample,
)
from services.operator_bridge.mapping import Anchor, BridgeCommand, ClutchMapper
from services.operator_bridge.protocol import encode_frame
from services.operator_bridge.recording import CommandPlayer
from services.operator_bridge.stage import DeviceStage
from services.operator_bridge.tasks import TaskParams
from services.operator_bridge.validation import Rejection

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class EmulatedSource:
    """An emulated operator performing `task` (seeded) through the bridge's cores."""

    task: TaskParams
    profile: OperatorProfile
    seed: int = 0


@dataclass(frozen=True)
class ScenarioSource:
    """The emulated operator of runtime scenario `scenario` (seeded), as the stack runs it."""

    scenario: str
    seed: int = 0
    profile: str | None = None  # an operator profile name; None = the scenario's


@dataclass(frozen=True, eq=False)
class ReplaySource:
    """A recorded operator command stream, replayed by zero-order hold at each tick."""

    commands: tuple[BridgeCommand, ...]


Source = EmulatedSource | ScenarioSource | ReplaySource


class CommandSource(Protocol):
    """What the composition needs of a source."""

    delivered: int  # haptic warnings the source reacted to

    def command(self, t: float, T_measured: Array) -> BridgeCommand | None: ...

    def on_haptic(self, t: float) -> None: ...

    def finished(self) -> bool: ...

    def phase(self) -> str: ...


class _Operator:
    """An operator core answering clock ticks through the bridge's frame encoding and its
    device stage (screwrail.runtime.emulated_operator.clocked_frame, inline: the sample's
    phase is recorded too)."""

    def __init__(self, operator: OperatorCore, anchor: Anchor) -> None:
        self.operator = operator
        self.anchor = anchor
        self.device = DeviceStage(ClutchMapper(EMULATOR_MAPPING))
        self.delivered = 0
        self.last_sample: OperatorSample | None = None
        self._tick = 0

    def command(self, t: float, T_measured: Array) -> BridgeCommand | None:
        self.device.tcp_pose(T_measured, t)
        sample = self.operator.step(t)
        self.last_sample = sample
        frame = device_frame_for(sample, self._tick, self.anchor, EMULATOR_MAPPING, t_device=t)
        self._tick += 1
        checked = self.device.line(encode_frame(frame).rstrip(b"\n"), t)
        if isinstance(checked.frame, Rejection):  # cannot happen for our frames; never hide it
            raise RuntimeError(f"emulated frame rejected at t = {t}: {checked.frame.reason} "
                               f"({checked.frame.detail})")
        return checked.command

    def on_haptic(self, t: float) -> None:
        self.operator.on_haptic(t, 1.0, "wrench_warning")
        self.delivered += 1

    def finished(self) -> bool:
        return bool(getattr(self.operator, "finished", False))

    def phase(self) -> str:
        s = self.last_sample
        return "" if s is None else str(s.phase)


class _Replay:
    def __init__(self, src: ReplaySource) -> None:
        self.player = CommandPlayer(src.commands)
        self.delivered = 0
        self._t = -math.inf

    def command(self, t: float, T_measured: Array) -> BridgeCommand | None:
        self._t = t
        return self.player.at(t)  # recorded at the same tick times: exact match

    def on_haptic(self, t: float) -> None:
        """A replayed stream cannot react (counted by the runner, not delivered)."""

    def finished(self) -> bool:
        return self._t >= self.player.t_end

    def phase(self) -> str:
        return ""


def make_source(src: Source) -> CommandSource:
    """The runner-side state of a source (fresh for every run)."""
    if isinstance(src, EmulatedSource):
        anchor = Anchor(np.array(DEVICE_HOME, dtype=np.float64), src.task.T_start)
        return _Operator(EmulatedOperator(src.task, src.profile, seed=src.seed), anchor)
    if isinstance(src, ScenarioSource):
        return _Operator(make_operator(src.scenario, src.seed, src.profile),
                         start_anchor(src.scenario))
    return _Replay(src)
