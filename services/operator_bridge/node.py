"""Operator-bridge node: the operator-protocol TCP server and the bridge's stage on the bus.

TCP client (a real device or the emulated operator) -> `BridgeServer` (sockets and threads)
-> the device side of the stage (validation, clutch mapping, staleness) -> the bus side
(services/operator_bridge/stage.py) -> ``operator/command`` (OperatorCommand). Inputs:
``state/tcp`` (the measured TCP pose for clutch-in; lock-step, the clock), ``operator/haptic``
(forwarded to the client as haptic lines), ``events/safety`` and ``controller/mode`` (for
re-enabling). Every rule between them is the stage's; this node subscribes, hands each
message to the stage with its clock (under the server's lock: one lock for the whole stage),
publishes the messages it returns and sends the client the lines it returns.

Lock-step extension of the operator protocol (docs/runtime.md): with ``--clock lockstep`` the
bridge's clock is the simulator's (the stamp of the TcpState it last received), and for every
TcpState answering a tick state (sim_step % tick_every == 0) it sends the client one line
``{"type":"clock","version":1,"tick":j,"t":t}`` (j = sim_step // tick_every, t = the state's
simulated time); the emulated operator answers with its frame for time t (seq j). A real
device ignores the line (unknown types carry nothing it needs) and streams on its own clock.
The OperatorCommand then carries stamp = t, which the reshaper passes on to its Setpoint, so
the controller knows from which simulator step the setpoint applies.

Re-enable and trips: see `services.operator_bridge.stage` (a safety event that needs a
re-enable drops the clutch; the next enable press requests the re-enable).
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

from schemas import ControllerMode, HapticFeedback, Message, SafetyEvent, TcpState
from schemas.robot_limits import check_tcp
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env, env_int
from screwrail.runtime.node import Node, serve
from screwrail.runtime.scenarios import get_scenario
from screwrail.runtime.shutdown import enable_deadline, exit_process, stop_requested
from services.operator_bridge.mapping import R_Z_UP_FROM_Y_UP, BridgeCommand, MappingConfig
from services.operator_bridge.protocol import HapticFrame
from services.operator_bridge.server import DEFAULT_PORT, BridgeServer, ServerConfig
from services.operator_bridge.stage import (
    DT,
    MODE_NAMES,
    NEEDS_RE_ENABLE,
    SERVICE,
    BridgeStage,
    BridgeStageConfig,
    ClockLine,
    Output,
    clock_line,
)

__all__ = ["DT", "MODE_NAMES", "NEEDS_RE_ENABLE", "SERVICE", "BridgeNode", "BridgeNodeConfig",
           "ClockedBridgeServer", "clock_line", "mapping_config"]

log = logging.getLogger(__name__)


class ClockedBridgeServer(BridgeServer):
    """BridgeServer that can also send the lock-step clock line to the connected client."""

    def send_line(self, line: bytes) -> bool:
        """Send a raw protocol line to the client; False when none is connected."""
        with self._lock:
            client = self._client
        if client is None:
            return False
        with client.send_lock:
            try:
                client.sock.sendall(line)
                return True
            except OSError as exc:
                log.warning("clock line to %s failed: %s", client.name(), exc)
                return False


@dataclass(frozen=True)
class BridgeNodeConfig:
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    tick_every: int = 20
    device_frame: str = "y_up"  # tracking space of the device: y_up (OpenVR) or z_up
    mode: str = "N1"


def mapping_config(device_frame: str) -> MappingConfig:
    if device_frame == "y_up":
        return MappingConfig(R_base_device=R_Z_UP_FROM_Y_UP)
    if device_frame == "z_up":
        return MappingConfig()
    raise ValueError(f"device frame must be y_up or z_up, got {device_frame!r}")


class BridgeNode(Node):
    """Thin node around `services.operator_bridge.stage.BridgeStage` and the TCP server."""

    def __init__(self, cfg: NodeConfig, bus: Bus, bcfg: BridgeNodeConfig) -> None:
        super().__init__(cfg, bus)
        self.bcfg = bcfg
        self.lockstep = cfg.clock == "lockstep"
        self.stage = BridgeStage(
            BridgeStageConfig(tick_every=bcfg.tick_every, mode=bcfg.mode,
                              mapping=mapping_config(bcfg.device_frame)),
            lockstep=self.lockstep)
        self.server = ClockedBridgeServer(
            self.stage.device.mapper,
            self._on_command,
            ServerConfig(host=bcfg.host, port=bcfg.port),
            clock=self._clock,
            device=self.stage.device,
        )
        self.subscribe(TcpState, self._on_input, check_tcp)
        self.subscribe(HapticFeedback, self._on_input)
        self.subscribe(SafetyEvent, self._on_input)
        self.subscribe(ControllerMode, self._on_input)

    def _clock(self) -> float:
        return self.stage.clock(time.monotonic())

    # ---- inputs (Zenoh threads) ----------------------------------------------------
    def _on_input(self, msg: Message) -> None:
        with self.server.lock:
            out = self.stage.handle(msg, time.monotonic())
        # outside the lock: the client's answer to a clock line may come at once, and a
        # send may wait for a slow client
        self._send(out)

    def _send(self, out: Sequence[Output]) -> None:
        for m in out:
            if isinstance(m, ClockLine):
                sent = self.server.send_line(m.encode())
                with self.server.lock:
                    self.stage.clock_sent(m, sent)
            elif isinstance(m, HapticFrame):
                sent = self.server.send_haptic_frame(m)
                self.count("haptics_forwarded" if sent else "haptics_dropped")
            else:
                self.publish(m)

    # ---- the device side's commands (a server thread, the server's lock held) --------
    def _on_command(self, cmd: BridgeCommand) -> None:
        for m in self.stage.on_command(cmd):
            self.publish(m)

    # ---- counters ------------------------------------------------------------------
    def counter(self, name: str) -> int:
        with self.server.lock:
            return self.stage.counters[name] + super().counter(name)

    def counters(self) -> dict[str, int]:
        with self.server.lock:
            stage = dict(self.stage.counters)
        out = self.counters_with(stage)
        c = self.server.counters()
        for name in ("connections", "refusals", "takeovers", "disconnects", "frames_accepted",
                     "seq_gaps", "haptics_sent", "haptics_dropped", "callback_errors",
                     "frames_without_tcp_pose", "anchors_refused", "clutch_ins",
                     "clutch_drops"):
            out[f"server.{name}"] = int(getattr(c, name))
        for reason, n in c.rejected.items():
            out[f"server.rejected.{reason}"] = n
        return out

    def stop(self) -> None:
        """SIGTERM/SIGINT: stop; bounded in a node process (screwrail.runtime.shutdown)."""
        stop_requested(SERVICE)
        super().stop()

    def run(self) -> None:
        with self.server:
            log.info("operator bridge on %s:%d (clock %s)", *self.server.address, self.cfg.clock)
            super().run()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--host", default=env("OPERATOR_HOST"),
                        help="TCP listen address (env OPERATOR_HOST; loopback by default)")
    parser.add_argument("--port", type=int, default=env_int("OPERATOR_PORT"),
                        help=f"TCP port (env OPERATOR_PORT; default {DEFAULT_PORT})")
    parser.add_argument("--tick-every", type=int,
                        default=env_int("SCREWRAIL_TICK_EVERY"),
                        help="lock-step: send a clock line every N simulator steps")
    parser.add_argument("--device-frame", choices=("y_up", "z_up"), default="y_up")
    parser.add_argument("--mode", default=env("SCREWRAIL_MODE") or None,
                        help="mode named in re-enable requests (default: the scenario's)")
    parser.add_argument("--scenario", default=env("SCREWRAIL_SCENARIO"))


def run(args: argparse.Namespace) -> int:
    bcfg = BridgeNodeConfig(host=args.host, port=args.port, tick_every=args.tick_every,
                            device_frame=args.device_frame,
                            mode=args.mode or get_scenario(args.scenario).mode)
    enable_deadline()
    rc = serve(node_config(SERVICE, args), lambda c, b: BridgeNode(c, b, bcfg))
    exit_process(rc)  # nothing left to clean up: skip the slow interpreter finalization
