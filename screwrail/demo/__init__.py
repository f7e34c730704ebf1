"""`screwrail demo`: the distributed stack identifies an attached door, then C4 vs C3.

Three fresh `screwrail up` stacks on the door of Table I (r = 30 cm): a careful operator
demonstrates the door and the identifier fits it; a careless operator then opens it under
C4 (projection + Lie group control) with that constraint, and the same recorded stream is
replayed under C3. The summary compares the identified and true screw and the contact
forces (docs/demo.md).

    screwrail demo [--out DIR] [--clock lockstep|realtime] [--seed N] [--quick] [--verbose]

Writes DIR/summary.json, DIR/demo.rrd (Rerun) and DIR/careless_stream.jsonl (the recorded
device frames) and prints the summary. Exit code 0 when the demo ran; 1 when a stack did not
come up or a phase failed (the reason is logged).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from screwrail.runtime.config import CLOCK_MODES

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"),
                        help="output folder (summary.json, demo.rrd, careless_stream.jsonl)")
    parser.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true",
                        help="shorter tasks (30 deg door, ~3 s identification): for tests")
    parser.add_argument("--verbose", action="store_true",
                        help="show every service's output (screwrail.stack.* loggers)")


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add `demo` to the screwrail CLI (parser.set_defaults(handler=run))."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "demo", help="identify the door, then careless teleoperation under C3 vs C4",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    parser.set_defaults(handler=run)
    return parser


def build_summary(demo: Any, wall_s: float) -> dict[str, Any]:
    from screwrail.demo.summary import phase_summary, screw_comparison

    cfg = demo.cfg
    phases = {n: phase_summary(r.data, r.wall_s, r.restarts, r.gave_up, r.operator_haptics,
                               r.operator_haptic_stops) for n, r in demo.phases.items()}
    c3, c4 = phases.get("C3", {}), phases.get("C4", {})
    return {
        "clock": cfg.clock, "seed": cfg.seed, "quick": cfg.quick, "wall_s": wall_s,
        "scene": demo.scene.name, "scene_description": demo.scene.description,
        "truth_source": "scene fixture (MuJoCo hinge: exact axis; experiments.scenes."
                        "ground_truth with the simulator's default mismatch)",
        "screw": screw_comparison(demo.estimate, demo.truth, cfg.travel),
        "estimate": demo.estimate.model_dump(mode="json"),
        "phases": phases,
        "comparison": {
            "force_peak_C4_N": c4.get("force_peak_N", float("nan")),
            "force_peak_C3_N": c3.get("force_peak_N", float("nan")),
            "moment_peak_C4_Nm": c4.get("moment_peak_Nm", float("nan")),
            "moment_peak_C3_Nm": c3.get("moment_peak_Nm", float("nan")),
            "protective_stops_C4": c4.get("protective_stops", -1),
            "protective_stops_C3": c3.get("protective_stops", -1),
            "c4_lower_peak_force": c4.get("force_peak_N", 0) < c3.get("force_peak_N", 0),
            "replayed_frames": len(demo.recorded),
            "c3_constraint": "none (C3 has no projection; see docs/demo.md)",
        },
        "files": {"summary": str(cfg.out / "summary.json"), "recording": str(demo.rrd),
                  "stream": str(cfg.out / "careless_stream.jsonl")},
    }


def run(args: argparse.Namespace) -> int:
    """The demo; returns the exit code."""
    from screwrail.demo.operator import write_frames
    from screwrail.demo.run import ESTIMATE_FILE, Demo, DemoConfig
    from screwrail.demo.stack import StackError

    if not args.verbose:
        logging.getLogger("screwrail.stack").setLevel(logging.WARNING)
    cfg = DemoConfig(out=args.out, clock=args.clock, seed=args.seed, quick=args.quick)
    wall0 = time.monotonic()
    demo = Demo(cfg)
    try:
        demo.run()
    except (StackError, OSError, ConnectionError) as exc:
        log.error("demo failed: %s", exc)
        return 1
    except KeyboardInterrupt:
        log.error("demo interrupted")
        return 130
    finally:
        demo.close()
    write_frames(cfg.out / "careless_stream.jsonl", demo.recorded,
                 {"phase": "C4", "scenario": "demo_careless", "clock": cfg.clock,
                  "seed": cfg.seed})
    summary = build_summary(demo, time.monotonic() - wall0)
    path = cfg.out / "summary.json"
    path.write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    from screwrail.demo.summary import text

    sys.stdout.write(text(summary) + "\n")
    rrd = cfg.out / "demo.rrd"
    viewer = Path(sys.executable).with_name("rerun")
    sys.stdout.write(f"outputs in {cfg.out}/: summary.json, demo.rrd, careless_stream.jsonl, "
                     f"{ESTIMATE_FILE}\n"
                     f"open the recording: {viewer} {rrd}   (in a browser: {viewer} "
                     f"--serve-web {rrd})\n")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m screwrail.demo ...`"""
    parser = argparse.ArgumentParser(prog="screwrail demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    return run(args)
