"""Operator-bridge node: the operator-protocol TCP server on the bus.

TCP client (a real device or the emulated operator) -> `BridgeServer` (validation + clutch
mapping core) -> ``operator/command`` (OperatorCommand). Inputs: ``state/tcp`` (the measured
TCP pose for clutch-in), ``operator/haptic`` (forwarded to the client as haptic lines),
``events/safety`` and ``controller/mode`` (for re-enabling).

Lock-step extension of the operator protocol (docs/runtime.md): with ``--clock lockstep`` the
bridge's clock is the simulator's (the stamp of the TcpState it last received), and for every
TcpState answering a tick state (sim_step % tick_every == 0) it sends the client one line
``{"type":"clock","version":1,"tick":j,"t":t}`` (j = sim_step // tick_every, t = the state's
simulated time); the emulated operator answers with its frame for time t (seq j). A real
device ignores the line (unknown types carry nothing it needs) and streams on its own clock.
The OperatorCommand then carries stamp = t, which the reshaper passes on to its Setpoint, so
the controller knows from which simulator step the setpoint applies.

Re-enable: after a safety event that needs one (watchdog_trip, fault, protective_stop), the
next press of the device's enable (dead-man) button publishes ControllerMode(enabled=true,
requested_by="operator") with the mode last seen on ``controller/mode`` (or --mode).

Trips drop the clutch: on such an event the mapper disengages (`ClutchMapper.drop_clutch`)
and the commands go out with enable released (consumers hold), until the ``re_enabled``
event (from any requester) or a fresh enable press; the next engagement re-anchors at the
robot's measured pose, so after a re-enable the arm does not run to where the hand went.
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from dataclasses import dataclass
from typing import get_args

from schemas import (
    Buttons,
    ControllerMode,
    HapticFeedback,
    OperatorCommand,
    SafetyEvent,
    TcpState,
)
from schemas.supervision import ModeName
from screwrail.bus import Bus
from screwrail.runtime import budgets
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.convert import pose_matrix, pose_msg
from screwrail.runtime.environment import env, env_int
from screwrail.runtime.limits import check_tcp
from screwrail.runtime.node import Node, serve
from screwrail.runtime.scenarios import get_scenario
from screwrail.runtime.shutdown import enable_deadline, exit_process, stop_requested
from services.operator_bridge.mapping import (
    R_Z_UP_FROM_Y_UP,
    BridgeCommand,
    ClutchMapper,
    MappingConfig,
)
from services.operator_bridge.protocol import PROTOCOL_VERSION
from services.operator_bridge.server import DEFAULT_PORT, BridgeServer, ServerConfig

log = logging.getLogger(__name__)

SERVICE = "operator_bridge"
CLOCK_TYPE = "clock"
DT = budgets.PERIOD_S
NEEDS_RE_ENABLE = ("watchdog_trip", "fault", "protective_stop")
MODE_NAMES = get_args(ModeName)
"""The controller ignores the mode of an operator's re-enable; it must only be valid."""


def clock_line(tick: int, t: float) -> bytes:
    """The lock-step clock line bridge -> client (protocol extension, docs/runtime.md)."""
    return (
        json.dumps({"type": CLOCK_TYPE, "version": PROTOCOL_VERSION, "tick": tick, "t": t},
                   separators=(",", ":"))
        + "\n"
    ).encode()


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
    """Thin node around `services.operator_bridge.server.BridgeServer`."""

    def __init__(self, cfg: NodeConfig, bus: Bus, bcfg: BridgeNodeConfig) -> None:
        super().__init__(cfg, bus)
        self.bcfg = bcfg
        self.lockstep = cfg.clock == "lockstep"
        self._sim_t = 0.0
        self._clocked_tick = -1
        self._tick_command: OperatorCommand | None = None  # the command answering _clocked_tick
        self._tick_lock = threading.Lock()
        self._needs_re_enable = False
        self._enable_prev = False
        self._mode = bcfg.mode
        self._k_cmd = self.key(OperatorCommand)
        self.server = ClockedBridgeServer(
            ClutchMapper(mapping_config(bcfg.device_frame)),
            self._on_command,
            ServerConfig(host=bcfg.host, port=bcfg.port),
            clock=self._clock,
        )
        self.subscribe(TcpState, self._on_tcp, check_tcp)
        self.subscribe(HapticFeedback, self._on_haptic)
        self.subscribe(SafetyEvent, self._on_event)
        self.subscribe(ControllerMode, self._on_mode)

    def _clock(self) -> float:
        return self._sim_t if self.lockstep else time.monotonic()

    # ---- inputs ------------------------------------------------------------------
    def _on_tcp(self, msg: TcpState) -> None:
        k = msg.answers_state_seq
        tick = self.bcfg.tick_every
        if self.lockstep:
            self._sim_t = k * DT
        self.server.update_tcp_pose(pose_matrix(msg.pose))
        if not (self.lockstep and tick > 0 and k % tick == 0):
            return
        j = k // tick
        # Decide under _tick_lock, send outside it: the server's threads hold the server's
        # lock when they call _on_command (which takes _tick_lock), so sending (server lock)
        # while holding _tick_lock could deadlock. The tick is claimed before the line goes
        # out, so the client's answer (which may come at once) is never cleared here.
        with self._tick_lock:
            if j < self._clocked_tick:
                return
            replay = self._tick_command if j == self._clocked_tick else None
            previous = (self._clocked_tick, self._tick_command)
            resend = j == self._clocked_tick
            if replay is None:
                self._clocked_tick, self._tick_command = j, None
        if replay is not None:
            # the simulator re-published its state: replay this tick's command (the first
            # may have been published before a subscriber joined); never re-map
            self.bus.publish(self._k_cmd, replay)
            self.count("command_replayed")
            return
        if self.server.send_line(clock_line(j, k * DT)):
            if resend:
                self.count("clock_resent")
            self.count("clock_ticks")
            return
        with self._tick_lock:  # nobody got the line: the tick is not claimed after all
            if self._clocked_tick == j and self._tick_command is None:
                self._clocked_tick, self._tick_command = previous
        self.count("clock_no_client")

    def _on_haptic(self, msg: HapticFeedback) -> None:
        duration = min(msg.duration_s, 5.0)
        if self.server.send_haptic(msg.strength, duration, msg.reason):
            self.count("haptics_forwarded")
        else:
            self.count("haptics_dropped")

    def _on_event(self, msg: SafetyEvent) -> None:
        if msg.kind in NEEDS_RE_ENABLE:
            self._needs_re_enable = True
            self.server.drop_clutch()
        elif msg.kind == "re_enabled":
            self._needs_re_enable = False
            self.server.resume_after_trip()

    def _on_mode(self, msg: ControllerMode) -> None:
        if msg.mode != "hold":
            self._mode = msg.mode

    # ---- output ------------------------------------------------------------------
    def _on_command(self, cmd: BridgeCommand) -> None:
        b = cmd.buttons
        msg = OperatorCommand(
                seq=self.next_seq(self._k_cmd),
                stamp=cmd.t,
                pose=pose_msg(cmd.T_base_tcp),
                buttons=Buttons(
                    enable=b.enable and not cmd.tripped,  # a dropped clutch holds
                    clutch=b.clutch,
                    identify=cmd.identifying,
                    constrained=cmd.constrained,
                ),
                stale=cmd.stale,
                device_seq=cmd.device_seq if cmd.device_seq is not None else 0,
            )
        if self.lockstep:
            with self._tick_lock:
                self._tick_command = msg
        self.bus.publish(self._k_cmd, msg)
        self.count("stale_commands" if cmd.stale else "commands")
        if b.enable and not self._enable_prev and self._needs_re_enable:
            self._request_re_enable(cmd.t)
        self._enable_prev = b.enable

    def _request_re_enable(self, t: float) -> None:
        k = self.key(ControllerMode)
        self.bus.publish(
            k,
            ControllerMode(
                seq=self.next_seq(k), stamp=t,
                mode=self._mode if self._mode in MODE_NAMES else "hold",  # type: ignore[arg-type]
                enabled=True, requested_by="operator",
            ),
        )
        self.count("re_enable_requests")
        log.info("operator pressed enable after a safety event: re-enable requested")

    def counters(self) -> dict[str, int]:
        out = super().counters()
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
