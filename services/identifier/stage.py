"""The identifier's stage: every rule between its messages, pure, with time passed in.

`IdentifierStage.handle(msg, now)` takes a TcpState, a Wrench, an OperatorCommand or a
consumer's NodeStats and returns the `ConstraintEstimate`s to publish, in order;
`step(now)` is the timer. No bus, no thread, no clock of its own: the node
(services/identifier/node.py) subscribes, hands each message over from one worker thread (so
a fit never blocks the bus's callbacks), and publishes what comes back.

Samples: every ``sample_every``-th state, its TcpState joined with its Wrench by state seq
(whichever arrives first waits, at most `JOIN_BUFFER` of each kept); a state sampled twice
(a re-published TcpState) counts ``samples_duplicate``.

Demonstrations: the operator's identify level rising starts one (``demonstrations``),
falling ends it. Lock-step, a demonstration is keyed to simulated time (the samples stamped
between the two commands' stamps, `DemoRecorder`), and the final fit waits until every
sampled state up to the ending command's tick is in, at most ``final_wait_s`` of the
caller's clock (then ``fit_samples_late``), so runs with identification are repeatable.
Real time: every sample that arrives while recording, fitted at once when it ends. The
final estimate is stamped with the ending command's stamp (the reshaper waits for it);
``refit_every`` > 0 also fits every that many new samples while recording. Counted:
``fits.final``/``fits.refit``, ``fits_failed.final``/``fits_failed.refit``.

A preset estimate (a stored one, `--publish-estimate`): published once every consumer's
NodeStats has been seen, again every `PRESET_REPEAT_S` until each counts a constraint, and
at the latest after ``preset_timeout_s`` (``preset_published``); `preset_pending` tells the
node when the start-up publication is over.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from schemas import (
    ConstraintEstimate,
    Message,
    NodeStats,
    OperatorCommand,
    Pose,
    TcpState,
    Uncertainty,
    Wrench,
    budgets,
)
from schemas.convert import floats, pose_matrix, pose_msg, vec
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate as CoreEstimate
from services.identifier.identify import IdentificationError, identify

log = logging.getLogger(__name__)

DT = budgets.PERIOD_S  # [s] lock-step stamps are k * DT
JOIN_BUFFER = 256  # TcpStates (Wrenches) kept while their Wrench (TcpState) is on its way
FINAL_WAIT_S = 5.0  # [s] lock-step: longest wait for the samples of a demonstration's end
PRESET_CONSUMERS = ("reshaper", "controller")
PRESET_TIMEOUT_S = 30.0  # [s] longest wait for the consumers to count a preset estimate
PRESET_REPEAT_S = 2.0  # [s] re-publish a preset estimate not counted after this long


WIRE_DECIMALS = 12
"""The estimate's T0, line and lambda_bar are rounded to 1e-12 on the wire. The fit's last
bit depends on memory alignment inside OpenBLAS (the same samples refitted in one process can
differ by 1 ulp), which would make lock-step runs with identification differ at 1e-16 and
drift apart; 1e-12 (m, rad, unit vector components) is far below any physical meaning and
makes the published estimate, and every run after it, repeatable."""


def _q(values: Any) -> tuple[float, ...]:
    return floats(np.round(np.asarray(values, dtype=np.float64), WIRE_DECIMALS))


def estimate_msg(est: CoreEstimate, seq: int, stamp: float) -> ConstraintEstimate:
    """The core's estimate -> wire ConstraintEstimate (base-frame screw parameters)."""
    b, u = est.base, est.uncertainty
    T0 = np.array(est.T0, dtype=np.float64)
    T0[:3, 3] = np.round(T0[:3, 3], WIRE_DECIMALS)
    p0 = pose_msg(T0)
    t0 = Pose(position=p0.position, quaternion_xyzw=_q(p0.quaternion_xyzw))
    return ConstraintEstimate(
        seq=seq,
        stamp=stamp,
        t0=t0,
        line=_q(est.line),
        lambda_bar=_q(est.lambda_bar),
        rho=float(est.rho),
        kind=est.kind.value,  # type: ignore[arg-type]
        axis=floats(b.axis),
        point=None if b.point is None else floats(b.point),
        pitch=None if b.pitch is None else float(b.pitch),
        radius=None if b.radius is None else float(b.radius),
        uncertainty=Uncertainty(
            axis_deg=float(u.axis_deg),
            radius_m=None if u.radius_m is None else float(u.radius_m),
            pitch_m_per_rad=None if u.pitch_m_per_rad is None else float(u.pitch_m_per_rad),
        ),
        med=float(est.med),
        samples_used=int(est.samples_used),
        singular_value_ratio=float(est.singular_value_ratio),
    )


@dataclass(frozen=True)
class Sample:
    """One identification sample: TCP pose and wrench of one simulator state."""

    k: int  # state seq
    stamp: float  # state time [s] (simulator clock)
    T: np.ndarray  # (4, 4) T_base_tcp
    wrench: np.ndarray  # (6,) (f, n)


class DemoRecorder:
    """Which samples belong to a demonstration (node-side bookkeeping, no math).

    Keyed (lock-step): the demonstration is every sample with t_start <= stamp <= t_end, the
    stamps of the commands whose identify level rose and fell; a short history is kept so
    samples that arrived just before the start command still count. Unkeyed (real time, where
    command and state clocks differ): every sample that arrives while recording.
    """

    def __init__(self, history: int = 500, max_samples: int = 20000) -> None:
        self.history: deque[Sample] = deque(maxlen=history)
        self.max_samples = max_samples
        self.demo: list[Sample] | None = None
        self.t_start: float | None = None
        self.dropped = 0
        self.latest_k = -1
        self._seen: set[int] = set()

    def add(self, s: Sample) -> bool:
        """Add a sample; False for a state already sampled (a re-published TcpState)."""
        if s.k in self._seen:
            return False
        self._seen.add(s.k)
        if len(self._seen) > 4 * (self.history.maxlen or 1):
            self._seen = {k for k in self._seen if k > s.k - 2 * (self.history.maxlen or 1)}
        self.history.append(s)
        self.latest_k = max(self.latest_k, s.k)
        if self.demo is not None:
            if len(self.demo) < self.max_samples:
                self.demo.append(s)
            else:
                self.dropped += 1
        return True

    def start(self, t_start: float | None) -> None:
        self.t_start = t_start
        self.demo = [] if t_start is None else [s for s in self.history if s.stamp >= t_start]

    @property
    def recording(self) -> bool:
        return self.demo is not None

    def stop(self, t_end: float | None) -> list[Sample]:
        """End the demonstration: its samples in state order (keyed: within the stamps)."""
        demo, self.demo = self.demo or [], None
        if t_end is not None:
            lo = -float("inf") if self.t_start is None else self.t_start
            demo = [s for s in demo if lo <= s.stamp <= t_end]
        return sorted(demo, key=lambda s: s.k)

    def has_all(self, k_to: int, every: int) -> bool:
        """Every `every`-th state from the demonstration's start to k_to has been sampled."""
        if self.t_start is None:
            return self.latest_k >= k_to
        k0 = -(-int(round(self.t_start / DT)) // every) * every
        return all(k in self._seen for k in range(k0, k_to + 1, every))

    def snapshot(self) -> list[Sample]:
        return sorted(self.demo or [], key=lambda s: s.k)


def fit(
    samples: list[Sample], t_last: float, config: IdentifierConfig | None = None
) -> CoreEstimate:
    """The batch fit of a demonstration (services.identifier.identify)."""
    poses = np.array([s.T for s in samples])
    wrenches = np.array([s.wrench for s in samples])
    return identify(poses, wrenches, config, t_last=t_last)


def _trim(buf: dict[int, Any]) -> None:
    while len(buf) > JOIN_BUFFER:
        del buf[min(buf)]


@dataclass(frozen=True)
class IdentifierStageConfig:
    sample_every: int = budgets.IDENTIFIER_SAMPLE_EVERY  # keep every Nth state
    refit_every: int = 0  # samples between refits while recording (0: at the end only)
    max_samples: int = 20000
    final_wait_s: float = FINAL_WAIT_S  # [s] caller's clock
    fit: IdentifierConfig | None = None
    preset: ConstraintEstimate | None = None
    preset_consumers: tuple[str, ...] = PRESET_CONSUMERS
    preset_timeout_s: float = PRESET_TIMEOUT_S  # [s] caller's clock

    def __post_init__(self) -> None:
        if self.sample_every < 1:
            raise ValueError(f"sample_every must be >= 1, got {self.sample_every}")
        if self.refit_every < 0:
            raise ValueError(f"refit_every must be >= 0, got {self.refit_every}")


@dataclass
class _Preset:
    msg: ConstraintEstimate
    started: float | None = None  # caller's clock of the first look
    last: float | None = None  # when it was last published
    counted: dict[str, int] = field(default_factory=dict)  # consumer -> its `constraints`
    done: bool = False


@dataclass
class _PendingFinal:
    t_end: float  # the ending command's stamp
    k_end: int  # lock-step: the last sampled state of the ending tick
    since: float  # caller's clock when the demonstration ended


class IdentifierStage:
    """The identifier's rules (module docstring)."""

    service = "identifier"

    def __init__(self, cfg: IdentifierStageConfig = IdentifierStageConfig(),
                 lockstep: bool = False) -> None:
        self.cfg = cfg
        self.lockstep = lockstep
        self.counters: Counter[str] = Counter()
        self._wrenches: dict[int, Wrench] = {}
        self._tcps: dict[int, TcpState] = {}
        self._rec = DemoRecorder(max_samples=cfg.max_samples)
        self._identify_prev = False
        self._since_fit = 0
        self._pending: _PendingFinal | None = None
        self._seq = 0
        self._preset = None if cfg.preset is None else _Preset(cfg.preset)

    def all_counters(self) -> dict[str, int]:
        return dict(self.counters)

    # ---- inputs ------------------------------------------------------------------------
    def handle(self, msg: Message, now: float) -> list[ConstraintEstimate]:
        """One input at the caller's time `now` -> the estimates to publish."""
        if isinstance(msg, Wrench):
            return self._on_wrench(msg, now)
        if isinstance(msg, TcpState):
            return self._on_tcp(msg, now)
        if isinstance(msg, OperatorCommand):
            return self._on_command(msg, now)
        if isinstance(msg, NodeStats):
            return self._on_consumer_stats(msg, now)
        return []

    def step(self, now: float) -> list[ConstraintEstimate]:
        """The timer: a preset due, a lock-step final fit whose wait is over."""
        return self._preset_due(now) + self._final_due(now)

    def wants(self, msg: Message) -> bool:
        """Whether `msg` can matter: the TcpState and Wrench of a state that is not sampled
        cannot (a node may drop them before queueing them)."""
        if isinstance(msg, Wrench):
            return msg.state_seq % self.cfg.sample_every == 0
        if isinstance(msg, TcpState):
            return msg.answers_state_seq % self.cfg.sample_every == 0
        return True

    @property
    def preset_pending(self) -> bool:
        """A preset estimate is still being handed to its consumers (start-up)."""
        return self._preset is not None and not self._preset.done

    def _on_wrench(self, msg: Wrench, now: float) -> list[ConstraintEstimate]:
        k = msg.state_seq
        if not self.wants(msg):
            return []
        tcp = self._tcps.pop(k, None)
        if tcp is None:
            self._wrenches[k] = msg
            _trim(self._wrenches)
            return []
        return self._join(tcp, msg, now)

    def _on_tcp(self, msg: TcpState, now: float) -> list[ConstraintEstimate]:
        k = msg.answers_state_seq
        if not self.wants(msg):
            return []
        w = self._wrenches.pop(k, None)
        if w is None:
            self._tcps[k] = msg
            _trim(self._tcps)
            return []
        return self._join(msg, w, now)

    def _join(self, msg: TcpState, w: Wrench, now: float) -> list[ConstraintEstimate]:
        sample = Sample(msg.answers_state_seq, msg.stamp, pose_matrix(msg.pose),
                        np.concatenate([vec(w.force), vec(w.torque)]))
        out: list[ConstraintEstimate] = []
        if not self._rec.add(sample):
            self.counters["samples_duplicate"] += 1
        elif self._rec.recording:
            self._since_fit += 1
            if self.cfg.refit_every and self._since_fit >= self.cfg.refit_every:
                self._since_fit = 0
                samples = self._rec.snapshot()
                out += self._fit(samples, samples[-1].stamp, "refit")
        return out + self._final_due(now)

    def _on_command(self, msg: OperatorCommand, now: float) -> list[ConstraintEstimate]:
        want = msg.buttons.identify
        prev, self._identify_prev = self._identify_prev, want
        if want and not prev:
            self._rec.start(msg.stamp if self.lockstep else None)
            self._since_fit = 0
            self.counters["demonstrations"] += 1
            log.info("identification started (operator command seq %d)", msg.seq)
        elif prev and not want:
            k_end = int(round(msg.stamp / DT)) // self.cfg.sample_every * self.cfg.sample_every
            self._pending = _PendingFinal(msg.stamp, k_end, now)
            return self._final_due(now)
        return []

    # ---- the final fit -------------------------------------------------------------------
    def _final_due(self, now: float) -> list[ConstraintEstimate]:
        p = self._pending
        if p is None:
            return []
        if self.lockstep and not self._rec.has_all(p.k_end, self.cfg.sample_every):
            if now - p.since < self.cfg.final_wait_s:
                return []
            self.counters["fit_samples_late"] += 1
        self._pending = None
        samples = self._rec.stop(p.t_end if self.lockstep else None)
        return self._fit(samples, p.t_end, "final")

    def _fit(self, samples: list[Sample], stamp: float, why: str) -> list[ConstraintEstimate]:
        try:
            est = fit(samples, samples[-1].stamp if samples else stamp, self.cfg.fit)
        except (IdentificationError, ValueError, np.linalg.LinAlgError) as exc:
            self.counters[f"fits_failed.{why}"] += 1
            log.warning("identification (%s, %d samples) failed: %s", why, len(samples), exc)
            return []
        self.counters[f"fits.{why}"] += 1
        log.info("constraint (%s, %d samples): %s, axis %s, point %s, pitch %s", why,
                 len(samples), est.kind.value, np.round(est.base.axis, 4),
                 None if est.base.point is None else np.round(est.base.point, 4),
                 est.base.pitch)
        return [estimate_msg(est, self._next_seq(), stamp)]

    def _next_seq(self) -> int:
        n, self._seq = self._seq, self._seq + 1
        return n

    # ---- a preset estimate ---------------------------------------------------------------
    def _on_consumer_stats(self, msg: NodeStats, now: float) -> list[ConstraintEstimate]:
        p = self._preset
        if p is None or msg.service not in self.cfg.preset_consumers:
            return []
        p.counted[msg.service] = int(msg.counters.get("constraints", 0))
        return self._preset_due(now)

    def _preset_due(self, now: float) -> list[ConstraintEstimate]:
        p = self._preset
        if p is None or p.done:
            return []
        if p.started is None:
            p.started = now
        want = set(self.cfg.preset_consumers)
        up = want <= p.counted.keys()
        if p.last is not None and up and all(p.counted[s] >= 1 for s in want):
            log.info("preset estimate (%s) in force at %s", p.msg.kind, ", ".join(sorted(want)))
            p.done = True
            return []
        late = now - p.started >= self.cfg.preset_timeout_s
        out: list[ConstraintEstimate] = []
        if (up or late) and (p.last is None or now - p.last >= PRESET_REPEAT_S):
            stamp = 0.0 if self.lockstep else now
            out.append(p.msg.model_copy(update={"seq": self._next_seq(), "stamp": stamp}))
            self.counters["preset_published"] += 1
            p.last = now
        if late:
            log.warning("preset estimate: %s did not count it within %.0f s; going on",
                        ", ".join(sorted(s for s in want if p.counted.get(s, 0) < 1)),
                        self.cfg.preset_timeout_s)
            p.done = True
        return out

    def give_up_preset(self, now: float) -> list[ConstraintEstimate]:
        """The node stops during start-up: publish the preset once if it never was."""
        p = self._preset
        if p is None or p.done:
            return []
        p.done = True
        if p.last is not None:
            return []
        self.counters["preset_published"] += 1
        return [p.msg.model_copy(update={"seq": self._next_seq(),
                                         "stamp": 0.0 if self.lockstep else now})]
