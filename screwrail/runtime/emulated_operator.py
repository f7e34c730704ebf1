"""`screwrail run emulated_operator`: the emulated operator as a TCP client of the bridge.

- lockstep: answers each ``clock`` line of the bridge (protocol extension, docs/runtime.md)
  with its frame for that simulated time: frame seq = tick, t = the tick's time. Nothing is
  sent on its own, so the operator stream is keyed to simulator steps (deterministic).
- realtime: streams at 50 Hz of wall-clock time (services.operator_bridge.emulated_client).

A lost connection (bridge restarted, or it dropped us) is retried with backoff
(`BACKOFF_S`) and streaming goes on with the same operator core: lock-step at the bridge's
next clock line, real time at the tick the wall clock has reached (`_Streamer`).

The operator core, its profiles and the device-frame inverse mapping live in the operator
bridge (services/operator_bridge/emulated_*.py); this is only the lock-step adapter.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from screwrail.runtime.config import CLOCK_MODES
from screwrail.runtime.environment import env, env_int
from screwrail.runtime.node import stop_on_signals
from screwrail.runtime.scenarios import TaskSequence, get_scenario
from services.operator_bridge.client import ProtocolClient
from services.operator_bridge.emulated_client import (
    DEVICE_HOME,
    EMULATOR_MAPPING,
    EmulatedOperatorClient,
    device_frame_for,
)
from services.operator_bridge.emulated_operator import (
    PROFILES,
    EmulatedOperator,
    OperatorSample,
    Phase,
)
from services.operator_bridge.mapping import Anchor, MappingConfig
from services.operator_bridge.protocol import HAPTIC_TYPE, Buttons, DeviceFrame

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
CLOCK_TYPE = "clock"


class OperatorCore(Protocol):
    """What the adapter needs of an operator core."""

    def step(self, t: float) -> OperatorSample: ...

    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None: ...


class HoldingOperator:
    """An operator that holds the dead-man and keeps the hand at the start pose."""

    def __init__(self, T_start: Array) -> None:
        self.T_start = np.array(T_start, dtype=np.float64)
        self.haptics_received = 0

    def step(self, t: float) -> OperatorSample:
        return OperatorSample(t, self.T_start.copy(), Buttons(enable=True), Phase.LEAD_IN, 0.0, 0.0)

    def on_haptic(self, t: float, strength: float = 1.0, reason: str = "") -> None:
        self.haptics_received += 1


def make_operator(scenario: str, seed: int, profile: str | None = None) -> OperatorCore:
    """The scenario's emulated operator core (seeded)."""
    sc = get_scenario(scenario)
    task = sc.make_task()
    if task is None:
        return HoldingOperator(sc.start_pose())
    if profile:
        return EmulatedOperator(task, PROFILES[profile], seed=seed)
    core = sc.make_operator(seed)
    assert core is not None
    return core


def start_anchor(scenario: str) -> Anchor:
    """The clutch-in anchor the bridge will latch: device home, robot at the start pose."""
    return Anchor(np.array(DEVICE_HOME, dtype=np.float64), get_scenario(scenario).start_pose())


def clocked_frame(
    operator: OperatorCore, tick: int, t: float, anchor: Anchor, mapping: MappingConfig
) -> DeviceFrame:
    """The frame the emulated operator answers a clock line (tick, t) with."""
    return device_frame_for(operator.step(t), tick, anchor, mapping, t_device=t)


@dataclass
class LockstepStats:
    frames_sent: int = 0
    clock_lines: int = 0
    duplicate_ticks: int = 0
    haptics: int = 0


class LockstepOperatorClient:
    """Answers the bridge's clock lines with frames (see module docstring)."""

    def __init__(
        self,
        operator: OperatorCore,
        address: tuple[str, int],
        anchor: Anchor,
        mapping: MappingConfig = EMULATOR_MAPPING,
    ) -> None:
        self.operator = operator
        self.address = address
        self.anchor = anchor
        self.mapping = mapping
        self.stats = LockstepStats()
        self._last_tick = -1
        self._t = 0.0

    @property
    def last_time(self) -> float:
        """[s] simulated time of the last clock line answered."""
        return self._t

    def serve(self, stop: threading.Event) -> bool:
        """One connection: read lines until the bridge closes or `stop` is set. True once
        the handshake succeeded (the connection was made)."""
        client = ProtocolClient(self.address)
        try:
            client.sock.settimeout(10.0)
            client.handshake()
            client.sock.settimeout(0.2)
            log.info("emulated operator (lock-step) connected to %s:%d", *self.address)
            while not stop.is_set():
                try:
                    line = client.recv_line()
                except TimeoutError:
                    continue
                except OSError as exc:
                    log.info("bridge connection lost: %s", exc)
                    return True
                if line is None:
                    log.info("bridge closed the connection")
                    return True
                self.on_line(client, line)
            return True
        finally:
            client.close()

    def on_line(self, client: ProtocolClient, line: bytes) -> None:
        try:
            obj = json.loads(line)
        except ValueError:
            log.warning("unreadable line from the bridge: %r", line[:80])
            return
        kind = obj.get("type") if isinstance(obj, dict) else None
        if kind == CLOCK_TYPE:
            self.stats.clock_lines += 1
            tick, t = int(obj["tick"]), float(obj["t"])
            if tick <= self._last_tick:
                self.stats.duplicate_ticks += 1
                return
            self._last_tick, self._t = tick, t
            client.send_frame(clocked_frame(self.operator, tick, t, self.anchor, self.mapping))
            self.stats.frames_sent += 1
        elif kind == HAPTIC_TYPE:
            self.stats.haptics += 1
            self.operator.on_haptic(self._t, float(obj.get("strength", 1.0)),
                                    str(obj.get("reason", "")))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bridge-host", default=env("OPERATOR_BRIDGE_HOST"),
                        help="operator bridge host (env OPERATOR_BRIDGE_HOST)")
    parser.add_argument("--port", type=int, default=env_int("OPERATOR_PORT"))
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO"))
    parser.add_argument("--seed", type=int, default=env_int("SCREWRAIL_SEED"))
    parser.add_argument("--profile", default=None, help="operator profile (default: scenario's)")
    parser.add_argument("--clock", choices=CLOCK_MODES, default=env("SCREWRAIL_CLOCK"))
    parser.add_argument("--connect-timeout", type=float, default=30.0,
                        help="keep retrying the bridge this long [s] before the first "
                        "connection; once connected, reconnect forever")


END_MARGIN_S = 0.05
"""[s] the bridge's last clock line within this of the scenario's end counts as the end."""

BACKOFF_S = (0.1, 0.2, 0.5, 1.0, 2.0)
"""[s] waits between connection attempts (the last one repeats): a device retries forever."""


class _Streamer:
    """Real time: one operator core streamed over successive connections.

    The core's clock only goes forward (`EmulatedOperator.step` refuses earlier times), so a
    new connection goes on at the tick the wall clock has reached since the first frame
    (the operator's hand moved on while the bridge was away); seq and t keep increasing.
    """

    def __init__(self, operator: EmulatedOperator | TaskSequence,
                 address: tuple[str, int]) -> None:
        self.operator = operator
        self.address = address
        self.origin: float | None = None
        self.next_tick = 0
        self.connections = 0
        self.last_time = 0.0  # [s] the operator's time at the last frame sent

    def serve(self, stop: threading.Event) -> bool:
        """One connection until it ends or `stop`; True if it got as far as streaming."""
        client = EmulatedOperatorClient(self.operator, self.address, tail=math.inf)
        client.start(max_time=1e9, start_tick=self.next_tick, wall_origin=self.origin)
        while not stop.is_set() and client.running:
            client.join(0.2)
        client.stop()
        client.join(5.0)
        streamed = client.wall_origin is not None
        if streamed:
            self.connections += 1
            self.origin = client.wall_origin
            self.next_tick = client.resume_tick()
            self.last_time = max(self.last_time, client.next_tick / client.rate_hz)
        if client.error is not None and not isinstance(client.error, OSError):
            log.error("emulated operator stream failed: %r", client.error)
        return streamed


def run(args: argparse.Namespace) -> int:
    """Connect (retrying with backoff), serve until stopped; when the connection ends (the
    bridge restarted or dropped us), reconnect by itself and go on streaming. Gives up only
    if no connection was ever made within --connect-timeout. Exits 0 when the
    connection ends at or after the scenario's end (`Scenario.end_s`), on either clock."""
    address = (args.bridge_host, args.port)
    stop = threading.Event()
    operator = make_operator(args.scenario, args.seed, args.profile)
    streamer = (_Streamer(operator, address)
                if isinstance(operator, EmulatedOperator | TaskSequence) else None)
    if args.clock != "lockstep" and streamer is None:
        raise SystemExit("realtime streaming needs a scenario with a task")
    deadline = time.monotonic() + args.connect_timeout
    connected_once = False
    attempt = 0
    end_s = get_scenario(args.scenario).end_s
    last_t = 0.0
    with stop_on_signals(stop.set):
        while not stop.is_set():
            served = False
            try:
                if args.clock == "lockstep":
                    client = LockstepOperatorClient(operator, address, start_anchor(args.scenario))
                    served = client.serve(stop)
                    last_t = max(last_t, client.last_time)
                else:
                    assert streamer is not None
                    served = streamer.serve(stop)
                    # the operator's clock started before the simulator's: past the end too
                    last_t = streamer.last_time
            except (OSError, ConnectionError) as exc:
                log.debug("emulated operator: no connection to %s:%d: %s", *address, exc)
            if served and end_s > 0 and last_t >= end_s - END_MARGIN_S:
                log.info("emulated operator: the scenario ended (t = %.3f s): exiting", last_t)
                return 0
            if served:
                if connected_once:
                    log.info("emulated operator reconnected to %s:%d", *address)
                connected_once, attempt = True, 0
                stop.wait(BACKOFF_S[0])
                continue
            if not connected_once and time.monotonic() > deadline:
                log.error("operator bridge at %s:%d not reachable", *address)
                return 1
            stop.wait(BACKOFF_S[min(attempt, len(BACKOFF_S) - 1)])
            attempt += 1
    return 0
