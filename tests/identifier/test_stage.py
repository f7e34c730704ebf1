"""The identifier's stage, pure: messages and the caller's time in, estimates out.

A synthetic demonstration of a known door (services.identifier.synthetic) is handed over as
the controller and the simulator would publish it: a TcpState and a Wrench per state, the
bridge's OperatorCommand levels. Covered: the join by state seq in either order, unsampled
states, duplicates, refits, the real-time final fit at the falling edge, the lock-step final
fit that waits for the ending tick's samples (and its bounded wait), and the preset
estimate's hand-over to its consumers.
"""

from __future__ import annotations

import numpy as np
import pytest

from schemas import Buttons, ConstraintEstimate, NodeStats, OperatorCommand, TcpState, Wrench
from schemas.convert import pose_msg
from services.identifier.estimate import ConstraintEstimate as CoreEstimate
from services.identifier.stage import (
    PRESET_REPEAT_S,
    IdentifierStage,
    IdentifierStageConfig,
    Sample,
    estimate_msg,
    fit,
)
from services.identifier.synthetic import Demonstration, NoiseModel, make_truth, synthesize

EVERY = 10
TRUTH = make_truth("revolute", [0.0, 0.0, 1.0], radius=0.30, travel=np.deg2rad(40.0))
NOISE = NoiseModel(position=0.2e-3, orientation=np.deg2rad(0.05), force=0.3, moment=0.03,
                   excursion_fraction=0.0)
AXIS_MAX_DEG = 0.5
"""The fit's axis is ~0.05 deg off at this noise; a wrong join (another state's wrench, a
sample outside the demonstration) puts poses centimetres off the arc and the axis beyond."""


@pytest.fixture(scope="module")
def demo() -> Demonstration:
    return synthesize(TRUTH, n=80, noise=NOISE, rng=np.random.default_rng(7))


def tcp(k: int, T: np.ndarray) -> TcpState:
    return TcpState(seq=k, stamp=k * 1e-3, pose=pose_msg(T), twist=(0.0,) * 6,
                    answers_state_seq=k)


def wrench(k: int, w: np.ndarray) -> Wrench:
    return Wrench(seq=k, stamp=k * 1e-3, force=tuple(float(v) for v in w[:3]),
                  torque=tuple(float(v) for v in w[3:]), state_seq=k)


def command(seq: int, identify: bool, stamp: float, T: np.ndarray) -> OperatorCommand:
    return OperatorCommand(
        seq=seq, stamp=stamp, pose=pose_msg(T),
        buttons=Buttons(enable=True, clutch=False, identify=identify, constrained=False),
        stale=False, device_seq=seq)


def stats(service: str, constraints: int) -> NodeStats:
    return NodeStats(seq=0, stamp=0.0, service=service, counters={"constraints": constraints})


def feed(stage: IdentifierStage, demo: Demonstration, k0: int, now: float = 0.0,
         wrench_first: bool = False) -> list[ConstraintEstimate]:
    """The demonstration's samples as states k0, k0 + EVERY, ... (and an unsampled state
    between each, which must not count)."""
    out: list[ConstraintEstimate] = []
    for i, (T, w) in enumerate(zip(demo.poses, demo.wrenches, strict=True)):
        k = k0 + i * EVERY
        pair = [wrench(k, w), tcp(k, T)] if wrench_first else [tcp(k, T), wrench(k, w)]
        for msg in pair:
            out += stage.handle(msg, now)
        out += stage.handle(tcp(k + 1, T @ _far()), now)  # unsampled: ignored
        out += stage.handle(wrench(k + 1, w + 50.0), now)
    return out


def _far() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (0.05, 0.05, 0.05)
    return T


def _axis_error_deg(est: ConstraintEstimate) -> float:
    c = abs(float(np.dot(est.axis, TRUTH.axis)))
    return float(np.degrees(np.arccos(min(1.0, c))))


def test_real_time_refits_and_the_final_fit_at_the_falling_edge(demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(sample_every=EVERY, refit_every=30))
    T0 = demo.poses[0]
    assert stage.handle(command(0, False, 0.0, T0), 0.0) == []
    assert stage.handle(command(1, True, 0.02, T0), 0.0) == []
    refits = feed(stage, demo, k0=100, wrench_first=True)
    assert len(refits) == len(demo.poses) // 30
    final = stage.handle(command(2, False, 9.5, T0), 1.0)
    assert len(final) == 1 and final[0].stamp == 9.5  # the ending command's stamp
    assert [e.seq for e in refits + final] == list(range(len(refits) + 1))
    assert final[0].kind == "revolute" and _axis_error_deg(final[0]) < AXIS_MAX_DEG
    assert final[0].samples_used == len(demo.poses)
    assert stage.counters["fits.refit"] == len(refits)
    assert stage.counters["fits.final"] == 1 and stage.counters["demonstrations"] == 1
    # the same samples fitted directly give the same message (the stage adds no rule of its
    # own to the fit)
    direct = estimate_msg(_direct_fit(demo, 100), 1, 9.5)
    assert final[0].line == direct.line and final[0].rho == direct.rho


def _direct_fit(demo: Demonstration, k0: int) -> CoreEstimate:
    samples = [Sample(k0 + i * EVERY, (k0 + i * EVERY) * 1e-3, T, w)
               for i, (T, w) in enumerate(zip(demo.poses, demo.wrenches, strict=True))]
    return fit(samples, samples[-1].stamp)


def test_duplicates_and_samples_outside_a_demonstration(demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(sample_every=EVERY))
    T0, w0 = demo.poses[0], demo.wrenches[0]
    stage.handle(tcp(0, T0), 0.0)
    stage.handle(wrench(0, w0), 0.0)  # before the demonstration: not in it
    stage.handle(command(0, True, 0.0, T0), 0.0)
    feed(stage, demo, k0=10)
    stage.handle(tcp(10, demo.poses[0]), 0.0)
    stage.handle(wrench(10, demo.wrenches[0]), 0.0)  # state 10 again
    assert stage.counters["samples_duplicate"] == 1
    (final,) = stage.handle(command(1, False, 5.0, T0), 0.0)
    assert final.samples_used == len(demo.poses)
    feed(stage, demo, k0=10_000)  # after the end: no fit
    assert stage.counters["fits.final"] == 1


def test_a_failed_fit_is_counted_and_publishes_nothing(demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(sample_every=EVERY))
    T0 = demo.poses[0]
    stage.handle(command(0, True, 0.0, T0), 0.0)
    assert stage.handle(command(1, False, 0.02, T0), 0.0) == []  # no samples at all
    assert stage.counters["fits_failed.final"] == 1


def test_lockstep_final_fit_waits_for_the_samples_of_the_ending_tick(
        demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(sample_every=EVERY), lockstep=True)
    n = len(demo.poses)
    k0 = 100
    t_start, t_end = k0 * 1e-3, (k0 + (n - 1) * EVERY) * 1e-3
    T0 = demo.poses[0]
    stage.handle(command(0, True, t_start, T0), 0.0)
    for i in range(n - 1):  # every sample but the ending tick's
        k = k0 + i * EVERY
        stage.handle(tcp(k, demo.poses[i]), 0.0)
        stage.handle(wrench(k, demo.wrenches[i]), 0.0)
    assert stage.handle(command(1, False, t_end, T0), 0.0) == []  # waits
    assert stage.step(1.0) == []
    k = k0 + (n - 1) * EVERY
    stage.handle(tcp(k, demo.poses[-1]), 1.0)
    (final,) = stage.handle(wrench(k, demo.wrenches[-1]), 1.0)
    assert final.stamp == t_end and final.samples_used == n
    assert stage.counters["fit_samples_late"] == 0


def test_lockstep_final_fit_goes_on_after_its_bounded_wait(demo: Demonstration) -> None:
    cfg = IdentifierStageConfig(sample_every=EVERY, final_wait_s=2.0)
    stage = IdentifierStage(cfg, lockstep=True)
    n = len(demo.poses)
    k0 = 100
    stage.handle(command(0, True, k0 * 1e-3, demo.poses[0]), 10.0)
    for i in range(n - 1):
        k = k0 + i * EVERY
        stage.handle(tcp(k, demo.poses[i]), 10.0)
        stage.handle(wrench(k, demo.wrenches[i]), 10.0)
    t_end = (k0 + (n - 1) * EVERY) * 1e-3
    assert stage.handle(command(1, False, t_end, demo.poses[0]), 10.0) == []
    assert stage.step(11.9) == []
    (final,) = stage.step(12.0)
    assert final.samples_used == n - 1 and stage.counters["fit_samples_late"] == 1


def _preset(demo: Demonstration) -> ConstraintEstimate:
    return estimate_msg(_direct_fit(demo, 0), 0, 0.0)


def test_a_preset_waits_for_its_consumers_and_repeats_until_counted(
        demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(preset=_preset(demo), preset_timeout_s=30.0))
    assert stage.preset_pending
    assert stage.step(0.0) == []  # no consumer seen
    assert stage.handle(stats("reshaper", 0), 0.1) == []  # one of two
    (first,) = stage.handle(stats("controller", 0), 0.2)
    assert first.stamp == 0.2 and first.line == _preset(demo).line  # real time: stamped now
    assert stage.step(0.2 + PRESET_REPEAT_S - 0.01) == []
    (again,) = stage.step(0.2 + PRESET_REPEAT_S)
    assert again.seq == first.seq + 1
    stage.handle(stats("reshaper", 1), 3.0)
    assert stage.preset_pending
    stage.handle(stats("controller", 1), 3.1)
    assert not stage.preset_pending and stage.counters["preset_published"] == 2
    assert stage.step(10.0) == []


def test_a_preset_is_published_once_at_its_timeout_or_at_a_stop(demo: Demonstration) -> None:
    stage = IdentifierStage(IdentifierStageConfig(preset=_preset(demo), preset_timeout_s=5.0),
                            lockstep=True)
    assert stage.step(0.0) == []
    (late,) = stage.step(5.0)
    assert late.stamp == 0.0 and not stage.preset_pending  # lock-step: stamp 0
    stopped = IdentifierStage(IdentifierStageConfig(preset=_preset(demo)))
    assert stopped.step(0.0) == []
    assert len(stopped.give_up_preset(1.0)) == 1 and not stopped.preset_pending
    assert stopped.give_up_preset(2.0) == []


@pytest.mark.parametrize("field, value", [("sample_every", 0), ("refit_every", -1)])
def test_config_is_checked(field: str, value: int) -> None:
    with pytest.raises(ValueError, match=field):
        IdentifierStageConfig(**{field: value})  # type: ignore[arg-type]


def test_the_stage_is_registered_by_its_service_name() -> None:
    from services.stages import stage_class

    assert stage_class("identifier") is IdentifierStage
    assert IdentifierStage.service == "identifier"
