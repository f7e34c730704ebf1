"""Start-up time of the command line: `screwrail --help` against `python -c "import numpy"`.

Run: ``.venv/bin/python bench/cli_startup.py [--runs N]``. Runs both commands N times each,
interleaved (so that both see the same machine load), each as a fresh process, and prints one
JSON object: median and p99 wall time [ms] of each, the ratio of the medians (the aim is at
most 1.5) and the load average during the run. The `screwrail` console script next to this
interpreter is used when present, else ``python -m screwrail.cli``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

AIM_RATIO = 1.5


def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "screwrail"
    if script.is_file():
        return [str(script), "--help"]
    return [sys.executable, "-m", "screwrail.cli", "--help"]


def baseline_command() -> list[str]:
    return [sys.executable, "-c", "import numpy"]


def wall_ms(argv: Sequence[str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    elapsed = (time.perf_counter() - t0) * 1e3
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-2000:]!r}")
    return elapsed


def p99(values: Sequence[float]) -> float:
    """The 99th percentile (nearest rank)."""
    ordered = sorted(values)
    return ordered[max(0, math.ceil(0.99 * len(ordered)) - 1)]


def measure(runs: int) -> dict[str, object]:
    cli, base = cli_command(), baseline_command()
    wall_ms(cli), wall_ms(base)  # warm the file cache once
    load_before = os.getloadavg()
    cli_t, base_t = [], []
    for _ in range(runs):
        cli_t.append(wall_ms(cli))
        base_t.append(wall_ms(base))
    load_after = os.getloadavg()
    ratio = statistics.median(cli_t) / statistics.median(base_t)
    return {
        "runs": runs,
        "screwrail_help_ms": {"median": statistics.median(cli_t), "p99": p99(cli_t),
                              "command": " ".join(cli)},
        "import_numpy_ms": {"median": statistics.median(base_t), "p99": p99(base_t),
                            "command": " ".join(base)},
        "ratio_median": ratio,
        "aim_ratio": AIM_RATIO,
        "within_aim": ratio <= AIM_RATIO,
        "load_average_1min": {"before": load_before[0], "after": load_after[0]},
        "cpus": os.cpu_count(),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=30, help="runs of each command")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    print(json.dumps(measure(args.runs), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
