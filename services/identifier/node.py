"""Identifier node: TCP state + wrench during a demonstration -> constraint estimate.

Every rule below lives in the identifier's stage (services/identifier/stage.py); the node
subscribes, hands each message to the stage from one worker thread and publishes what it
returns.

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
import queue
import threading
import time
from collections.abc import Callable, Mapping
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
    decode_as,
    encode,
)
from schemas.errors import SchemaError
from schemas.robot_limits import check_tcp, check_wrench
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.environment import env
from screwrail.runtime.node import Node, serve
from services.identifier.compliance import grasp_config
from services.identifier.config import IdentifierConfig
from services.identifier.stage import (
    PRESET_CONSUMERS,
    PRESET_TIMEOUT_S,
    IdentifierStage,
    IdentifierStageConfig,
)

log = logging.getLogger(__name__)

SERVICE = "identifier"
INBOX_SIZE = 8192  # messages queued for the stage (a long fit: ~2 s of samples and commands)
TIMER_S = 0.05  # [s] the stage's timer (a preset due, a lock-step final fit's wait)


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
    """Thin node around `services.identifier.stage.IdentifierStage`: subscribe, hand every
    message to the stage from one worker thread (a fit never blocks the bus), publish what it
    returns; `preset`: an estimate to publish at start-up (module docstring)."""

    def __init__(
        self, cfg: NodeConfig, bus: Bus, sample_every: int = 10, refit_every: int = 0,
        max_samples: int = 20000, preset: ConstraintEstimate | None = None,
        preset_consumers: tuple[str, ...] = PRESET_CONSUMERS,
        preset_timeout_s: float = PRESET_TIMEOUT_S,
        config: IdentifierConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(cfg, bus)
        self.stage = IdentifierStage(IdentifierStageConfig(
            sample_every=max(1, sample_every), refit_every=refit_every,
            max_samples=max_samples, fit=config, preset=preset,
            preset_consumers=preset_consumers, preset_timeout_s=preset_timeout_s),
            lockstep=cfg.clock == "lockstep")
        self._clock = clock
        self._stage_lock = threading.Lock()
        self._inbox: queue.Queue[Message] = queue.Queue(maxsize=INBOX_SIZE)
        self.subscribe(Wrench, self._put, check_wrench)
        self.subscribe(TcpState, self._put, check_tcp)
        self.subscribe(OperatorCommand, self._put)
        if preset is not None:
            for svc in preset_consumers:
                self.bus.subscribe(self.key(NodeStats, svc), self._on_consumer_stats)
        self._worker = threading.Thread(target=self._work, daemon=True, name="identifier-stage")
        self._worker.start()

    def _on_consumer_stats(self, key: str, msg: Message) -> None:
        if isinstance(msg, NodeStats):
            self._put(msg)

    def _put(self, msg: Message) -> None:
        if not self.stage.wants(msg):
            return
        try:
            self._inbox.put_nowait(msg)
        except queue.Full:
            self.count("inbox_full")

    def _work(self) -> None:
        last_step = -float("inf")
        while not self.stop_event.is_set():
            try:
                msg: Message | None = self._inbox.get(timeout=TIMER_S)
            except queue.Empty:
                msg = None
            with self._stage_lock:
                now = self._clock()
                out = [] if msg is None else self.stage.handle(msg, now)
                if now - last_step >= TIMER_S:
                    out += self.stage.step(now)
                    last_step = now
            for m in out:
                self.publish(m)

    def run(self) -> None:
        """A preset first (this node's first NodeStats comes after it), then stats."""
        while True:
            with self._stage_lock:
                pending = self.stage.preset_pending
            if not pending or self.stop_event.wait(TIMER_S):
                break
        with self._stage_lock:
            out = self.stage.give_up_preset(self._clock())
        for m in out:
            self.publish(m)
        super().run()

    def shutdown(self) -> None:
        self._worker.join(timeout=5.0)
        super().shutdown()

    def counter(self, name: str) -> int:
        with self._stage_lock:
            return self.stage.counters[name] + super().counter(name)

    def counters(self) -> dict[str, int]:
        with self._stage_lock:
            stage = self.stage.all_counters()
        return self.counters_with(stage)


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
