"""Clutch mapping core: device frames -> absolute desired TCP poses (pure, simulated time).

Notation: R_bd is the fixed rotation taking device-frame (tracking space) vectors into the
robot base frame; s the position scale; k the rotation scale. At clutch-in the core latches
the anchor: the device pose (R_d0, p_d0) and the robot's measured TCP pose (R_t0, p_t0).
For the current device pose (R_d, p_d):

    p_cmd = p_t0 + s R_bd (p_d - p_d0)
    dR    = R_bd (R_d R_d0^T) R_bd^T          (= (R_bd R_d0)(R_d0^T R_d)(R_bd R_d0)^T)
    R_cmd = exp(k log dR) R_t0                (k = 1: R_cmd = dR R_t0)

i.e. the controller's rotation since clutch-in, R_d0^T R_d in its own (clutch-in) frame,
is re-expressed in the base frame and applied to the TCP orientation about the TCP's own
position, so turning the hand about a base-frame axis turns the tool about the same axis.
`device_pose_for_tcp` is the exact inverse (for k * angle <= pi).

Engagement: motion passes while `enable` is held and `clutch` is not ("engaged"). Each
transition into engaged is a clutch-in (re-anchor), so neither the dead-man, the clutch,
nor a stale period ever makes the command jump to where the hand went meanwhile. When not
engaged the command is frozen (held at its last value; before any engagement, at the TCP
pose measured when the first frame arrived).

Trips (`drop_clutch`): when the robot's safety stops it (watchdog trip, fault, protective
stop) the mapping disengages and stays disengaged, whatever the buttons say, until the
stack is re-enabled (`resume_after_trip`) or the operator presses enable afresh (released,
then pressed: the press that asks for the re-enable). The next engagement is an ordinary
clutch-in: anchored at the device pose of that moment and the robot's measured TCP pose,
so the arm resumes from where it is and never catches up with where the hand went while
the robot was stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

import se3
from services.operator_bridge.protocol import Buttons, DeviceFrame

Array = NDArray[np.float64]


R_Z_UP_FROM_Y_UP: Final = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""R_base_device for a Y-up, -Z-forward tracking space (OpenVR/SteamVR standing universe)
and a Z-up, X-forward robot base, operator facing the robot's +x: device -z -> base +x,
device -x -> base +y, device +y -> base +z."""


class MappingError(ValueError):
    """Invalid mapping configuration or pose argument."""


class ModeRequest(StrEnum):
    """Mode change asked for by a button press (rising edge)."""

    IDENTIFY_START = "identify_start"
    IDENTIFY_STOP = "identify_stop"
    CONSTRAINED = "constrained"
    UNCONSTRAINED = "unconstrained"


@dataclass(frozen=True, eq=False)
class MappingConfig:
    """Device -> base mapping parameters.

    R_base_device: (3, 3) rotation taking device-frame vectors to the base frame.
    position_scale: s, base metres per device metre (0.5 = fine motion).
    rotation_scale: k, base radians per device radian.
    stale_after: [s] without a frame (receiver clock) after which commands are stale.
    tcp_pose_max_age: [s] oldest measured TCP pose accepted as a clutch-in anchor.
    """

    R_base_device: Array = field(default_factory=lambda: np.eye(3))
    position_scale: float = 1.0
    rotation_scale: float = 1.0
    stale_after: float = 0.2
    tcp_pose_max_age: float = 0.5

    def __post_init__(self) -> None:
        R = np.asarray(self.R_base_device, dtype=np.float64)
        if R.shape != (3, 3) or not se3.is_rigid_transform(_pose(R, np.zeros(3)), tol=1e-9):
            raise MappingError(f"R_base_device must be a (3, 3) rotation matrix, got {R!r}")
        object.__setattr__(self, "R_base_device", R)
        for name in ("position_scale", "rotation_scale", "stale_after", "tcp_pose_max_age"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise MappingError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True, eq=False)
class Anchor:
    """Poses latched at clutch-in: device (device frame) and measured TCP (base frame)."""

    T_device_ctrl0: Array  # (4, 4)
    T_base_tcp0: Array  # (4, 4)


@dataclass(frozen=True, eq=False)
class BridgeCommand:
    """One operator command (the runtime converts it to the Zenoh OperatorCommand).

    t: receiver time [s] of the frame (or of the poll, for stale commands).
    seq: bridge command sequence number (0, 1, 2, ... per mapper).
    device_seq: seq of the device frame it came from; for stale commands the last frame
        received (None if none ever was).
    T_base_tcp: (4, 4) absolute desired TCP pose, base frame.
    buttons: button levels of the last frame.
    engaged: True when the pose follows the device (enable held, no clutch, fresh, no trip).
    stale: True when no frame arrived for `stale_after` (consumers hold).
    tripped: True while the clutch is dropped after a trip (consumers hold as if enable
        were released; `buttons` still are the device's).
    identifying / constrained: requested mode levels (toggled by button presses).
    mode_requests: mode changes requested by this frame's presses (edge events).
    """

    t: float
    seq: int
    device_seq: int | None
    T_base_tcp: Array
    buttons: Buttons
    engaged: bool
    stale: bool
    identifying: bool
    constrained: bool
    mode_requests: tuple[ModeRequest, ...] = ()
    tripped: bool = False


def _pose(R: Array, p: Array) -> Array:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _scaled_rotation(dR: Array, k: float) -> Array:
    return dR if k == 1.0 else se3.so3_exp(k * se3.so3_log(dR))


def map_device_to_tcp(T_device_ctrl: Array, anchor: Anchor, config: MappingConfig) -> Array:
    """Desired TCP pose (base frame) for a device pose, given the clutch-in anchor."""
    R_bd = config.R_base_device
    R_d, p_d = T_device_ctrl[:3, :3], T_device_ctrl[:3, 3]
    R_d0, p_d0 = anchor.T_device_ctrl0[:3, :3], anchor.T_device_ctrl0[:3, 3]
    R_t0, p_t0 = anchor.T_base_tcp0[:3, :3], anchor.T_base_tcp0[:3, 3]
    p_cmd = p_t0 + config.position_scale * (R_bd @ (p_d - p_d0))
    dR = R_bd @ (R_d @ R_d0.T) @ R_bd.T
    return _pose(_scaled_rotation(dR, config.rotation_scale) @ R_t0, p_cmd)


def device_pose_for_tcp(T_base_tcp: Array, anchor: Anchor, config: MappingConfig) -> Array:
    """Inverse of `map_device_to_tcp`: the device pose that commands T_base_tcp."""
    R_bd = config.R_base_device
    R_c, p_c = T_base_tcp[:3, :3], T_base_tcp[:3, 3]
    R_d0, p_d0 = anchor.T_device_ctrl0[:3, :3], anchor.T_device_ctrl0[:3, 3]
    R_t0, p_t0 = anchor.T_base_tcp0[:3, :3], anchor.T_base_tcp0[:3, 3]
    p_d = p_d0 + (R_bd.T @ (p_c - p_t0)) / config.position_scale
    dR = _scaled_rotation(R_c @ R_t0.T, 1.0 / config.rotation_scale)
    return _pose(R_bd.T @ dR @ R_bd @ R_d0, p_d)


def frame_pose(frame: DeviceFrame) -> Array:
    """(4, 4) controller pose in the device frame from a validated frame."""
    return se3.pose_from_pq(np.asarray(frame.position), np.asarray(frame.quat_xyzw))


def _check_pose(T: Array, what: str) -> Array:
    T = np.asarray(T, dtype=np.float64)
    if not se3.is_rigid_transform(T, tol=1e-6):
        raise MappingError(f"{what} must be a (4, 4) rigid transform, got {T!r}")
    return T


class ClutchMapper:
    """Stateful mapping core. Feed it frames and measured TCP poses with receiver times."""

    def __init__(self, config: MappingConfig = MappingConfig()) -> None:
        self.config = config
        self._seq = -1
        self._last_device_seq: int | None = None
        self._tcp: tuple[Array, float] | None = None
        self._anchor: Anchor | None = None
        self._hold: Array | None = None
        self._last_pose: Array | None = None
        self._last_rx: float | None = None
        self._buttons = Buttons()
        self._prev_buttons: Buttons | None = None
        self.identifying = False
        self.constrained = False
        self.anchors_refused = 0
        self.frames_without_tcp_pose = 0
        self.clutch_ins = 0
        self.clutch_drops = 0
        self._tripped = False
        self._released_since_trip = False

    @property
    def tripped(self) -> bool:
        """The clutch is dropped after a trip (see module docstring)."""
        return self._tripped

    def drop_clutch(self) -> None:
        """The robot tripped (safe hold, protective stop, fault): disengage now (the command
        freezes) and stay disengaged until `resume_after_trip` or a fresh enable press."""
        if self._anchor is not None:
            self._disengage()
        if not self._tripped:
            self.clutch_drops += 1
        self._tripped = True
        self._released_since_trip = False

    def resume_after_trip(self) -> None:
        """The robot was re-enabled: the next frame with enable held (and no clutch)
        clutches in, anchored at that frame's device pose and the measured TCP pose."""
        self._tripped = False

    @property
    def anchor(self) -> Anchor | None:
        """Current clutch-in anchor (None when not engaged)."""
        return self._anchor

    def update_tcp_pose(self, T_base_tcp: Array, t: float) -> None:
        """Latest measured TCP pose (base frame) at receiver time t [s]."""
        self._tcp = (_check_pose(T_base_tcp, "T_base_tcp").copy(), float(t))

    def on_frame(self, frame: DeviceFrame, t: float) -> BridgeCommand | None:
        """Map one validated frame received at t [s]. None until a TCP pose is known."""
        self._last_rx = t
        self._last_device_seq = frame.seq
        requests = self._mode_requests(frame.buttons)
        self._buttons = frame.buttons
        if self._tripped:
            if not frame.buttons.enable:
                self._released_since_trip = True
            elif self._released_since_trip:
                self._tripped = False  # a fresh press: the operator re-engages
        want = frame.buttons.enable and not frame.buttons.clutch and not self._tripped
        T_dev = frame_pose(frame)
        if want and self._anchor is None:
            self._clutch_in(T_dev, t)
        elif not want and self._anchor is not None:
            self._disengage()
        if self._anchor is not None:
            pose = map_device_to_tcp(T_dev, self._anchor, self.config)
            self._last_pose = pose
        else:
            if self._hold is None and self._tcp is not None:
                self._hold = self._tcp[0].copy()
            if self._hold is None:
                self.frames_without_tcp_pose += 1
                return None
            pose = self._hold
        return self._command(t, frame.seq, pose, stale=False, requests=requests)

    def poll(self, t: float) -> BridgeCommand | None:
        """At time t [s]: a stale hold command if no frame for `stale_after` (or the client
        is gone), else None. Nothing before the first frame: no command exists yet."""
        if self._last_rx is None or t - self._last_rx <= self.config.stale_after:
            return None
        return self._stale(t)

    def disconnect(self, t: float) -> BridgeCommand | None:
        """The client went away at t [s]: disengage, forget edges, emit a stale hold (and
        `poll` keeps emitting them until frames arrive again)."""
        self._prev_buttons = None
        self._buttons = Buttons()
        if self._last_rx is None:
            return None
        self._last_rx = -math.inf
        return self._stale(t)

    def _stale(self, t: float) -> BridgeCommand | None:
        if self._anchor is not None:
            self._disengage()
        if self._hold is None:
            return None
        return self._command(t, self._last_device_seq, self._hold, stale=True, requests=())

    def _clutch_in(self, T_dev: Array, t: float) -> None:
        if self._tcp is None or t - self._tcp[1] > self.config.tcp_pose_max_age:
            self.anchors_refused += 1
            return
        self._anchor = Anchor(T_dev.copy(), self._tcp[0].copy())
        self.clutch_ins += 1

    def _disengage(self) -> None:
        if self._last_pose is not None:
            self._hold = self._last_pose
        self._anchor = None

    def _mode_requests(self, b: Buttons) -> tuple[ModeRequest, ...]:
        prev, self._prev_buttons = self._prev_buttons, b
        if prev is None:  # first frame of a connection: a held button is not a press
            return ()
        out: list[ModeRequest] = []
        if b.identify and not prev.identify:
            self.identifying = not self.identifying
            start = self.identifying
            out.append(ModeRequest.IDENTIFY_START if start else ModeRequest.IDENTIFY_STOP)
        if b.constrain and not prev.constrain:
            self.constrained = not self.constrained
            out.append(ModeRequest.CONSTRAINED if self.constrained else ModeRequest.UNCONSTRAINED)
        return tuple(out)

    def _command(
        self,
        t: float,
        device_seq: int | None,
        pose: Array,
        *,
        stale: bool,
        requests: tuple[ModeRequest, ...],
    ) -> BridgeCommand:
        self._seq += 1
        return BridgeCommand(
            t=t,
            seq=self._seq,
            device_seq=device_seq,
            T_base_tcp=pose.copy(),
            buttons=self._buttons,
            engaged=self._anchor is not None and not stale,
            stale=stale,
            identifying=self.identifying,
            constrained=self.constrained,
            mode_requests=requests,
            tripped=self._tripped,
        )
