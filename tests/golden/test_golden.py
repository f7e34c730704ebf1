"""The deterministic lock-step results reproduce their recorded values bit for bit
(tests/golden/golden.py says what is recorded and when re-recording is allowed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from golden import (
    EXPERIMENT_DIR,
    SCENARIOS,
    first_difference,
    json_differences,
    run_experiments,
    run_trajectory,
    trajectory_path,
)


@pytest.mark.timeout(900)
@pytest.mark.parametrize(("scenario", "seed"), SCENARIOS)
def test_stack_trajectory_reproduces_the_recorded_one(scenario: str, seed: int) -> None:
    want = json.loads(trajectory_path(scenario, seed).read_text(encoding="utf-8"))
    got = run_trajectory(scenario, seed)
    assert got["sha256"] == want["sha256"], first_difference(want, got)


@pytest.mark.timeout(2700)  # ~1.5-2.5 min idle on 2 cores; 15 min at load 9-20
def test_experiment_numbers_reproduce_the_recorded_ones(tmp_path: Path) -> None:
    want = {p.name: json.loads(p.read_text(encoding="utf-8"))
            for p in sorted(EXPERIMENT_DIR.glob("*.json"))}
    assert want, f"nothing recorded in {EXPERIMENT_DIR}"
    got = run_experiments(tmp_path)
    diffs = json_differences(want, got)
    assert not diffs, f"{len(diffs)} differences, first: {diffs[:10]}"
