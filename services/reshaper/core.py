"""Reshaper core: operator command -> setpoint on the constraint (paper III-C, eqs. 14-16, 18).

Pure: numpy in, numpy out; time is an argument (the receiver's clock). Call `update` on every
operator command and on a timer (so that a silence becomes a hold); 50 Hz is the design rate.

Modes of the output (`ReshapedSetpoint` flags):
- constrained: T_des = T0 exp(P lam_cmd + (I - P) lam_bar) (eqs. 14-16) on the constraint
  line in force, lam_des = log(T0^-1 T_des) (eq. 18), both with the anchor T0 of that line.
- passthrough: no constraint, or the operator asked for unconstrained motion: T_des = T_cmd.
  T0 is then a passthrough anchor (the pose where passthrough began, moved to the current
  command when the rotation from it passes `reanchor_angle`), lam_des = log(T0^-1 T_des).
- holding: no fresh command (none newer than `stale_after`, or the bridge flagged it stale:
  also `stale`), or enable released. The hold rule (the controller's stale-setpoint rule
  too): hold the robot's MEASURED TCP pose at the moment the hold begins (`update`'s
  `measured`, the latest TcpState), not the last setpoint the arm was still lagging, so
  the arm stops where it is and nothing moves when commands resume (they blend in from
  there). Without a measured pose the last setpoint is repeated.
- blending: a hand-over (handover.py) is in progress: the setpoint is moving from where it
  was to the new target at bounded extra speed. After a constraint arrives or changes, the
  mode switches or commands resume, it is not on the line yet (on_line False); after a
  re-anchor it moves along the line (on_line True, alpha not yet the command's).

Branch of log (docs/architecture.md): lam_cmd = log(T0^-1 T_cmd) is taken relative to the anchor
in force. Whenever the projected path point's rotation from the anchor passes
`reanchor_angle`, the anchor moves to that point (ConstraintLine.reanchored) and the path
parameter offset accumulates, so `alpha` is continuous over any number of turns while every
log stays far from rotation pi. The projection of an off-path command depends on the anchor
(log is not linear), so the new anchor's target differs a little from the old one's: that
step is blended along the line (PathHandover), so the setpoint never leaves it. (Re-anchoring
a line with lam_perp != 0 also moves the path itself by O(|lam_perp| |alpha l|), BCH.)

A new constraint is first used from its own T0, on the principal branch: if the current
command is more than pi of rotation away from that T0 along the path, the turn count is
ambiguous and the principal branch is taken (send a T0 near the current pose instead).
A command so far off the path that its projection is beyond reanchor_angle even after
re-anchoring goes to the path point found last (see `_project_tracked`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3
from services.reshaper.config import ReshaperConfig
from services.reshaper.handover import (
    Handover,
    PathHandover,
    start_handover,
    start_path_handover,
)

Array = NDArray[np.float64]

RIGID_TOLERANCE = 1e-6  # orthonormality tolerance of an accepted command pose
REANCHOR_ITERATIONS = 3  # re-projections after re-anchoring within one update


class ReshaperError(ValueError):
    """Invalid input to the reshaper core (the node's edge validation should catch it first)."""


class Mode(StrEnum):
    CONSTRAINED = "constrained"
    PASSTHROUGH = "passthrough"


@dataclass(frozen=True)
class OperatorInput:
    """One operator command as the reshaper needs it (from schemas.OperatorCommand)."""

    T_cmd: Array  # (4, 4) absolute desired TCP pose, base frame
    constrained: bool  # operator asked for constrained motion
    enable: bool  # dead-man switch; False -> hold
    seq: int  # OperatorCommand.seq; only increasing seq are accepted
    stale: bool = False  # the bridge's own staleness flag; True -> hold


@dataclass(frozen=True, eq=False)
class ReshapedSetpoint:
    """The reshaper's output for the controller (schemas.Setpoint on the wire)."""

    t: float  # [s] time of the update that produced it (receiver's clock)
    T_des: Array  # (4, 4) desired TCP pose, base frame (T_proj, eq. 16, when on the line)
    T0: Array  # (4, 4) anchor of lam_des, base frame (the line's T0 when constrained)
    lambda_des: Array  # (6,) log(T0^-1 T_des) (v [m], w [rad]), T0 body frame (eq. 18)
    lambda_dot_des: Array  # (6,) [1/s] backward difference of lambda_des over the last update,
    #   the previous setpoint re-expressed in this T0 (no spike at a re-anchor); 0 if holding.
    #   The paper's setpoint control uses 0 (eq. 20); this is for an optional feed-forward.
    line: se3.ConstraintLine | None  # the constraint line in force (T0 = line.T0); None if not
    alpha: float  # continuous path parameter from the source constraint's T0; 0 if not
    alpha_local: float  # path parameter on `line` (line.alpha_of(lambda_des) when on it)
    mode: Mode
    holding: bool  # the last setpoint is repeated (enable released or no fresh command)
    stale: bool  # holding because the operator commands stopped or were flagged stale
    blending: bool  # a hand-over toward the target is in progress
    on_line: bool  # constrained and exactly on `line`: lambda_des = line.lambda_at(alpha_local)
    anchor_changed: bool  # T0 differs from the previous setpoint's T0 (re-anchor / switch)
    answers_seq: int  # seq of the operator command this setpoint answers (-1: none yet)

    @property
    def constrained(self) -> bool:
        return self.mode is Mode.CONSTRAINED

    @property
    def passthrough(self) -> bool:
        return self.mode is Mode.PASSTHROUGH


def _same_line(a: se3.ConstraintLine | None, b: se3.ConstraintLine | None) -> bool:
    if a is b:
        return True
    if a is None or b is None:
        return False
    return bool(
        a.rho == b.rho
        and np.array_equal(a.T0, b.T0)
        and np.array_equal(a.line, b.line)
        and np.array_equal(a.lambda_bar, b.lambda_bar)
    )


class Reshaper:
    """Projection filter with hand-over, hold and branch tracking (paper III-C).

    Public state is only what `update` returns; the instance is not thread-safe.
    """

    def __init__(self, config: ReshaperConfig | None = None) -> None:
        self.config = config or ReshaperConfig()
        self._last: ReshapedSetpoint | None = None
        self._cmd: OperatorInput | None = None
        self._cmd_t = -math.inf  # [s] receiver time the current command was accepted
        self._t = -math.inf  # [s] time of the last update
        self._source: se3.ConstraintLine | None = None  # latest constraint passed in
        self._anchored: se3.ConstraintLine | None = None  # anchored copy of _anchored_for
        self._anchored_for: se3.ConstraintLine | None = None
        self._alpha_offset = 0.0  # alpha of _anchored's T0 on the source line
        self._pass_T0: Array | None = None
        self._mode: Mode | None = None  # mode of the last active (non-holding) output
        self._handover: Handover | None = None  # group blend (may leave the line)
        self._path_handover: PathHandover | None = None  # along-line blend (re-anchoring)
        self._holding = True

    # --- public -------------------------------------------------------------------------
    def seed(self, T_current: ArrayLike, t: float) -> ReshapedSetpoint:
        """Start (or restart) holding at the robot's current TCP pose, so the next command
        blends in. Forgets the last command: call it when the operator bridge restarts (its
        seq may start again) or the controller re-enables; the constraint is kept."""
        T = self._check_pose(T_current, "seed pose")
        self._check_time(t)
        self._t = t
        self._cmd, self._cmd_t = None, -math.inf
        self._mode = Mode.PASSTHROUGH
        self._pass_T0 = T
        self._handover = None
        self._path_handover = None
        self._holding = True
        self._last = ReshapedSetpoint(
            t, T, T, np.zeros(6), np.zeros(6), None, 0.0, 0.0, Mode.PASSTHROUGH,
            holding=True, stale=False, blending=False, on_line=False, anchor_changed=True,
            answers_seq=-1,
        )
        return self._last

    def update(
        self,
        t: float,
        command: OperatorInput | None,
        constraint: se3.ConstraintLine | None,
        measured: ArrayLike | None = None,
    ) -> ReshapedSetpoint | None:
        """One reshaper step at time t [s] (eqs. 14-16, 18).

        command: the newest operator command (None or a repeated seq: nothing new).
        constraint: the current constraint estimate (None: none identified / cleared).
        measured: (4, 4) the robot's latest measured TCP pose (base frame), if known: a
            hold that begins at this update holds it (module docstring, hold rule).
        Returns None only before the first command when `seed` was never called.
        """
        self._check_time(t)
        self._t = t
        if command is not None and (self._cmd is None or command.seq > self._cmd.seq):
            T_cmd = self._check_pose(command.T_cmd, f"operator command seq {command.seq}")
            self._cmd = replace(command, T_cmd=T_cmd)
            self._cmd_t = t
        if not _same_line(constraint, self._source):
            self._source = constraint

        cmd = self._cmd
        fresh = cmd is not None and not cmd.stale and t - self._cmd_t <= self.config.stale_after
        if cmd is None or not fresh or not cmd.enable:
            return self._hold(t, stale=not fresh, measured=measured)
        return self._active(t, cmd)

    # --- internals ----------------------------------------------------------------------
    def _hold(self, t: float, stale: bool, measured: ArrayLike | None = None
              ) -> ReshapedSetpoint | None:
        starting = not self._holding
        self._holding = True
        if self._last is None:
            return None
        if starting and measured is not None:
            # the hold rule: stop where the robot is (its T0 kept, lambda re-expressed)
            T = self._check_pose(measured, "measured TCP pose")
            self._last = replace(
                self._last, t=t, T_des=T, lambda_des=se3.log(se3.inverse(self._last.T0) @ T),
                lambda_dot_des=np.zeros(6), holding=True, stale=stale, blending=False,
                on_line=False, anchor_changed=False,
            )
            self._handover = None
            self._path_handover = None
            return self._last
        self._last = replace(
            self._last, t=t, lambda_dot_des=np.zeros(6), holding=True, stale=stale,
            blending=False, anchor_changed=False,
        )  # on_line kept: the held setpoint is where it was
        return self._last

    def _active(self, t: float, cmd: OperatorInput) -> ReshapedSetpoint:
        cfg = self.config
        mode = Mode.CONSTRAINED if cmd.constrained and self._source is not None else (
            Mode.PASSTHROUGH
        )
        new_line = mode is Mode.CONSTRAINED and self._anchored_for is not self._source
        switching = self._holding or mode is not self._mode or new_line
        T_from: Array | None = None
        if self._last is not None and switching:
            T_from = self._last.T_des if self._holding else self._old_output(cmd.T_cmd, t)
        prev_T0 = None if self._last is None else self._last.T0

        if switching:
            self._path_handover = None  # a group hand-over from the old output takes over
        if mode is Mode.CONSTRAINED:
            if new_line:
                self._anchor_new()
            first_line = self._anchored
            assert first_line is not None
            old_offset = self._path_offset(t)
            alpha_target, alpha_first = self._project_tracked(cmd.T_cmd)
            anchored = self._anchored
            assert anchored is not None
            if anchored is not first_line and not switching and self._last is not None:
                # Re-anchored: continue from the old path point, along the line.
                T_old = first_line.pose_at(alpha_first + old_offset)
                alpha_from = float(anchored.alpha_of(anchored.lambda_of_pose(T_old)))
                self._path_handover = start_path_handover(
                    alpha_from - alpha_target, T_old, anchored.pose_at(alpha_target), t,
                    cfg.handover_min_time, cfg.handover_linear_speed,
                    cfg.handover_angular_speed,
                )
            alpha_local = alpha_target + self._path_offset(t)
            T_target = anchored.pose_at(alpha_local)
        else:
            lam_cmd = np.zeros(6)
            if self._mode is Mode.PASSTHROUGH and self._pass_T0 is not None:
                lam_cmd = se3.log(se3.inverse(self._pass_T0) @ cmd.T_cmd)
                if float(np.linalg.norm(lam_cmd[3:])) > cfg.reanchor_angle:
                    self._pass_T0, lam_cmd = None, np.zeros(6)
            if self._mode is not Mode.PASSTHROUGH or self._pass_T0 is None:
                self._pass_T0 = cmd.T_cmd  # (re-)anchor the passthrough frame
            T_target, alpha_local = cmd.T_cmd, 0.0

        if T_from is not None:
            self._handover = start_handover(
                T_from, T_target, t, cfg.handover_min_time,
                cfg.handover_linear_speed, cfg.handover_angular_speed,
            )
        T_des = self._blend(T_target, t)
        off_line = self._handover is not None
        blending = off_line or self._path_handover is not None

        if mode is Mode.CONSTRAINED:
            assert self._anchored is not None
            line: se3.ConstraintLine | None = self._anchored
            T0 = self._anchored.T0
            lam = (
                self._anchored.lambda_of_pose(T_des)
                if off_line
                else self._anchored.lambda_at(alpha_local)
            )
            alpha = self._alpha_offset + alpha_local
        else:
            assert self._pass_T0 is not None
            line, T0, alpha = None, self._pass_T0, 0.0
            lam = se3.log(se3.inverse(T0) @ T_des) if off_line else lam_cmd

        lam = np.asarray(lam, dtype=np.float64)
        anchor_changed = prev_T0 is None or not np.array_equal(prev_T0, T0)
        lam_dot = np.zeros(6)
        if self._last is not None and t > self._last.t:
            lam_prev = (
                se3.log(se3.inverse(T0) @ self._last.T_des)
                if anchor_changed
                else self._last.lambda_des
            )
            lam_dot = (lam - lam_prev) / (t - self._last.t)
        self._mode = mode
        self._holding = False
        self._last = ReshapedSetpoint(
            t, T_des, T0, lam, lam_dot, line, float(alpha),
            float(alpha_local), mode, holding=False, stale=False, blending=blending,
            on_line=mode is Mode.CONSTRAINED and not off_line, anchor_changed=anchor_changed,
            answers_seq=cmd.seq,
        )
        return self._last

    def _blend(self, T_target: Array, t: float) -> Array:
        """Apply the hand-over in progress (if any) to the target; drop it when done."""
        if self._handover is None:
            return T_target
        if self._handover.done(t):
            self._handover = None
            return T_target
        return self._handover.apply(T_target, t)

    def _old_output(self, T_cmd: Array, t: float) -> Array:
        """What the previous (active) state would output now for T_cmd: the blend's start."""
        if self._mode is Mode.CONSTRAINED and self._anchored is not None:
            line = self._anchored
            alpha = float(line.alpha_of(line.lambda_of_pose(T_cmd))) + self._path_offset(t)
            T = line.pose_at(alpha)
        else:
            T = T_cmd
        if self._handover is not None and not self._handover.done(t):
            return self._handover.apply(T, t)
        return T

    def _path_offset(self, t: float) -> float:
        """The along-line hand-over's offset at t (0 when none; dropped when done)."""
        if self._path_handover is None:
            return 0.0
        if self._path_handover.done(t):
            self._path_handover = None
            return 0.0
        return self._path_handover.offset(t)

    def _anchor_new(self) -> None:
        """Take a new constraint into force (anchored near the command by the next projection)."""
        assert self._source is not None
        self._anchored_for = self._source
        self._anchored = self._source
        self._alpha_offset = 0.0

    def _project_tracked(self, T_cmd: Array) -> tuple[float, float]:
        """(alpha of T_proj on the anchored line (eqs. 14-16), alpha on the line before).

        While the projected point's rotation from the anchor exceeds reanchor_angle, the
        anchor moves to that point (ConstraintLine.reanchored) and the command is projected
        again from there (up to REANCHOR_ITERATIONS times; a command still beyond is taken to
        the last such point itself, alpha = 0). The second item is the alpha the line in
        force before this call gave (equal to the first when nothing moved).
        """
        line = self._anchored
        assert line is not None
        alpha = alpha_first = float(line.alpha_of(line.lambda_of_pose(T_cmd)))
        for k in range(REANCHOR_ITERATIONS + 1):
            if float(line.rotation_at(alpha)) <= self.config.reanchor_angle:
                break
            line = line.reanchored(alpha)
            self._alpha_offset += alpha
            alpha = 0.0 if k == REANCHOR_ITERATIONS else float(
                line.alpha_of(line.lambda_of_pose(T_cmd)))
        self._anchored = line
        return alpha, alpha_first

    def _check_time(self, t: float) -> None:
        if not math.isfinite(t):
            raise ReshaperError(f"time must be finite, got {t}")
        if t < self._t:
            raise ReshaperError(f"time went backwards: {t} after {self._t}")

    @staticmethod
    def _check_pose(T: ArrayLike, what: str) -> Array:
        T = np.array(T, dtype=np.float64)
        if not se3.is_rigid_transform(T, RIGID_TOLERANCE):
            raise ReshaperError(f"{what} is not a finite rigid 4x4 transform: {T.tolist()}")
        return T
