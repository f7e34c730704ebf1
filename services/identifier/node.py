"""Identifier node: TCP state + wrench during a demonstration -> constraint estimate.

Inputs ``state/tcp`` and ``state/wrench`` (joined by state seq, every ``--sample-every``-th
state kept), ``operator/command`` (its ``buttons.identify`` level: rising edge starts a
demonstration, falling edge ends it). Output ``identifier/constraint``: a batch fit of the
demonstration (services.identifier.identify) when it ends, and a refit every
``--refit-every`` new samples while it runs (the last estimate wins downstream).
"""

from __future__ import annotations

import argparse
import logging
import threading

import numpy as np

from schemas import ConstraintEstimate, OperatorCommand, TcpState, Uncertainty, Wrench
from screwrail.bus import Bus
from screwrail.runtime.config import NodeConfig, add_common_arguments, node_config
from screwrail.runtime.convert import floats, pose_matrix, pose_msg, vec
from screwrail.runtime.node import Node, serve
from services.identifier.estimate import ConstraintEstimate as CoreEstimate
from services.identifier.identify import IdentificationError, identify

log = logging.getLogger(__name__)

SERVICE = "identifier"
WRENCH_BUFFER = 256


def estimate_msg(est: CoreEstimate, seq: int, stamp: float) -> ConstraintEstimate:
    """The core's estimate -> wire ConstraintEstimate (base-frame screw parameters)."""
    b, u = est.base, est.uncertainty
    return ConstraintEstimate(
        seq=seq,
        stamp=stamp,
        t0=pose_msg(est.T0),
        line=floats(est.line),
        lambda_bar=floats(est.lambda_bar),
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


class IdentifierNode(Node):
    """Thin node around `services.identifier.identify`."""

    def __init__(
        self, cfg: NodeConfig, bus: Bus, sample_every: int = 10, refit_every: int = 0,
        max_samples: int = 20000,
    ) -> None:
        super().__init__(cfg, bus)
        self.sample_every = max(1, sample_every)
        self.refit_every = refit_every
        self.max_samples = max_samples
        self._mu = threading.Lock()
        self._wrenches: dict[int, Wrench] = {}
        self._recording = False
        self._poses: list[np.ndarray] = []
        self._forces: list[np.ndarray] = []
        self._t_last = 0.0
        self._since_fit = 0
        self._k = self.key(ConstraintEstimate)
        self.subscribe(Wrench, self._on_wrench)
        self.subscribe(TcpState, self._on_tcp)
        self.subscribe(OperatorCommand, self._on_command)

    def _on_wrench(self, msg: Wrench) -> None:
        if msg.state_seq % self.sample_every:
            return
        with self._mu:
            self._wrenches[msg.state_seq] = msg
            if len(self._wrenches) > WRENCH_BUFFER:
                del self._wrenches[min(self._wrenches)]

    def _on_tcp(self, msg: TcpState) -> None:
        k = msg.answers_state_seq
        if k % self.sample_every:
            return
        fit = False
        with self._mu:
            if not self._recording:
                return
            w = self._wrenches.pop(k, None)
            if w is None:
                self.count("samples_without_wrench")
                return
            if len(self._poses) >= self.max_samples:
                self.count("samples_dropped_full")
                return
            self._poses.append(pose_matrix(msg.pose))
            self._forces.append(np.concatenate([vec(w.force), vec(w.torque)]))
            self._t_last = msg.stamp
            self._since_fit += 1
            if self.refit_every and self._since_fit >= self.refit_every:
                fit = True
        if fit:
            self._fit("refit")

    def _on_command(self, msg: OperatorCommand) -> None:
        want = msg.buttons.identify
        end = False
        with self._mu:
            if want and not self._recording:
                self._recording = True
                self._poses, self._forces, self._since_fit = [], [], 0
                self.count("demonstrations")
                log.info("identification started (operator command seq %d)", msg.seq)
            elif not want and self._recording:
                self._recording = False
                end = True
        if end:
            self._fit("final")

    def _fit(self, why: str) -> None:
        with self._mu:
            poses, forces, t_last = list(self._poses), list(self._forces), self._t_last
            self._since_fit = 0
        try:
            est = identify(np.array(poses), np.array(forces), t_last=t_last)
        except (IdentificationError, ValueError, np.linalg.LinAlgError) as exc:
            self.count(f"fits_failed.{why}")
            log.warning("identification (%s, %d samples) failed: %s", why, len(poses), exc)
            return
        self.bus.publish(self._k, estimate_msg(est, self.next_seq(self._k), t_last))
        self.count(f"fits.{why}")
        log.info("constraint (%s, %d samples): %s, axis %s, radius %s, pitch %s", why,
                 len(poses), est.kind.value, np.round(est.base.axis, 3), est.base.radius,
                 est.base.pitch)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--sample-every", type=int, default=10,
                        help="keep every Nth state (1 kHz -> 100 Hz by default)")
    parser.add_argument("--refit-every", type=int, default=0,
                        help="refit after this many new samples while identifying (0 = only "
                        "at the end of the demonstration)")


def run(args: argparse.Namespace) -> int:
    return serve(
        node_config(SERVICE, args),
        lambda c, b: IdentifierNode(c, b, args.sample_every, args.refit_every),
    )
