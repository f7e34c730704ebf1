"""In-process operator (lock-step runs, no TCP): emulated operator -> frame -> bridge stage.

Each step goes through exactly the code a TCP run does, minus the socket: the device frame
is encoded as a protocol line and handed to the device side of the bridge's stage
(`stage.DeviceStage`: validation, clutch mapping), as the TCP server does. So the commands
equal, bit for bit, those the bridge produces from the TCP client for the same seed, as long
as the TCP run gets the same measured TCP poses at clutch-in and its haptic warnings at the
same simulated times.
Pure: time is an argument.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from services.operator_bridge.emulated_client import (
    DEVICE_HOME,
    EMULATOR_MAPPING,
    device_frame_for,
)
from services.operator_bridge.emulated_operator import EmulatedOperator, OperatorSample
from services.operator_bridge.mapping import Anchor, BridgeCommand, ClutchMapper, MappingConfig
from services.operator_bridge.protocol import encode_frame
from services.operator_bridge.stage import DeviceStage
from services.operator_bridge.validation import Rejection

Array = NDArray[np.float64]


class InProcessOperator:
    """Steps an EmulatedOperator and the bridge's device stage together on simulated time."""

    def __init__(
        self,
        operator: EmulatedOperator,
        mapping: MappingConfig = EMULATOR_MAPPING,
        T_device_home: Array = DEVICE_HOME,
    ) -> None:
        self.operator = operator
        self.mapping = mapping
        self.device = DeviceStage(ClutchMapper(mapping))
        self.mapper = self.device.mapper
        self.anchor = Anchor(np.array(T_device_home, dtype=np.float64), operator.task.T_start)
        self.last_sample: OperatorSample | None = None
        self._seq = 0

    def step(self, t: float, T_base_tcp_measured: Array) -> BridgeCommand | None:
        """One device sample at simulated time t [s], given the robot's measured TCP pose."""
        self.device.tcp_pose(T_base_tcp_measured, t)
        sample = self.operator.step(t)
        self.last_sample = sample
        frame = device_frame_for(sample, self._seq, self.anchor, self.mapping)
        self._seq += 1
        result = self.device.line(encode_frame(frame).rstrip(b"\n"), t)
        if isinstance(result.frame, Rejection):  # cannot happen for our frames; never hide it
            raise RuntimeError(f"emulated frame rejected: {result.frame.reason} "
                               f"({result.frame.detail})")
        return result.command

    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None:
        """Forward a haptic warning (what the bridge would send to the TCP client)."""
        self.operator.on_haptic(t, strength, reason)
