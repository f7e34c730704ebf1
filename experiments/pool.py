"""Run independent lock-step runs in worker processes (each run stays deterministic: it
depends only on its RunSpec), write each run's files there, and report progress.

`jobs=1` runs in this process (tests, debugging); otherwise a spawn-context process pool.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import se3
from experiments.artifacts import write_commands, write_csv, write_rrd
from experiments.lockstep import EmulatedSource, RunSpec, Trajectory, run
from experiments.progress import ProgressBar

log = logging.getLogger(__name__)

_QUEUE: Any = None  # the worker's progress queue (set by the pool initializer)


@dataclass(frozen=True, eq=False)
class Job:
    """One run and where its files go (out_dir None: no files)."""

    spec: RunSpec
    out_dir: Path | None = None
    reference: se3.ConstraintLine | None = None  # ground-truth path for the recording
    expected_seconds: float = 10.0  # [s simulated] for the progress bar
    rrd: bool = True
    csv: bool = True


@dataclass(frozen=True, eq=False)
class JobResult:
    trajectory: Trajectory
    files: tuple[Path, ...]


def _init_worker(q: Any) -> None:
    global _QUEUE
    _QUEUE = q
    logging.basicConfig(level=logging.WARNING)


def _report(seconds: float) -> None:
    if _QUEUE is not None:
        _QUEUE.put(seconds)


def execute(job: Job, progress: Any = None) -> JobResult:
    """Run the job's spec and write its CSV and recording."""
    traj = run(job.spec, progress if progress is not None else _report)
    files: list[Path] = []
    if job.out_dir is not None:
        base = job.out_dir / job.spec.label
        if job.csv:
            files.append(write_csv(traj, base.with_suffix(".csv")))
        if job.rrd:
            files.append(write_rrd(traj, base.with_suffix(".rrd"), job.reference))
        if isinstance(job.spec.source, EmulatedSource):
            files.append(write_commands(traj, base.with_suffix(".commands.jsonl")))
    return JobResult(traj, tuple(files))


@dataclass(frozen=True, eq=False)
class Task:
    """A job that can only be built once the runs named in `after` have finished."""

    label: str
    after: tuple[str, ...]
    make: Callable[[dict[str, Trajectory]], Job]
    priority: int = 0  # among ready tasks, lower runs first (put the critical path first)
    expected_seconds: float = 10.0  # [s simulated]; among equal priorities, longest first


class Runner:
    """Executes batches of jobs with a shared progress bar (context manager)."""

    def __init__(self, jobs: int, bar: ProgressBar) -> None:
        self.jobs = max(1, int(jobs))
        self.bar = bar
        self._pool: ProcessPoolExecutor | None = None
        self._queue: Any = None
        if self.jobs > 1:
            ctx = mp.get_context("spawn")
            self._queue = ctx.Queue()
            self._pool = ProcessPoolExecutor(
                self.jobs, mp_context=ctx, initializer=_init_worker, initargs=(self._queue,)
            )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def run(self, jobs: Sequence[Job]) -> list[JobResult]:
        """All jobs of a batch (independent of each other), results in order."""
        labels = [j.spec.label for j in jobs]
        if len(set(labels)) != len(labels):
            raise ValueError(f"run labels must be unique (they name the files): {labels}")
        if self._pool is None:
            out = []
            for j in jobs:
                self.bar.note(j.spec.label)
                out.append(execute(j, self.bar.advance))
            return out
        futures: dict[Future[JobResult], int] = {
            self._pool.submit(execute, j): i for i, j in enumerate(jobs)
        }
        self.bar.note(f"{len(jobs)} runs: " + ", ".join(labels))
        results: dict[int, JobResult] = {}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            self._drain()
            for f in done:
                results[futures[f]] = f.result()
        self._drain()
        return [results[i] for i in range(len(jobs))]

    def run_graph(self, tasks: Sequence[Task]) -> dict[str, JobResult]:
        """Run tasks as soon as the runs they depend on are done (keeps every worker busy)."""
        labels = [t.label for t in tasks]
        if len(set(labels)) != len(labels):
            raise ValueError(f"task labels must be unique: {labels}")
        missing = {d for t in tasks for d in t.after} - set(labels)
        if missing:
            raise ValueError(f"tasks depend on unknown runs {sorted(missing)}")
        done: dict[str, JobResult] = {}
        waiting = list(tasks)
        running: dict[Future[JobResult], str] = {}

        def ready(limit: int) -> list[Task]:
            out = [t for t in waiting if all(d in done for d in t.after)]
            out = sorted(out, key=lambda t: (t.priority, -t.expected_seconds))[:limit]
            for t in out:
                waiting.remove(t)
            return out

        def build(t: Task) -> Job:
            job = t.make({k: r.trajectory for k, r in done.items()})
            if job.spec.label != t.label:
                raise ValueError(f"task {t.label!r} built a job labelled {job.spec.label!r}")
            return job

        if self._pool is None:
            while waiting:
                batch = ready(1)
                if not batch:
                    raise ValueError(f"dependency cycle among {[t.label for t in waiting]}")
                for t in batch:
                    self.bar.note(t.label)
                    done[t.label] = execute(build(t), self.bar.advance)
            return done
        while waiting or running:
            for t in ready(self.jobs - len(running)):
                running[self._pool.submit(execute, build(t))] = t.label
            self.bar.note("running: " + ", ".join(sorted(running.values())))
            if not running:
                raise ValueError(f"dependency cycle among {[t.label for t in waiting]}")
            finished, _ = wait(set(running), timeout=0.2, return_when=FIRST_COMPLETED)
            self._drain()
            for f in finished:
                done[running.pop(f)] = f.result()
        self._drain()
        return done

    def _drain(self) -> None:
        while True:
            try:
                seconds = self._queue.get_nowait()
            except queue.Empty:
                return
            self.bar.advance(float(seconds))
