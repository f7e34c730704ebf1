"""The operator bridge's stage: every rule between its messages, pure, with time passed in.

Two sides, each a state machine that is handed its inputs with the caller's clock ``now``
and returns what to send; no socket, no bus, no thread, no clock of its own.

`DeviceStage`, the device side (the TCP server's threads call it, services/operator_bridge/
server.py): a protocol line is validated (`validation.FrameValidator`: a rejected frame
never moves anything; a `RejectNotice` for the client at most once per reason and
`notice_interval_s`), mapped (`mapping.ClutchMapper`: clutch, anchoring at the measured TCP
pose, trips) to a `BridgeCommand`; a silence of ``stale_after`` or a disconnect gives stale
hold commands (`poll`, `disconnect`); haptic requests get the bridge's haptic seq.

`BridgeStage`, the bus side (the node, services/operator_bridge/node.py), owns a
`DeviceStage`:
- ``state/tcp``: the measured TCP pose for clutch-in. Lock-step (docs/runtime.md): the
  bridge's clock is the simulator's (the stamp of the TcpState it last received), and a
  TcpState answering a tick state (sim_step % tick_every == 0) asks for a `ClockLine` to the
  client (tick j = sim_step // tick_every, t = the state's simulated time); the tick is
  claimed when it is asked for (`clock_not_sent` gives it back if no client got it). A
  TcpState of the tick already answered replays that tick's command (the first may have
  been published before a subscriber joined); never re-mapped. An older tick is ignored.
- a `BridgeCommand` -> the ``operator/command`` `OperatorCommand` (stamp = the command's
  time: lock-step, the tick's simulated time, which the reshaper passes on to its Setpoint);
  a clutch dropped after a trip goes out with enable released (consumers hold).
- safety events: one that needs a re-enable (watchdog_trip, fault, protective_stop) drops
  the clutch (`ClutchMapper.drop_clutch`) until the ``re_enabled`` event (from any
  requester) or a fresh enable press; the next engagement re-anchors at the robot's measured
  pose, so after a re-enable the arm does not run to where the hand went. The next press of
  the device's enable after such an event requests the re-enable: ControllerMode(enabled=
  true, requested_by="operator") with the mode last seen on ``controller/mode``.
- ``operator/haptic`` -> a `HapticFrame` for the client, its duration capped at
  `MAX_HAPTIC_S`.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from dataclasses import dataclass, field
from typing import get_args

import numpy as np
from numpy.typing import NDArray

from schemas import (
    Buttons,
    ControllerMode,
    HapticFeedback,
    Message,
    OperatorCommand,
    SafetyEvent,
    TcpState,
    budgets,
)
from schemas.convert import pose_matrix, pose_msg
from schemas.supervision import ModeName
from services.operator_bridge.mapping import BridgeCommand, ClutchMapper, MappingConfig
from services.operator_bridge.protocol import (
    PROTOCOL_VERSION,
    DeviceFrame,
    HapticFrame,
    RejectNotice,
)
from services.operator_bridge.validation import FrameLimits, FrameValidator, Rejection

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

SERVICE = "operator_bridge"
CLOCK_TYPE = "clock"
DT = budgets.PERIOD_S
NEEDS_RE_ENABLE = ("watchdog_trip", "fault", "protective_stop")
MODE_NAMES = get_args(ModeName)
"""The controller ignores the mode of an operator's re-enable; it must only be valid."""
MAX_HAPTIC_S = 5.0  # [s] longest vibration forwarded to the device
NOTICE_INTERVAL_S = 1.0  # [s] minimum between reject notices (and warnings) of one reason


def clock_line(tick: int, t: float) -> bytes:
    """The lock-step clock line bridge -> client (protocol extension, docs/runtime.md)."""
    return (
        json.dumps({"type": CLOCK_TYPE, "version": PROTOCOL_VERSION, "tick": tick, "t": t},
                   separators=(",", ":"))
        + "\n"
    ).encode()


@dataclass(frozen=True)
class ClockLine:
    """Lock-step: tell the client tick `tick` at simulated time `t` (it answers with its
    frame for t)."""

    tick: int
    t: float

    def encode(self) -> bytes:
        return clock_line(self.tick, self.t)


def command_msg(cmd: BridgeCommand, seq: int) -> OperatorCommand:
    """The mapper's BridgeCommand -> wire OperatorCommand (a dropped clutch holds)."""
    b = cmd.buttons
    return OperatorCommand(
        seq=seq,
        stamp=cmd.t,
        pose=pose_msg(cmd.T_base_tcp),
        buttons=Buttons(
            enable=b.enable and not cmd.tripped,
            clutch=b.clutch,
            identify=cmd.identifying,
            constrained=cmd.constrained,
        ),
        stale=cmd.stale,
        device_seq=cmd.device_seq if cmd.device_seq is not None else 0,
    )


@dataclass(frozen=True)
class LineResult:
    """What one protocol line did: the validated frame or why not, the command it mapped
    to (None: none, e.g. no TCP pose yet), and a notice for the client (rate-limited)."""

    frame: DeviceFrame | Rejection
    command: BridgeCommand | None = None
    notice: RejectNotice | None = None


class DeviceStage:
    """The device side's rules: validation, clutch mapping, staleness (module docstring)."""

    def __init__(self, mapper: ClutchMapper | None = None, limits: FrameLimits | None = None,
                 notice_interval_s: float = NOTICE_INTERVAL_S) -> None:
        self.mapper = mapper or ClutchMapper()
        self.validator = FrameValidator(limits or FrameLimits())
        self.notice_interval_s = notice_interval_s
        self.counters: Counter[str] = Counter()
        self._last_notice: dict[str, float] = {}
        self._haptic_seq = 0

    def connect(self, now: float) -> None:
        """A new client: its frames' seq and time start afresh."""
        self.validator.reset()
        self.counters["connections"] += 1

    def line(self, line: bytes, now: float) -> LineResult:
        """One protocol line (newline stripped) received at `now`."""
        result = self.validator.check(line)
        if isinstance(result, Rejection):
            return LineResult(result, notice=self._notice(result, now))
        return LineResult(result, command=self._command(self.mapper.on_frame(result, now)))

    def oversized(self, n_bytes: int, now: float) -> RejectNotice | None:
        """A line longer than the limit (its bytes are discarded up to the next newline)."""
        return self._notice(self.validator.reject_oversized(n_bytes), now)

    def poll(self, now: float) -> BridgeCommand | None:
        """The staleness timer: a stale hold command after `stale_after` without a frame."""
        return self._command(self.mapper.poll(now))

    def disconnect(self, now: float) -> BridgeCommand | None:
        """The client went away: disengage, emit a stale hold."""
        self.counters["disconnects"] += 1
        return self._command(self.mapper.disconnect(now))

    def tcp_pose(self, T_base_tcp: Array, now: float) -> None:
        """The robot's measured TCP pose (base frame), the anchor of the next clutch-in."""
        self.mapper.update_tcp_pose(T_base_tcp, now)

    def drop_clutch(self) -> None:
        self.mapper.drop_clutch()

    def resume_after_trip(self) -> None:
        self.mapper.resume_after_trip()

    def haptic(self, strength: float, duration_s: float, reason: str) -> HapticFrame:
        """A vibration request for the client, with the bridge's next haptic seq."""
        self._haptic_seq += 1
        return HapticFrame(strength, duration_s, reason, seq=self._haptic_seq)

    def _command(self, cmd: BridgeCommand | None) -> BridgeCommand | None:
        if cmd is not None:
            self.counters["commands"] += 1
            if cmd.stale:
                self.counters["stale_commands"] += 1
        return cmd

    def _notice(self, rej: Rejection, now: float) -> RejectNotice | None:
        last = self._last_notice.get(rej.reason)
        count = self.validator.rejected[rej.reason]
        if last is not None and now - last < self.notice_interval_s:
            log.debug("rejected frame: %s (%s)", rej.reason, rej.detail)
            return None  # the caller warns (once per interval and reason) when it sends one
        self._last_notice[rej.reason] = now
        return RejectNotice(rej.reason, rej.seq, count)


@dataclass(frozen=True)
class BridgeStageConfig:
    tick_every: int = budgets.TICK_EVERY  # lock-step: a clock line every N driver steps
    mode: str = "N1"  # the mode named in re-enable requests until one is seen on the bus
    dt: float = DT  # [s] the driver's period (lock-step stamps are k * dt)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    limits: FrameLimits = field(default_factory=FrameLimits)
    notice_interval_s: float = NOTICE_INTERVAL_S


Output = Message | ClockLine | HapticFrame
"""What the bus side returns: messages to publish, lines for the client."""


class BridgeStage:
    """The bridge's rules between the bus and the device (module docstring).

    `lockstep`: the clock is the simulated time of the last TcpState and tick states ask for
    clock lines; real time: the clock is ``now``.
    """

    service = SERVICE

    def __init__(self, cfg: BridgeStageConfig | None = None, lockstep: bool = True) -> None:
        self.cfg = cfg or BridgeStageConfig()
        self.lockstep = lockstep
        self.device = DeviceStage(ClutchMapper(self.cfg.mapping), self.cfg.limits,
                                  self.cfg.notice_interval_s)
        self.counters: Counter[str] = Counter()
        self._cmd_seq = 0
        self._mode_seq = 0
        self._sim_t = 0.0
        self._clocked_tick = -1
        self._tick_command: OperatorCommand | None = None  # the command answering the tick
        self._unclaimed: dict[int, tuple[int, OperatorCommand | None]] = {}  # asked for,
        #   not yet reported sent: tick -> the claim it replaced
        self._needs_re_enable = False
        self._enable_prev = False
        self._mode = self.cfg.mode

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    def clock(self, now: float) -> float:
        """The bridge's clock: lock-step, the simulated time of the last TcpState."""
        return self._sim_t if self.lockstep else now

    @property
    def needs_re_enable(self) -> bool:
        """A safety event asked for a re-enable that no enable press has requested yet."""
        return self._needs_re_enable

    # ---- the bus side --------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> list[Output]:
        """Any bus input -> what to publish and what to send the client."""
        if isinstance(msg, TcpState):
            return self.on_tcp(msg, now)
        if isinstance(msg, HapticFeedback):
            return [self.on_haptic(msg)]
        if isinstance(msg, SafetyEvent):
            self.on_event(msg)
            return []
        if isinstance(msg, ControllerMode):
            self.on_mode(msg)
            return []
        self.count("unexpected_inputs")
        return []

    def on_tcp(self, msg: TcpState, now: float) -> list[Output]:
        k = msg.answers_state_seq
        tick = self.cfg.tick_every
        if self.lockstep:
            self._sim_t = k * self.cfg.dt
        self.device.tcp_pose(pose_matrix(msg.pose), self.clock(now))
        if not (self.lockstep and tick > 0 and k % tick == 0):
            return []
        j = k // tick
        if j < self._clocked_tick:
            return []
        if j == self._clocked_tick and self._tick_command is not None:
            self.count("command_replayed")
            return [self._tick_command]
        self._unclaimed[j] = (self._clocked_tick, self._tick_command)
        self._clocked_tick, self._tick_command = j, None
        return [ClockLine(j, k * self.cfg.dt)]

    def clock_sent(self, line: ClockLine, sent: bool) -> None:
        """The caller's report on a `ClockLine`: nobody got it (no client) -> the tick is
        not claimed after all."""
        previous = self._unclaimed.pop(line.tick, None)
        if sent:
            if previous is not None and previous[0] == line.tick:
                self.count("clock_resent")  # the same tick again: nobody answered it yet
            self.count("clock_ticks")
            return
        self.count("clock_no_client")
        if previous is not None and self._clocked_tick == line.tick and (
                self._tick_command is None):
            self._clocked_tick, self._tick_command = previous

    def on_haptic(self, msg: HapticFeedback) -> HapticFrame:
        return self.device.haptic(msg.strength, min(msg.duration_s, MAX_HAPTIC_S), msg.reason)

    def on_event(self, msg: SafetyEvent) -> None:
        if msg.kind in NEEDS_RE_ENABLE:
            self._needs_re_enable = True
            self.device.drop_clutch()
        elif msg.kind == "re_enabled":
            self._needs_re_enable = False
            self.device.resume_after_trip()

    def on_mode(self, msg: ControllerMode) -> None:
        if msg.mode != "hold":
            self._mode = msg.mode

    # ---- the device side's commands ------------------------------------------------------
    def on_command(self, cmd: BridgeCommand) -> list[Message]:
        """A command of the device side -> the OperatorCommand (and a re-enable request on
        the first enable press after a safety event that needs one)."""
        msg = command_msg(cmd, self._cmd_seq)
        self._cmd_seq += 1
        if self.lockstep:
            self._tick_command = msg
        self.count("stale_commands" if cmd.stale else "commands")
        out: list[Message] = [msg]
        b = cmd.buttons
        if b.enable and not self._enable_prev and self._needs_re_enable:
            out.append(self._re_enable(cmd.t))
        self._enable_prev = b.enable
        return out

    def _re_enable(self, t: float) -> ControllerMode:
        mode = self._mode if self._mode in MODE_NAMES else "hold"
        msg = ControllerMode(seq=self._mode_seq, stamp=t, mode=mode,  # type: ignore[arg-type]
                             enabled=True, requested_by="operator")
        self._mode_seq += 1
        self.count("re_enable_requests")
        log.info("operator pressed enable after a safety event: re-enable requested")
        return msg
