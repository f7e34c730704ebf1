"""The identifier node on the bus in real time (clock "realtime": a demonstration is every
sample that arrives while the identify level is high), over a real Zenoh router on loopback.

The node runs in this process (its thread) on its own ZenohBus session; the test publishes a
synthetic demonstration of a known door (services.identifier.synthetic) as the controller
and the simulator would: TcpState + Wrench per state, OperatorCommand levels from the bridge.
Covered: refits every N joined samples while identifying, the final fit at the falling edge
(stamped with the ending command's stamp), samples whose wrench comes late or before the
TCP state, states that are not sampled, TCP states whose wrench never comes (never joined),
samples after the end (not fitted), and the sample cap (max_samples). Waits are bounded
conditions, never sleeps.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pytest

from schemas import (
    Buttons,
    ConstraintEstimate,
    Message,
    OperatorCommand,
    TcpState,
    Wrench,
    key_for,
)
from schemas.convert import pose_msg
from screwrail.bus import ZenohBus
from screwrail.runtime.config import NodeConfig
from services.identifier.node import IdentifierNode
from services.identifier.synthetic import Demonstration, NoiseModel, make_truth, synthesize

if TYPE_CHECKING:
    from conftest import ZenohRig

pytestmark = pytest.mark.slow

R = "idrt"
TIMEOUT = 120.0
"""Bound of every wait on a loaded machine (a bound, never a timing assertion)."""
SAMPLE_EVERY = 10
REFIT_EVERY = 60
TRUTH = make_truth("revolute", [0.0, 0.0, 1.0], radius=0.30, travel=np.deg2rad(40.0))
NOISE = NoiseModel(position=0.2e-3, orientation=np.deg2rad(0.05), force=0.3, moment=0.03,
                   excursion_fraction=0.0)
AXIS_MAX_DEG = 0.5
"""Synthetic door, 0.2 mm / 0.05 deg noise: the fit's axis is ~0.01-0.05 deg off; 0.5 deg
is the margin that a wrong join (a pose with another state's wrench, an unsampled state, a
sample after the end) would exceed: those poses are 5 cm off the arc."""
RADIUS_MAX_M = 2e-3
"""Same: the radius is ~0.1 mm off; 2 mm margin."""


@dataclass
class Rig:
    zenoh: ZenohRig
    node: IdentifierNode
    bus: ZenohBus
    estimates: list[ConstraintEstimate]
    lock: threading.Lock

    def wait(self, pred: Callable[[], bool], what: str) -> None:
        self.zenoh.wait(pred, what, TIMEOUT)

    def got(self) -> list[ConstraintEstimate]:
        with self.lock:
            return list(self.estimates)

    def tcp(self, k: int, T: np.ndarray) -> None:
        self.bus.publish(key_for(TcpState, R), TcpState(
            seq=k, stamp=k * 1e-3, pose=pose_msg(T), twist=(0.0,) * 6, answers_state_seq=k))

    def wrench(self, k: int, w: np.ndarray) -> None:
        self.bus.publish(key_for(Wrench, R), Wrench(
            seq=k, stamp=k * 1e-3, force=tuple(float(v) for v in w[:3]),
            torque=tuple(float(v) for v in w[3:]), state_seq=k))

    def command(self, seq: int, identify: bool, T: np.ndarray) -> None:
        self.bus.publish(key_for(OperatorCommand, R), OperatorCommand(
            seq=seq, stamp=seq * 0.02, pose=pose_msg(T),
            buttons=Buttons(enable=True, clutch=False, identify=identify, constrained=False),
            stale=False, device_seq=seq))

    def prove_path(self, k: int, T: np.ndarray, w: np.ndarray) -> None:
        """Publish state k's pair twice until the node counts the second as a duplicate:
        everything published before it on these keys has then been delivered (in order per
        key from this one session)."""
        before = self.node.counter("samples_duplicate")
        deadline = time.monotonic() + TIMEOUT
        while self.node.counter("samples_duplicate") <= before:
            assert time.monotonic() < deadline, "the node never received a state pair"
            self.tcp(k, T)
            self.wrench(k, w)
            time.sleep(0.02)


@pytest.fixture
def rig_factory(zenoh_rig: ZenohRig) -> Callable[..., Rig]:
    """`make(sample_every, ...)` -> an identifier node (real time) behind an in-process router,
    and a test session subscribed to its estimates (once per test)."""

    def make(sample_every: int, refit_every: int = 0, max_samples: int = 20000) -> Rig:
        node = zenoh_rig.start(lambda nbus: IdentifierNode(
            NodeConfig("identifier", robot=R, connect=zenoh_rig.connect, clock="realtime",
                       stats_period_s=0.5), nbus,
            sample_every=sample_every, refit_every=refit_every, max_samples=max_samples))
        bus = zenoh_rig.session()
        lock = threading.Lock()
        estimates: list[ConstraintEstimate] = []

        def on_est(key: str, msg: Message) -> None:
            if isinstance(msg, ConstraintEstimate):
                with lock:
                    estimates.append(msg)

        bus.subscribe(key_for(ConstraintEstimate, R), on_est)
        return Rig(zenoh_rig, node, bus, estimates, lock)

    return make


def _demonstration(n: int, seed: int = 4) -> Demonstration:
    return synthesize(TRUTH, NOISE, np.random.default_rng(seed), n=n, duration=n * 0.01)


def _errors(est: ConstraintEstimate) -> tuple[float, float]:
    a = np.asarray(est.axis, dtype=float)
    angle = float(np.degrees(np.arccos(min(1.0, abs(float(a @ TRUTH.axis))))))
    assert est.radius is not None and TRUTH.radius is not None
    return angle, abs(est.radius - TRUTH.radius)


def _start(rig: Rig, T: np.ndarray) -> None:
    seq = 0
    while rig.node.counter("demonstrations") < 1:
        seq += 1
        assert seq < TIMEOUT / 0.02, "the identify level never reached the node"
        rig.command(seq, True, T)
        time.sleep(0.02)


def test_refits_while_identifying_then_the_final_fit(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory(sample_every=SAMPLE_EVERY, refit_every=REFIT_EVERY)
    n = 250
    demo = _demonstration(n)
    k0 = 10_000  # sampled states are k0 + SAMPLE_EVERY * i
    off = np.eye(4)
    off[:3, 3] = (0.05, 0.0, 0.0)  # 5 cm off the arc: would spoil the fit if ever used
    never_joined = set(range(100, 110))  # their wrench is lost
    late = set(range(40, 50))  # their wrench comes 25 samples later
    wrench_first = set(range(3, n, 7)) - late - never_joined  # wrench before the TCP state
    joined = n - len(never_joined)
    assert joined % REFIT_EVERY == 0  # the last refit is on every joined sample

    T_pre = demo.poses[0]
    rig.prove_path(k0 - 2 * SAMPLE_EVERY, T_pre, demo.wrenches[0])  # before the start
    _start(rig, T_pre)
    pending: dict[int, int] = {}  # sample index i -> the index after which its wrench goes
    for i in range(n):
        k = k0 + SAMPLE_EVERY * i
        T, w = demo.poses[i], demo.wrenches[i]
        if i in wrench_first:
            rig.wrench(k, w)
        rig.tcp(k, T)
        rig.tcp(k + SAMPLE_EVERY // 2, off @ T)  # an unsampled state (k % 10 == 5)
        if i in late:
            pending[i] = i + 25
        elif i not in never_joined and i not in wrench_first:
            rig.wrench(k, w)
        for j in [j for j, after in pending.items() if after == i]:
            rig.wrench(k0 + SAMPLE_EVERY * j, demo.wrenches[j])
            del pending[j]
    assert not pending
    rig.wait(lambda: rig.node.counter("fits.refit") >= joined // REFIT_EVERY,
          f"{joined // REFIT_EVERY} refits")
    t_end = 1.0e3
    end_seq = int(round(t_end / 0.02))
    rig.command(end_seq, False, demo.poses[-1])
    rig.wait(lambda: rig.node.counter("fits.final") >= 1, "the final fit")
    # after the end: samples are not recorded, no refit, no other estimate
    k_after = k0 + SAMPLE_EVERY * (n + 10)
    for i in range(REFIT_EVERY + 5):
        rig.tcp(k_after + SAMPLE_EVERY * i, off @ demo.poses[-1])
        rig.wrench(k_after + SAMPLE_EVERY * i, demo.wrenches[-1])
    rig.prove_path(k_after + SAMPLE_EVERY * (REFIT_EVERY + 5), demo.poses[-1],
                   demo.wrenches[-1])
    rig.wait(lambda: len(rig.got()) >= joined // REFIT_EVERY + 1, "every estimate on the bus")

    assert rig.node.counter("fits.refit") == joined // REFIT_EVERY
    assert rig.node.counter("fits.final") == 1
    assert rig.node.counter("demonstrations") == 1
    assert rig.node.counter("fits_failed.refit") == 0
    assert rig.node.counter("fits_failed.final") == 0
    ests = rig.got()
    assert len(ests) == joined // REFIT_EVERY + 1, [e.samples_used for e in ests]
    refits, final = ests[:-1], ests[-1]
    assert [e.samples_used for e in refits] == [REFIT_EVERY * (j + 1)
                                                for j in range(len(refits))]
    stamps = [e.stamp for e in refits]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert all(k0 * 1e-3 <= t <= (k0 + SAMPLE_EVERY * n) * 1e-3 for t in stamps)
    assert final.stamp == pytest.approx(end_seq * 0.02)
    assert final.samples_used == joined
    assert final.kind == "revolute", final
    angle, dr = _errors(final)
    assert angle < AXIS_MAX_DEG, f"axis {angle:.3f} deg off"
    assert dr < RADIUS_MAX_M, f"radius {dr * 1e3:.2f} mm off"
    last_refit = refits[-1]
    assert last_refit.kind == "revolute"
    np.testing.assert_allclose(last_refit.axis, final.axis, atol=1e-9)  # the same samples
    print(f"identifier node (real time): {len(refits)} refits, final {final.kind}, axis "
          f"{angle:.4f} deg, radius {dr * 1e3:.3f} mm off")


def test_the_sample_cap_drops_the_rest_of_a_long_demonstration(
    rig_factory: Callable[..., Rig],
) -> None:
    cap = 120
    rig = rig_factory(sample_every=1, max_samples=cap)
    n = 200
    demo = _demonstration(n, seed=5)
    rig.prove_path(0, demo.poses[0], demo.wrenches[0])
    _start(rig, demo.poses[0])
    for i in range(n):
        rig.tcp(10 + i, demo.poses[i])
        rig.wrench(10 + i, demo.wrenches[i])
    rig.prove_path(10 + n, demo.poses[-1], demo.wrenches[-1])  # every sample is in
    rig.command(10**6, False, demo.poses[-1])
    rig.wait(lambda: len(rig.got()) >= 1, "the final estimate")
    est = rig.got()[0]
    assert est.samples_used == cap  # the first `cap` samples; the rest were dropped
    assert rig.node.counter("fits.final") == 1 and rig.node.counter("fits.refit") == 0
    assert est.kind == "revolute", est
    angle, dr = _errors(est)
    assert angle < AXIS_MAX_DEG and dr < RADIUS_MAX_M, (angle, dr)
