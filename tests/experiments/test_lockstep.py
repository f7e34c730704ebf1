"""The lock-step runner: bit-for-bit repeatable, record/replay exact, identifier online."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest

from experiments.lockstep import (
    ConstraintSource,
    EmulatedSource,
    ReplaySource,
    RunSpec,
    Trajectory,
    replay_of,
    run,
    same_result,
)
from experiments.scenes import ground_truth, start_pose, task_for_scene
from services.operator_bridge.emulated_operator import CAREFUL, CARELESS
from services.operator_bridge.recording import CommandWriter, read_commands
from services.simulator.mismatch import DEFAULT

SHORT = replace(CARELESS, lead_in=0.2)

N3_MAX_MM = 0.5
"""N3 on the door: docs/experiments.md gives max 0.3 mm (full run); this 2.5 s replay measures
0.25 mm (N1 8.1 mm). 0.2 mm margin for another task length."""
IDENT_AXIS_MAX_DEG = 0.2
"""The short online identification below (2 s, ~23 deg of door) measures 0.07 deg; no
documented figure is for so short a run (Table I's full runs: <= 0.002 deg). 0.2 deg: ~3x."""
IDENT_RADIUS_MAX_M = 1e-3
"""Same run: 0.22 mm measured; 1 mm bound (~4.5x)."""


def _door_spec(controller: str = "N1", seed: int = 0, op_seed: int = 3) -> RunSpec:
    task = task_for_scene("door_free", duration=1.5, travel=0.3)
    return RunSpec("door_free", controller, EmulatedSource(task, SHORT, op_seed), duration=2.5,
                   seed=seed, tail=0.2)


@pytest.fixture(scope="module")
def door_n1() -> Trajectory:
    return run(_door_spec())


def test_same_spec_same_bits(door_n1: Trajectory) -> None:
    again = run(_door_spec())
    assert same_result(door_n1, again)
    assert door_n1.counters.steps > 1000


def test_other_seed_other_result(door_n1: Trajectory) -> None:
    other = run(_door_spec(op_seed=4))
    assert not same_result(door_n1, other)
    assert not np.array_equal(door_n1.command_pose, other.command_pose)


def test_replay_into_the_same_controller_reproduces_the_run(door_n1: Trajectory) -> None:
    """The recorded stream drives the same controller to the same trajectory, bit for bit
    (nothing reacts to haptics here)."""
    spec = replace(_door_spec(), source=replay_of(door_n1), duration=float(door_n1.t[-1]) + 1e-6)
    rep = run(spec)
    assert rep.counters.steps == door_n1.counters.steps
    np.testing.assert_array_equal(rep.q, door_n1.q)
    np.testing.assert_array_equal(rep.wrench, door_n1.wrench)


def test_replay_from_a_recording_file(door_n1: Trajectory) -> None:
    """Through the bridge's recording format (poses as position + quaternion: 1 ulp)."""
    buf = io.StringIO()
    writer = CommandWriter(buf, {"run": door_n1.label})
    for c in door_n1.commands:
        writer.write(c)
    buf.seek(0)
    _, commands = read_commands(buf)
    assert len(commands) == len(door_n1.commands)
    spec = replace(_door_spec(), source=ReplaySource(tuple(commands)),
                   duration=float(door_n1.t[-1]) + 1e-6)
    rep = run(spec)
    np.testing.assert_allclose(rep.q, door_n1.q, rtol=0, atol=1e-9)


def test_projection_keeps_the_door_on_its_arc(door_n1: Trajectory) -> None:
    line = ground_truth("door_free", DEFAULT).line(start_pose("door_free"))
    spec = replace(_door_spec("N3"), source=replay_of(door_n1),
                   duration=float(door_n1.t[-1]) + 1e-6,
                   constraint_source=ConstraintSource.FIXED, constraint=line)
    n3 = run(spec)
    assert n3.setpoint_constrained[-1]
    from services.metrics import path_deviation

    d1 = path_deviation(line, door_n1.position[::10]).max_mm
    d3 = path_deviation(line, n3.position[::10]).max_mm
    assert d3 <= N3_MAX_MM, (d1, d3)
    assert d3 < 0.1 * d1, (d1, d3)
    assert n3.counters.protective_stops == 0


def test_identifier_runs_online_while_identifying() -> None:
    task = task_for_scene("revolute_r30", duration=2.0, travel=0.4)
    prof = replace(CAREFUL, lead_in=0.2, time_scale=1.0)
    spec = RunSpec("revolute_r30", "IDENT", EmulatedSource(task, prof, 1), duration=4.0,
                   identify=True, tail=0.2)
    tr = run(spec)
    assert tr.identifying.any() and not tr.identifying[0]
    assert tr.counters.identifier_samples > 50
    est = tr.estimate
    assert est is not None
    assert str(est.kind) == "revolute", est.evidence.reason
    gt = ground_truth("revolute_r30", DEFAULT)
    assert est.base.radius is not None and gt.radius is not None
    assert abs(est.base.radius - gt.radius) < IDENT_RADIUS_MAX_M, est.base.radius
    angle = np.degrees(np.arccos(min(1.0, abs(float(np.asarray(est.base.axis) @ gt.axis)))))
    assert angle < IDENT_AXIS_MAX_DEG, angle
    assert est.base.pitch == 0.0


def test_spec_validation() -> None:
    task = task_for_scene("door_free")
    with pytest.raises(ValueError, match="unknown controller"):
        RunSpec("door_free", "N9", EmulatedSource(task, CARELESS), 1.0)
    with pytest.raises(ValueError, match="FIXED needs"):
        RunSpec("door_free", "N3", EmulatedSource(task, CARELESS), 1.0,
                constraint_source=ConstraintSource.FIXED)


def test_haptic_warning_reaches_the_emulated_operator() -> None:
    """A fast careless door opening under C1 passes 30 N: the warning goes back to the
    operator, who stops (haptic_wait) after its reaction delay; a replay cannot react."""
    task = task_for_scene("revolute_r30", duration=1.0, travel=1.0)
    prof = replace(CARELESS, lead_in=0.2, pauses=0, haptic_wait=0.5)
    tr = run(RunSpec("revolute_r30", "C1", EmulatedSource(task, prof, 2), duration=4.0,
                     tail=0.2))
    assert tr.counters.haptic_warnings >= 1
    assert tr.counters.haptics_delivered == tr.counters.haptic_warnings
    t_warn = next(e.t for e in tr.events if e.kind == "haptic_warning")
    waits = [t for t, ph in zip(tr.tick_t, tr.phase, strict=True) if ph == "haptic_wait"]
    assert waits and waits[0] >= t_warn + prof.reaction_delay - 0.02
    rep = run(replace(RunSpec("revolute_r30", "C1", replay_of(tr), float(tr.t[-1]) + 1e-6)))
    assert rep.counters.haptics_delivered == 0
