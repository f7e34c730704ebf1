"""Codec benchmark: encode+decode time of 1 kHz-sized and large messages, with a baseline.

Run: ``.venv/bin/python bench/codec.py [--iterations N]``. Prints one JSON object:
per case p50/p99/max [µs] over N timed calls, and the same for a baseline
(`json.dumps` + `json.loads` of the same dict, no validation) measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
from pathlib import Path
from typing import Any

import pydantic

# Import the packages from the repository root, as bench/se3.py does.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import schemas as s  # noqa: E402
from bench.timing import time_call  # noqa: E402


def _joint_state() -> s.JointState:
    v = tuple(math.sin(0.1 * i) for i in range(6))
    return s.JointState(seq=123456, stamp=12.345, q=v, dq=v, tau_measured=v, status="ok",
                        sim_step=123456)


def _constraint() -> s.ConstraintEstimate:
    quat = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    pose = s.Pose(position=(0.4, -0.1, 0.3), quaternion_xyzw=quat)
    return s.ConstraintEstimate(
        seq=7, stamp=12.3, t0=pose, line=(0.06, 0.0, 0.0, 0.0, 0.0, 0.8),
        lambda_bar=(0.01, 0.02, 0.03, 0.04, 0.05, 0.06), rho=0.1, kind="helical",
        axis=(0.0, 0.0, 1.0), point=(0.5, 0.0, 0.3), pitch=0.0048, radius=0.077,
        uncertainty=s.Uncertainty(axis_deg=0.8, radius_m=0.001, pitch_m_per_rad=0.0002),
        med=0.004, samples_used=100, singular_value_ratio=0.03,
    )


def _case(msg: s.Message, iterations: int) -> dict[str, Any]:
    key = s.key_for(type(msg), "indy7")
    payload = s.encode(msg)
    as_dict = json.loads(payload)
    if s.decode(key, payload) != msg:
        raise RuntimeError(f"{type(msg).__name__} does not round-trip")
    warmup = min(2000, iterations)
    return {
        "payload_bytes": len(payload),
        "encode_decode": time_call(lambda: s.decode(key, s.encode(msg)), iterations, warmup),
        "encode": time_call(lambda: s.encode(msg), iterations, warmup),
        "decode": time_call(lambda: s.decode(key, payload), iterations, warmup),
        "baseline_json_dumps_loads": time_call(
            lambda: json.loads(json.dumps(as_dict)), iterations, warmup
        ),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--iterations", type=int, default=20_000)
    args = parser.parse_args()
    js = _case(_joint_state(), args.iterations)
    result = {
        "bench": "codec",
        "python": platform.python_version(),
        "pydantic": pydantic.VERSION,
        "iterations": args.iterations,
        "aim_joint_state_encode_decode_p50_us": 20.0,
        "joint_state": js,
        "constraint_estimate": _case(_constraint(), args.iterations),
        "joint_state_ratio_to_baseline_p50": round(
            js["encode_decode"]["p50_us"] / js["baseline_json_dumps_loads"]["p50_us"], 3
        ),
    }
    sys.stdout.write(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
