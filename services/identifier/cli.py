"""`screwrail identify FILE [--json]`: identify the constraint of a recorded demonstration.

Reads a CSV with a header (x,y,z required; qx,qy,qz,qw, t and fx,fy,fz,mx,my,mz optional) or
a whitespace-separated tracker log (`x y z qx qy qz qw [more columns]` or `x y z`; see
services/identifier/demonstration.py) and runs the batch fit on every row. Files without a
t column are taken at `--rate` Hz. By default the fit is set up for tracked data: the
position and orientation noise are estimated from the file and set the metric, single-frame
flips and jumps are rejected, a rotating joint's point and radius come from the positions,
and the type rule uses the sensor prior (`--sensor-prior`; `--sensor-prior 0 0` and `--raw`
for a robot's own kinematics). The wrench columns are the environment's wrench on the tool
(f [N], n [N m]) in the TCP frame, about the TCP unless `--sensor-origin` says where the F/T
sensor's origin is (TCP frame, axes parallel). With `--grasp-stiffness KT KR` the poses are
corrected for a compliant grasp before the fit; without it, and with the wrench columns, the
grasp's compliance is regressed from the data (the deviation from the fitted motion on the
wrench, compliance.py; `--rigid-grasp` uses the poses as measured). Exit codes: 0 identified
(the type may be "unknown"), 2 bad input (one line on stderr naming the problem and the
line). Also runnable as `python -m services.identifier.cli identify FILE [--json]`.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import se3
from services.identifier.config import TRACKER_PRIOR, IdentifierConfig, tracked_config
from services.identifier.demonstration import (
    DEFAULT_RATE,
    DemonstrationError,
    read_demonstration,
)
from services.identifier.estimate import ConstraintEstimate, ConstraintKind
from services.identifier.identify import IdentificationError, identify

EXIT_BAD_INPUT = 2


def register(subparsers: Any) -> None:
    """Add the ``identify`` command to the `screwrail` CLI."""
    parser = subparsers.add_parser(
        "identify",
        help="identify a constraint (prismatic/revolute/helical) from a demonstration CSV",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "file", type=Path,
        help="CSV with header (x,y,z required; qx,qy,qz,qw, t, fx,fy,fz,mx,my,mz optional; "
        "base frame, m, quaternion x,y,z,w) or whitespace columns 'x y z qx qy qz qw [...]' "
        "or 'x y z'",
    )
    parser.add_argument(
        "--rate", type=float, default=None, metavar="HZ",
        help=f"sample rate of a file without a t column (default {DEFAULT_RATE:g} Hz)",
    )
    parser.add_argument(
        "--sensor-prior", nargs=2, type=float, metavar=("DEG_PER_M", "MM_PER_RAD"),
        default=None,
        help="systematic error the sensor may have: orientation drift per metre of travel "
        "[deg/m] and axial drift per radian of turn [mm/rad]; the richer model must exceed "
        "3x it (default: a tracker, 4 deg/m = 2 deg per 0.5 m and 9.55 mm/rad = 1 cm per "
        "60 deg; '0 0': none)",
    )
    parser.add_argument(
        "--raw", action="store_true",
        help="fit as for a robot's kinematics: fixed metric, no outlier rejection, geometry "
        "from the se(3) line, no sensor prior",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--grasp-stiffness", nargs=2, type=float, metavar=("KT", "KR"), default=None,
        help="stated grasp stiffness, translational [N/m] and rotational [N m/rad]: correct "
        "the poses for the grasp's deflection (needs the wrench columns)",
    )
    parser.add_argument(
        "--rigid-grasp", action="store_true",
        help="without --grasp-stiffness: use the poses as measured (default: the grasp's "
        "compliance is regressed from the wrench and the deviation from the fitted motion)",
    )
    parser.add_argument(
        "--sensor-origin", nargs=3, type=float, metavar=("X", "Y", "Z"), default=(0.0, 0.0, 0.0),
        help="origin of the wrench columns in the TCP frame [m] (default: at the TCP)",
    )
    parser.set_defaults(handler=run)


def config_from_args(args: argparse.Namespace) -> IdentifierConfig:
    """The identifier's configuration for the command-line flags."""
    ox, oy, oz = args.sensor_origin
    base = IdentifierConfig(wrench_origin_in_tcp=(ox, oy, oz),
                            estimate_compliance=not args.rigid_grasp)
    if args.grasp_stiffness is not None:
        kt, kr = args.grasp_stiffness
        base = replace(base, grasp_stiffness=(kt, kr))
    prior: tuple[float, float] | None = TRACKER_PRIOR
    if args.sensor_prior is not None:
        deg_per_m, mm_per_rad = args.sensor_prior
        prior = (float(np.deg2rad(deg_per_m)), mm_per_rad * 1e-3)
        if prior == (0.0, 0.0):
            prior = None
    if args.raw:
        return replace(base, sensor_prior=prior if args.sensor_prior is not None else None)
    return tracked_config(base, prior)


def _floats(a: np.ndarray | None) -> list[float] | None:
    return None if a is None else [float(x) for x in a]


def estimate_to_json(e: ConstraintEstimate) -> dict[str, Any]:
    """The JSON object of `screwrail identify --json` (base frame; line, lambda_bar in T0's)."""
    p0, q0 = se3.pq_from_pose(e.T0)
    rotating = e.kind in (ConstraintKind.REVOLUTE, ConstraintKind.HELICAL)
    u = e.uncertainty
    return {
        "type": e.kind.value,
        "axis": _floats(e.base.axis),
        "point": _floats(e.base.point) if rotating else None,
        "pitch": e.base.pitch if rotating else None,
        "lead": e.base.lead if rotating else None,
        "radius": e.base.radius if rotating else None,
        "T0": {"position": _floats(p0), "quaternion_xyzw": _floats(q0)},
        "line": _floats(e.line),
        "lambda_bar": _floats(e.lambda_bar),
        "rho": e.rho,
        "med": e.med,
        "samples_used": e.samples_used,
        "singular_value_ratio": e.singular_value_ratio,
        "uncertainty": {
            "confidence": u.confidence,
            "axis_deg": u.axis_deg,
            "radius_m": u.radius_m if rotating else None,
            "pitch_m_per_rad": u.pitch_m_per_rad if rotating else None,
        },
        "reason": e.evidence.reason,
        "samples_rejected": e.samples_rejected,
        "grasp_compliance": _compliance_json(e),
        "noise": {
            "position_m": e.noise_position,
            "orientation_deg": None if e.noise_orientation is None
            else float(np.rad2deg(e.noise_orientation)),
        },
    }


def _compliance_json(e: ConstraintEstimate) -> dict[str, float | None] | None:
    """The grasp compliance estimated from the data and applied (None: not estimated)."""
    c = e.evidence.grasp_compliance
    if c is None:
        return None
    return {"translational_m_per_N": c[0], "rotational_rad_per_Nm": c[1],
            "stiffness_N_per_m": 1.0 / c[0] if c[0] > 0 else None,
            "stiffness_Nm_per_rad": 1.0 / c[1] if c[1] > 0 else None}


def summary(e: ConstraintEstimate, path: str) -> str:
    """A readable summary of an estimate."""
    u = e.uncertainty
    lines = [f"{path}: {e.kind.value} ({e.samples_used} samples, {e.samples_rejected} "
             f"rejected)", f"  {e.evidence.reason}"]
    if e.noise_position is not None:
        rot = ("" if e.noise_orientation is None
               else f", orientation {np.rad2deg(e.noise_orientation):.2f} deg")
        lines.append(f"  noise (per axis)   position {e.noise_position * 1e3:.2f} mm{rot}; "
                     f"rho {e.rho:.3f} m")
    ax = ", ".join(f"{x:+.4f}" for x in e.base.axis)
    lines.append(f"  axis (base frame)  [{ax}]  +- {u.axis_deg:.3f} deg (95 %)")
    if e.kind in (ConstraintKind.REVOLUTE, ConstraintKind.HELICAL):
        assert e.base.point is not None and e.base.radius is not None
        assert e.base.pitch is not None and e.base.lead is not None
        assert u.radius_m is not None and u.pitch_m_per_rad is not None
        pt = ", ".join(f"{x:+.4f}" for x in e.base.point)
        lines.append(f"  point on axis      [{pt}] m")
        lines.append(
            f"  radius             {e.base.radius * 1e3:.2f} mm +- {u.radius_m * 1e3:.2f} mm"
        )
        lines.append(
            f"  pitch              {e.base.pitch * 1e3:.3f} mm/rad (lead {e.base.lead * 1e3:.2f} "
            f"mm/rev) +- {u.pitch_m_per_rad * 1e3:.3f} mm/rad"
        )
    travel_mm = e.evidence.extent_translation * 1e3
    travel_deg = np.rad2deg(e.evidence.extent_rotation)
    lines.append(
        f"  MED {e.med:.2e}, sigma2/sigma1 {e.singular_value_ratio:.3f}, travel "
        f"{travel_mm:.0f} mm / {travel_deg:.1f} deg"
    )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Handler of `screwrail identify`."""
    try:
        config = config_from_args(args)
        demo = read_demonstration(args.file, args.rate)
        if config.grasp_stiffness is not None and demo.wrenches is None:
            raise DemonstrationError("--grasp-stiffness needs the columns fx,fy,fz,mx,my,mz")
        # numerical warnings (overflow on absurd coordinates) must not add stderr lines: the
        # outcome is an estimate or one error line
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            estimate = identify(demo.poses, demo.wrenches, config, t_last=float(demo.t[-1]),
                                has_orientation=demo.has_orientation)
    except (DemonstrationError, IdentificationError, ValueError) as exc:
        sys.stderr.write(f"screwrail identify: error: {exc}\n")
        return EXIT_BAD_INPUT
    if args.json:
        sys.stdout.write(json.dumps(estimate_to_json(estimate)) + "\n")
    else:
        sys.stdout.write(summary(estimate, str(args.file)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry: `python -m services.identifier.cli identify FILE.csv [--json]`."""
    parser = argparse.ArgumentParser(prog="screwrail")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
