"""Golden lock-step results: what the deterministic compositions produce, recorded exactly.

Two records, both reproduced bit for bit by `test_golden.py`:

- ``lockstep_<scenario>.json``: the joint trajectory (q, dq of every state) of the whole
  scenario run as the distributed lock-step stack runs it (`run_inprocess`, which equals the
  stack over Zenoh bit for bit, tests/runtime/test_parity.py). Kept as the SHA-256 of each
  block of `BLOCK` states (float64 bytes) plus the values every `BLOCK` states, so a
  divergence names the first block that differs and by how much.
- ``experiments/<file>.json``: the metrics of ``screwrail experiment all`` (seed 0), with the
  wall-clock fields left out.

Re-record (``python tests/golden/golden.py record``) only for a change that states why the
results must change (a new plant, identifier or controller), never to make a refactor pass.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

HERE = Path(__file__).resolve().parent
BLOCK = 500
SCENARIOS = (("door_task", 0),)
"""(scenario, seed) of the recorded stack trajectories: the default whole task."""
EXPERIMENT_DIR = HERE / "experiments"
WALL_CLOCK_KEYS = frozenset({"wall_time_s", "phase_wall_s", "wall_s", "elapsed_s"})


def trajectory_record(q: NDArray[np.float64], dq: NDArray[np.float64]) -> dict[str, Any]:
    """Block hashes and block-start samples of a joint trajectory."""
    qd = np.ascontiguousarray(np.hstack([q, dq]), dtype=np.float64)
    blocks = [hashlib.sha256(qd[i:i + BLOCK].tobytes()).hexdigest()
              for i in range(0, len(qd), BLOCK)]
    samples = {str(i): [float(x) for x in qd[i]] for i in range(0, len(qd), BLOCK)}
    return {"states": len(qd), "block": BLOCK, "block_sha256": blocks, "samples": samples,
            "sha256": hashlib.sha256(qd.tobytes()).hexdigest()}


def run_trajectory(scenario: str, seed: int) -> dict[str, Any]:
    from screwrail.runtime.inprocess import run_inprocess
    from screwrail.runtime.scenarios import get_scenario

    steps = get_scenario(scenario).end_steps()
    tr = run_inprocess(scenario, steps, seed=seed)
    rec = trajectory_record(tr.q, tr.dq)
    rec.update(scenario=scenario, seed=seed, steps=steps)
    return rec


def trajectory_path(scenario: str, seed: int) -> Path:
    return HERE / f"lockstep_{scenario}_seed{seed}.json"


def first_difference(want: dict[str, Any], got: dict[str, Any]) -> str:
    """Where two trajectory records part, in words ('' when equal)."""
    if want["states"] != got["states"]:
        return f"{got['states']} states, recorded {want['states']}"
    for i, (a, b) in enumerate(zip(want["block_sha256"], got["block_sha256"], strict=True)):
        if a != b:
            k = i * want["block"]
            nxt = str(k + want["block"])
            dev = (max(abs(x - y) for x, y in zip(want["samples"][nxt], got["samples"][nxt],
                                                  strict=True))
                   if nxt in want["samples"] else float("nan"))
            return (f"states {k}..{k + want['block'] - 1} differ first; at state {nxt} the "
                    f"largest |q, dq| difference is {dev:.3g}")
    return ""


def without_wall_clock(x: Any) -> Any:
    """A JSON value without its wall-clock fields (they differ run to run)."""
    if isinstance(x, dict):
        return {k: without_wall_clock(v) for k, v in x.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(x, list):
        return [without_wall_clock(v) for v in x]
    return x


def experiment_numbers(out: Path) -> dict[str, Any]:
    """The JSON metrics of an ``experiment all`` output folder, by file name."""
    return {p.name: without_wall_clock(json.loads(p.read_text(encoding="utf-8")))
            for p in sorted(out.glob("*.json"))}


def run_experiments(out: Path) -> dict[str, Any]:
    from experiments.cli import main as experiment_main

    rc = experiment_main(["all", "--out", str(out), "--seed", "0", "--no-rrd",
                          "--no-progress"])
    if rc != 0:
        raise RuntimeError(f"experiment all exited {rc}")
    return experiment_numbers(out)


def json_differences(want: Any, got: Any, where: str = "") -> list[str]:
    """Every path where two JSON values differ (floats compared exactly; nan == nan)."""
    if isinstance(want, dict) and isinstance(got, dict):
        out = [f"{where}/{k}: missing" for k in want if k not in got]
        out += [f"{where}/{k}: new" for k in got if k not in want]
        for k in want.keys() & got.keys():
            out += json_differences(want[k], got[k], f"{where}/{k}")
        return out
    if isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            return [f"{where}: {len(got)} items, recorded {len(want)}"]
        return [d for i, (a, b) in enumerate(zip(want, got, strict=True))
                for d in json_differences(a, b, f"{where}[{i}]")]
    if isinstance(want, float) and isinstance(got, float) and math.isnan(want) and math.isnan(got):
        return []
    return [] if want == got else [f"{where}: {got!r}, recorded {want!r}"]


def record() -> None:
    for scenario, seed in SCENARIOS:
        path = trajectory_path(scenario, seed)
        path.write_text(json.dumps(run_trajectory(scenario, seed), indent=1) + "\n",
                        encoding="utf-8")
        print(f"wrote {path}")
    EXPERIMENT_DIR.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, numbers in run_experiments(Path(tmp)).items():
            (EXPERIMENT_DIR / name).write_text(json.dumps(numbers, indent=1, sort_keys=True)
                                               + "\n", encoding="utf-8")
            print(f"wrote {EXPERIMENT_DIR / name}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("record",))
    parser.parse_args(argv)
    record()
    return 0


if __name__ == "__main__":
    sys.exit(main())
