"""`screwrail experiment table1|free-motion|interaction|all|sensitivity`: the paper's section
IV, simulated.

table1 identifies the eight constraints of Table I; free-motion runs N1-N4 on the detached
door (Figs. 8, 9); interaction runs C1-C4 and N3 attached to a drawer, a door and a valve
(Fig. 10); all runs the three. Free motion and interaction also run in the headline regime
(the sensitivity grid's headline cell; --no-headline skips it), whose tables lead report.md.
Every run is one process per worker on simulated time, deterministic
from --seed; --out gets report.md, JSON metrics, the figures, and per run a Rerun recording,
a CSV and the command stream (docs/experiments.md). `python -m experiments.cli ...` takes
the same arguments. sensitivity runs the interaction and free-motion runs over the declared
grid of plant regimes (docs/experiments.md; --full: the product of its axes) and writes
sensitivity.md, sensitivity.json and a heat map per metric; it is not part of all.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.progress import ProgressBar
from experiments.settings import Settings
from experiments.suite import EXPERIMENTS, run_suite

log = logging.getLogger(__name__)

DEFAULT_OUT = Path("experiment-results")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("which", choices=(*EXPERIMENTS, "all", "sensitivity"),
                        help="experiment to run")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output directory (default: {DEFAULT_OUT})")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random source")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="worker processes (default: the CPU count); 1 = in-process")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="shorten every task by this factor (0.05..1; quick looks)")
    parser.add_argument("--no-rrd", action="store_true", help="skip the Rerun recordings")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-headline", action="store_true",
                        help="free-motion, interaction, all: skip the headline regime's runs "
                             "(the default plant's only)")
    parser.add_argument("--full", action="store_true",
                        help="sensitivity: the product of every axis (default: the declared "
                             "plane and one-at-a-time axes)")
    parser.add_argument("--cell", action="append", default=None, metavar="NAME",
                        help="sensitivity: run only this cell of the grid (repeatable; "
                             "'headline' = the headline regime)")


def handle(args: argparse.Namespace) -> int:
    """Run the chosen experiment(s); prints where the report is."""
    if args.which == "sensitivity":
        return _sensitivity(args)
    which = set(EXPERIMENTS) if args.which == "all" else {args.which}
    settings = Settings(seed=args.seed, scale=args.scale, jobs=max(1, args.jobs),
                        rrd=not args.no_rrd, headline=not args.no_headline)
    bar = ProgressBar(1.0, f"experiment {args.which}", enabled=not args.no_progress)
    t0 = time.perf_counter()
    try:
        res = run_suite(which, settings, args.out, bar)
    finally:
        bar.close()
    log.info("experiment %s: %d runs, %d files, %.0f s wall; report: %s", args.which,
             len(res.runs), len(res.files), time.perf_counter() - t0, args.out / "report.md")
    return 0


def _sensitivity(args: argparse.Namespace) -> int:
    from experiments.sensitivity import run_grid, select_cells

    cells = select_cells(args.full, args.cell)
    bar = ProgressBar(1.0, "experiment sensitivity", enabled=not args.no_progress)
    t0 = time.perf_counter()
    try:
        results, files = run_grid(args.out, max(1, args.jobs), bar=bar, cells=cells)
    finally:
        bar.close()
    log.info("experiment sensitivity: %d cells, %d files, %.0f s wall; report: %s",
             len(results), len(files), time.perf_counter() - t0, args.out / "sensitivity.md")
    return 0


def register(subparsers: Any) -> None:
    """Add the `experiment` sub-command (handler: `handle`)."""
    p = subparsers.add_parser("experiment", help="reproduce the paper's experiments (IV)",
                              description=__doc__)
    add_arguments(p)
    p.set_defaults(handler=handle)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.cli", description=__doc__)
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return handle(args)


if __name__ == "__main__":
    sys.exit(main())
