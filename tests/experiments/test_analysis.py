"""The experiments' analysis code against independent computations, on real lock-step runs
executed by the 2-worker pool (experiments.pool.Runner, spawn processes).

Runs (short, seed 0): the careless operator on the detached door under N1, its stream
replayed into N3 (a dependent task: it can only start once N1 is done), C4 on the attached
30 cm door, and an identification of that door. The pool's results are compared bit for bit
with the same jobs executed in this process; its files are read back. Then:
- free_motion.analyse: max / RMS distance of the TCP to the path, recomputed here by a
  coarse-to-fine search over the path's points (no closest-point code of services.metrics);
- interaction.analyse: peak / RMS of |f| and |n| recomputed from the wrench log;
- table1.analyse: the axis angle, radius and type recomputed from the run's estimate and the
  fixture's geometry.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import se3
from experiments import free_motion, interaction, table1
from experiments.lockstep import (
    ConstraintSource,
    EmulatedSource,
    RunSpec,
    Trajectory,
    replay_of,
    same_result,
)
from experiments.pool import Job, JobResult, Runner, Task, execute
from experiments.progress import ProgressBar
from experiments.scenes import ground_truth, start_pose, task_for_scene
from experiments.settings import Settings
from services.operator_bridge.emulated_operator import CAREFUL, CARELESS
from services.simulator.mismatch import DEFAULT

pytestmark = pytest.mark.slow  # worker processes

SHORT = replace(CARELESS, lead_in=0.2)
DOOR = ground_truth("door_free", DEFAULT).line(start_pose("door_free"))
ATTACHED_DOOR = ground_truth("revolute_r30", DEFAULT).line(start_pose("revolute_r30"))


def _n1() -> Job:
    task = task_for_scene("door_free", duration=1.5, travel=0.3)
    return Job(RunSpec("door_free", "N1", EmulatedSource(task, SHORT, 3), duration=2.5,
                       tail=0.2, name="free_N1"))


def _n3(done: dict[str, Trajectory]) -> Job:
    n1 = done["free_N1"]
    return Job(RunSpec("door_free", "N3", replay_of(n1), duration=float(n1.t[-1]) + 1e-6,
                       constraint_source=ConstraintSource.FIXED, constraint=DOOR,
                       name="free_N3"))


def _c4() -> Job:
    task = task_for_scene("revolute_r30", duration=1.5, travel=0.3)
    return Job(RunSpec("revolute_r30", "C4", EmulatedSource(task, SHORT, 5), duration=2.5,
                       tail=0.2, constraint_source=ConstraintSource.FIXED,
                       constraint=ATTACHED_DOOR, name="contact_C4"))


def _ident() -> Job:
    task = task_for_scene("revolute_r30", duration=2.0, travel=0.4)
    prof = replace(CAREFUL, lead_in=0.2, time_scale=1.0)
    return Job(RunSpec("revolute_r30", "IDENT", EmulatedSource(task, prof, 1), duration=4.0,
                       identify=True, tail=0.2, name="ident"))


@pytest.fixture(scope="module")
def pooled(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, JobResult], Path]:
    out = tmp_path_factory.mktemp("pool")

    def with_files(job: Job) -> Job:
        return replace(job, out_dir=out)

    tasks = [
        Task("free_N1", (), lambda d: with_files(_n1())),
        Task("free_N3", ("free_N1",), lambda d: with_files(_n3(d))),
        Task("contact_C4", (), lambda d: with_files(_c4())),
        Task("ident", (), lambda d: with_files(_ident())),
    ]
    with Runner(2, ProgressBar(20.0, enabled=False)) as runner:
        assert runner.jobs == 2
        done = runner.run_graph(tasks)
    return done, out


def test_the_pool_gives_the_in_process_results_and_writes_the_files(
    pooled: tuple[dict[str, JobResult], Path],
) -> None:
    done, out = pooled
    assert set(done) == {"free_N1", "free_N3", "contact_C4", "ident"}
    local_n1 = execute(_n1()).trajectory
    local = {"free_N1": local_n1, "free_N3": execute(_n3({"free_N1": local_n1})).trajectory,
             "contact_C4": execute(_c4()).trajectory, "ident": execute(_ident()).trajectory}
    for label, res in done.items():
        assert res.trajectory.label == label
        assert same_result(res.trajectory, local[label]), label
        names = {p.name for p in res.files}
        assert f"{label}.csv" in names and f"{label}.rrd" in names, names
        for p in res.files:
            assert p.parent == out and p.stat().st_size > 0, p
        csv = (out / f"{label}.csv").read_text().splitlines()
        assert len(csv) == res.trajectory.counters.steps + 1
    # the emulated runs also write their command stream; a replay does not
    assert (out / "free_N1.commands.jsonl").stat().st_size > 0
    assert not (out / "free_N3.commands.jsonl").exists()


def _path_distances_mm(line: se3.ConstraintLine, p: np.ndarray) -> np.ndarray:
    """Distance of each position (n, 3) to the path T0 exp(lam_perp + alpha l): brute force
    over one turn of alpha, then twice refined around the best point."""
    speed = float(np.linalg.norm(line.line[3:]))
    half = math.pi / speed if speed > 1e-9 else 2.0
    grid = np.linspace(-half, half, 4001)
    step = grid[1] - grid[0]
    pts = line.pose_at(grid)[:, :3, 3]
    out = np.empty(len(p))
    for i, x in enumerate(p):
        a = grid[int(np.argmin(np.linalg.norm(pts - x, axis=1)))]
        s = step
        for _ in range(3):
            fine = np.linspace(a - 2 * s, a + 2 * s, 401)
            d = np.linalg.norm(line.pose_at(fine)[:, :3, 3] - x, axis=1)
            a, s = fine[int(np.argmin(d))], fine[1] - fine[0]
        out[i] = float(d.min())
    return out * 1e3


def test_free_motion_deviation_rows(pooled: tuple[dict[str, JobResult], Path]) -> None:
    done, _ = pooled
    runs = [done["free_N1"].trajectory, done["free_N3"].trajectory]
    window = (0.3, 2.0)
    rows, series = free_motion.analyse(runs, DOOR, None, window)
    assert [r.controller for r in rows] == ["N1", "N3"]
    for tr, row, ser in zip(runs, rows, series, strict=True):
        k = np.arange(len(tr.t))
        sel = (tr.t >= window[0]) & (tr.t <= window[1]) & (k % free_motion.METRIC_EVERY == 0)
        d = _path_distances_mm(DOOR, tr.position[sel])
        assert row.samples == int(sel.sum()) == len(ser.truth_mm)
        np.testing.assert_allclose(ser.t, tr.t[sel])
        assert row.max_mm_truth == pytest.approx(float(d.max()), abs=1e-3)
        assert row.rms_mm_truth == pytest.approx(float(np.sqrt(np.mean(d**2))), abs=1e-3)
        np.testing.assert_allclose(ser.truth_mm, d, atol=1e-3)
        assert row.max_mm_identified is None and row.rms_mm_identified is None
        assert row.protective_stops == tr.counters.protective_stops == 0
    assert rows[1].max_mm_truth < 0.1 * rows[0].max_mm_truth  # N3 on the arc, N1 off it


def test_interaction_contact_rows(pooled: tuple[dict[str, JobResult], Path]) -> None:
    done, _ = pooled
    tr = done["contact_C4"].trajectory
    (row,) = interaction.analyse([tr])
    f = np.sqrt(np.sum(tr.wrench[:, :3] ** 2, axis=1))
    n = np.sqrt(np.sum(tr.wrench[:, 3:] ** 2, axis=1))
    assert (row.scene, row.controller) == ("revolute_r30", "C4")
    assert row.force_peak_N == pytest.approx(float(np.max(f)), rel=1e-12)
    assert row.force_rms_N == pytest.approx(math.sqrt(float(np.mean(f * f))), rel=1e-12)
    assert row.moment_peak_Nm == pytest.approx(float(np.max(n)), rel=1e-12)
    assert row.moment_rms_Nm == pytest.approx(math.sqrt(float(np.mean(n * n))), rel=1e-12)
    assert row.force_peak_N > row.force_rms_N > 0
    assert row.travel_reached == pytest.approx(float(tr.fixture_q[-1][1]))
    assert row.protective_stops == 0 and row.safe_hold_s == 0.0


def test_table1_row(pooled: tuple[dict[str, JobResult], Path]) -> None:
    done, _ = pooled
    tr = done["ident"].trajectory
    row = table1.analyse(tr, Settings())
    est = tr.estimate
    assert est is not None and est.base.radius is not None
    gt = ground_truth("revolute_r30", DEFAULT)
    assert gt.radius is not None
    a = np.asarray(est.base.axis, dtype=float)
    angle = math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, gt.axis))),
                                    float(a @ gt.axis)))
    assert row.kind_true == "revolute" and row.kind_identified == str(est.kind) == "revolute"
    assert row.axis_error_deg == pytest.approx(angle, abs=1e-9)
    assert row.r_identified_cm == pytest.approx(100 * est.base.radius)
    assert row.r_error_cm == pytest.approx(100 * abs(est.base.radius - gt.radius))
    assert row.h_identified_mm_per_rad == 0.0  # revolute: the type rule sets the pitch to 0
    assert row.samples == tr.counters.identifier_samples > 50
    assert row.peak_force_N == pytest.approx(float(np.linalg.norm(tr.wrench[:, :3],
                                                                  axis=1).max()))
