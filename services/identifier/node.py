"""Identifier node: TCP state + wrench during a demonstration -> constraint estimate.

Inputs ``state/tcp`` and ``state/wrench`` (joined by state seq, every ``--sample-every``-th
state kept), ``operator/command`` (its ``buttons.identify`` level: rising edge starts a
demonstration, falling edge ends it). Output ``identifier/constraint``: a batch fit of the
demonstration (services.identifier.identify) when it ends, stamped with the ending command's
stamp, and optionally a refit every ``--refit-every`` new samples while it runs.

Lock-step: the demonstration is keyed to simulated time (samples with stamps between the
start and end commands' stamps), and the reshaper waits for the estimate stamped with the
end command's time before it goes on, so runs with identification are repeatable.

``--publish-estimate FILE`` (env IDENTIFIER_PUBLISH_ESTIMATE): at start-up, publish a
previously identified estimate (`load_estimate`: the wire message as JSON, e.g. the demo's
``summary.json`` ``estimate``, or the object of ``screwrail identify --json``) on this key,
stamp 0, once the consumers (reshaper, controller) are up, until their NodeStats count it
(at most `PRESET_TIMEOUT_S`); only then does this node publish its first NodeStats, so a
simulator waiting for the identifier (SIM_WAIT_FOR) starts with the constraint in force.

``--grasp-stiffness KT KR`` (env IDENTIFIER_GRASP_STIFFNESS, "KT KR" or empty = rigid): the
grasp's stated stiffness [N/m, N m/rad]; the fit corrects the poses for the grasp's deflection
(services/identifier/compliance.py). docker-compose.yml states the simulated gripper's.
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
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
    decode_as,
    encode,
)
from schemas.convert import floats, pose_matrix, pose_msg, vec
from schemas.errors import SchemaError
from schemas.robot_limits import check_tcp, check_wrench
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env
from screwrail.runtime.node import Node, serve
from services.identifier.compliance import grasp_config
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate as CoreEstimate
from services.identifier.identify import IdentificationError, identify

log = logging.getLogger(__name__)

SERVICE = "identifier"
WRENCH_BUFFER = 256
DT = budgets.PERIOD_S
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


def _trim(buf: dict[int, Any]) -> None:
    while len(buf) > WRENCH_BUFFER:
        del buf[min(buf)]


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


def parse_stiffness(text: str | None) -> tuple[float, float] | None:
    """ "KT KR" (N/m, N m/rad; comma or space separated) -> (KT, KR); empty/None -> None."""
    if not text or not text.strip():
        return None
    parts = text.replace(",", " ").split()
    try:
        kt, kr = (float(x) for x in parts)
    except ValueError as exc:
        raise ValueError(f"grasp stiffness must be two numbers 'KT KR', got {text!r}") from exc
    if not (kt > 0 and kr > 0 and np.isfinite(kt) and np.isfinite(kr)):
        raise ValueError(f"grasp stiffness must be positive and finite, got {text!r}")
    return kt, kr


def _vec(obj: Mapping[str, Any], name: str) -> tuple[float, ...]:
    return tuple(float(v) for v in obj[name])


def _opt(obj: Mapping[str, Any], name: str) -> Any:
    return obj.get(name)


def estimate_from_identify_json(obj: Mapping[str, Any]) -> ConstraintEstimate:
    """The object of `screwrail identify --json` (services/identifier/cli.py) -> the wire
    message (seq 0, stamp 0)."""
    t0, u = obj["T0"], obj["uncertainty"]
    point = _opt(obj, "point")
    return ConstraintEstimate(
        seq=0, stamp=0.0,
        t0=Pose(position=_vec(t0, "position"), quaternion_xyzw=_vec(t0, "quaternion_xyzw")),
        line=_vec(obj, "line"), lambda_bar=_vec(obj, "lambda_bar"), rho=float(obj["rho"]),
        kind=obj["type"], axis=_vec(obj, "axis"),
        point=None if point is None else tuple(float(v) for v in point),
        pitch=_opt(obj, "pitch"), radius=_opt(obj, "radius"),
        uncertainty=Uncertainty(axis_deg=u["axis_deg"], radius_m=_opt(u, "radius_m"),
                                pitch_m_per_rad=_opt(u, "pitch_m_per_rad")),
        med=obj["med"], samples_used=obj["samples_used"],
        singular_value_ratio=obj["singular_value_ratio"],
    )


def load_estimate(path: Path) -> ConstraintEstimate:
    """A stored estimate: a wire ConstraintEstimate as JSON (alone, or as ``estimate`` of the
    demo's summary.json) or the object of `screwrail identify --json`. Checked as a received
    message is (schema, unit axis, unit line); ValueError names the file and the problem."""
    try:
        obj = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable JSON file: {exc}") from exc
    if isinstance(obj, dict) and isinstance(obj.get("estimate"), dict):
        obj = obj["estimate"]
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(obj).__name__}")
    try:
        if obj.get("type") == "constraint_estimate":
            return decode_as(ConstraintEstimate, json.dumps(obj).encode())
        return decode_as(ConstraintEstimate, encode(estimate_from_identify_json(obj)))
    except (SchemaError, KeyError, TypeError, ValueError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise ValueError(f"{path}: not a constraint estimate ({why})") from exc


class IdentifierNode(Node):
    """Thin node around `services.identifier.identify`; `preset`: an estimate to publish at
    start-up (module docstring)."""

    def __init__(
        self, cfg: NodeConfig, bus: Bus, sample_every: int = 10, refit_every: int = 0,
        max_samples: int = 20000, preset: ConstraintEstimate | None = None,
        preset_consumers: tuple[str, ...] = PRESET_CONSUMERS,
        preset_timeout_s: float = PRESET_TIMEOUT_S,
        config: IdentifierConfig | None = None,
    ) -> None:
        super().__init__(cfg, bus)
        self.config = config
        self.sample_every = max(1, sample_every)
        self.refit_every = refit_every
        self.lockstep = cfg.clock == "lockstep"
        self._mu = threading.Condition()
        self._wrenches: dict[int, Wrench] = {}
        self._tcps: dict[int, TcpState] = {}  # TcpState whose wrench has not arrived yet
        self._rec = DemoRecorder(max_samples=max_samples)
        self._identify_prev = False
        self._since_fit = 0
        self._k = self.key(ConstraintEstimate)
        self.subscribe(Wrench, self._on_wrench, check_wrench)
        self.subscribe(TcpState, self._on_tcp, check_tcp)
        self.subscribe(OperatorCommand, self._on_command)
        self.preset = preset
        self.preset_consumers = preset_consumers
        self.preset_timeout_s = preset_timeout_s
        self._counted: dict[str, int] = {}  # consumer -> its NodeStats `constraints`
        if preset is not None:
            for svc in preset_consumers:
                self.bus.subscribe(self.key(NodeStats, svc), self._on_consumer_stats)

    # ---- a preset estimate -----------------------------------------------------------
    def _on_consumer_stats(self, key: str, msg: Message) -> None:
        if isinstance(msg, NodeStats):
            with self._mu:
                self._counted[msg.service] = int(msg.counters.get("constraints", 0))
                self._mu.notify_all()

    def run(self) -> None:
        if self.preset is not None:
            self.publish_preset(self.preset)
        super().run()

    def publish_preset(self, est: ConstraintEstimate) -> bool:
        """Publish `est` once every consumer is up (its NodeStats seen), again every
        PRESET_REPEAT_S until each counts a constraint; True when they all did. After the
        timeout (or a stop) it gives up, having published at least once."""
        want = set(self.preset_consumers)
        deadline = time.monotonic() + self.preset_timeout_s
        last: float | None = None
        while True:
            with self._mu:
                counted = dict(self._counted)
            up = want <= counted.keys()
            if last is not None and up and all(counted[s] >= 1 for s in want):
                log.info("preset estimate (%s) in force at %s", est.kind, ", ".join(sorted(want)))
                return True
            now = time.monotonic()
            late = now >= deadline or self.stop_event.is_set()
            if (up or late) and (last is None or now - last >= PRESET_REPEAT_S):
                stamp = 0.0 if self.lockstep else now
                self.bus.publish(self._k, est.model_copy(
                    update={"seq": self.next_seq(self._k), "stamp": stamp}))
                self.count("preset_published")
                last = now
            if late:
                log.warning("preset estimate: %s did not count it within %.0f s; going on",
                            ", ".join(sorted(s for s in want if counted.get(s, 0) < 1)),
                            self.preset_timeout_s)
                return False
            with self._mu:
                self._mu.wait(0.05)

    def _on_wrench(self, msg: Wrench) -> None:
        k = msg.state_seq
        if k % self.sample_every:
            return
        with self._mu:
            tcp = self._tcps.pop(k, None)
            if tcp is None:
                self._wrenches[k] = msg
                _trim(self._wrenches)
                return
        self._join(tcp, msg)

    def _on_tcp(self, msg: TcpState) -> None:
        """Joined with the wrench of the same state, whichever arrives first (callbacks of
        different keys may run on different Zenoh threads)."""
        k = msg.answers_state_seq
        if k % self.sample_every:
            return
        with self._mu:
            w = self._wrenches.pop(k, None)
            if w is None:
                self._tcps[k] = msg
                _trim(self._tcps)
                return
        self._join(msg, w)

    def _join(self, msg: TcpState, w: Wrench) -> None:
        k = msg.answers_state_seq
        refit = False
        with self._mu:
            added = self._rec.add(Sample(k, msg.stamp, pose_matrix(msg.pose),
                                         np.concatenate([vec(w.force), vec(w.torque)])))
            self._mu.notify_all()
            if not added:
                self.count("samples_duplicate")
            elif self._rec.recording:
                self._since_fit += 1
                refit = bool(self.refit_every) and self._since_fit >= self.refit_every
        if refit:
            with self._mu:
                self._since_fit = 0
                samples = self._rec.snapshot()
            self._publish_fit(samples, samples[-1].stamp, "refit")

    def _on_command(self, msg: OperatorCommand) -> None:
        want = msg.buttons.identify
        with self._mu:
            prev, self._identify_prev = self._identify_prev, want
        if want and not prev:
            with self._mu:
                self._rec.start(msg.stamp if self.lockstep else None)
                self._since_fit = 0
            self.count("demonstrations")
            log.info("identification started (operator command seq %d)", msg.seq)
        elif prev and not want:
            threading.Thread(target=self._final, args=(msg.stamp,), daemon=True,
                             name="identifier-fit").start()

    def _final(self, t_end: float) -> None:
        """End of a demonstration: wait (lock-step) until the state of the ending tick is in,
        fit, publish with stamp = the ending command's stamp (the reshaper waits for it)."""
        with self._mu:
            if self.lockstep:
                k_end = int(round(t_end / DT)) // self.sample_every * self.sample_every
                ready = lambda: self._rec.has_all(k_end, self.sample_every)  # noqa: E731
                if not self._mu.wait_for(ready, timeout=5.0):
                    self.count("fit_samples_late")
            samples = self._rec.stop(t_end if self.lockstep else None)
        self._publish_fit(samples, t_end, "final")

    def _publish_fit(self, samples: list[Sample], stamp: float, why: str) -> None:
        try:
            est = fit(samples, samples[-1].stamp if samples else stamp, self.config)
        except (IdentificationError, ValueError, np.linalg.LinAlgError) as exc:
            self.count(f"fits_failed.{why}")
            log.warning("identification (%s, %d samples) failed: %s", why, len(samples), exc)
            return
        self.bus.publish(self._k, estimate_msg(est, self.next_seq(self._k), stamp))
        self.count(f"fits.{why}")
        log.info("constraint (%s, %d samples): %s, axis %s, point %s, pitch %s", why,
                 len(samples), est.kind.value, np.round(est.base.axis, 4),
                 None if est.base.point is None else np.round(est.base.point, 4),
                 est.base.pitch)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--sample-every", type=int, default=10,
                        help="keep every Nth state (1 kHz -> 100 Hz by default)")
    parser.add_argument("--refit-every", type=int, default=0,
                        help="refit after this many new samples while identifying (0 = only "
                        "at the end of the demonstration)")
    parser.add_argument("--publish-estimate", type=Path,
                        default=env("IDENTIFIER_PUBLISH_ESTIMATE") or None,
                        help="publish this stored estimate at start-up (JSON: the wire message, "
                        "the demo's summary.json, or `screwrail identify --json`; env "
                        "IDENTIFIER_PUBLISH_ESTIMATE)")
    parser.add_argument("--grasp-stiffness", default=env("IDENTIFIER_GRASP_STIFFNESS"),
                        metavar="'KT KR'",
                        help="stated grasp stiffness [N/m, N m/rad]: correct the poses for the "
                        "grasp's deflection before the fit (empty: rigid grasp; env "
                        "IDENTIFIER_GRASP_STIFFNESS)")


def run(args: argparse.Namespace) -> int:
    try:
        config = grasp_config(parse_stiffness(args.grasp_stiffness))
    except ValueError as exc:
        log.error("--grasp-stiffness: %s", exc)
        return 2
    preset = None
    if args.publish_estimate is not None:
        try:
            preset = load_estimate(args.publish_estimate)
        except ValueError as exc:
            log.error("--publish-estimate: %s", exc)
            return 2
    return serve(
        node_config(SERVICE, args),
        lambda c, b: IdentifierNode(c, b, args.sample_every, args.refit_every, preset=preset,
                                    config=config),
    )
