"""µs per call of each se3 function and of Pinocchio's counterpart, in the same run (JSON).

Run: .venv/bin/python bench/se3.py
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

# This script's own folder would shadow the se3 package: import from the repository root.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import se3  # noqa: E402
from bench.timing import time_call  # noqa: E402


def main() -> None:
    rng = np.random.default_rng(0)
    xi = rng.normal(size=6)
    xi_dot = rng.normal(size=6)
    T = se3.exp(xi)
    M = pin.SE3(T)
    motion = pin.Motion(xi)
    results: dict[str, object] = {
        "exp": {"se3": time_call(lambda: se3.exp(xi)),
                "pinocchio": time_call(lambda: pin.exp6(motion))},
        "log": {"se3": time_call(lambda: se3.log(T)), "pinocchio": time_call(lambda: pin.log6(M))},
        "dexp": {"se3": time_call(lambda: se3.dexp(xi)),
                 "pinocchio_Jexp6": time_call(lambda: pin.Jexp6(motion))},
        "dexp_inv": {"se3": time_call(lambda: se3.dexp_inv(xi)),
                     "pinocchio_Jlog6": time_call(lambda: pin.Jlog6(M))},
        "dexp_dot": {"se3": time_call(lambda: se3.dexp_dot(xi, xi_dot))},
        "ad": {"se3": time_call(lambda: se3.ad(xi))},
    }
    poses = se3.exp(rng.normal(size=(10_000, 6)))
    runs = []
    for _ in range(20):
        t0 = time.perf_counter()
        se3.log(poses)
        runs.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for k in range(10_000):
        pin.log6(pin.SE3(poses[k]))
    pin_loop = time.perf_counter() - t0
    results["log_stack_10000"] = {
        "se3_ms_p50": 1e3 * float(np.median(runs)),
        "aim_ms": 20.0,
        "pinocchio_python_loop_ms": 1e3 * pin_loop,
    }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
