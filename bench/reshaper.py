"""µs per reshaper update (passthrough, constrained, hand-over) and per closest-point search,
with a same-run baseline (one se3.exp / se3.log call), as JSON.

Run: .venv/bin/python bench/reshaper.py
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import numpy as np

# This script's own folder would shadow the se3 package: import from the repository root.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import se3  # noqa: E402
from bench.timing import time_call  # noqa: E402
from services.metrics import constraint_line_from_screw, track_closest_alphas  # noqa: E402
from services.reshaper import OperatorInput, Reshaper, ReshaperConfig  # noqa: E402

DT = 0.02  # [s] 50 Hz


def _door() -> se3.ConstraintLine:
    T0 = se3.pose_from_pq([0.45, -0.1, 0.35], se3.matrix_to_quat(se3.so3_exp([0.3, -2.0, 0.4])))
    return constraint_line_from_screw(T0, [0.0, 0.0, 1.0], T0[:3, 3] + [0.3, 0.0, 0.0], 0.0)


def _update_loop(
    line: se3.ConstraintLine | None, constrained: bool, config: ReshaperConfig,
    seed: bool = False,
) -> dict[str, float]:
    """Steady-state updates: a new command (seq + 1) every call, 2 mm / 1 deg off the path,
    sweeping +-60 degrees of the door (re-anchoring included when it happens). With `seed`,
    the reshaper starts 5 cm away, so the first command starts a hand-over."""
    rng = np.random.default_rng(0)
    door = _door()
    n = 512
    alphas = np.sin(np.linspace(0, 2 * np.pi, n)) * 1.0 / float(np.linalg.norm(door.line[3:]))
    cmds = [door.pose_at(a) @ se3.exp(np.concatenate([rng.normal(scale=0.002, size=3),
                                                       rng.normal(scale=0.017, size=3)]))
            for a in alphas]
    r = Reshaper(config)
    if seed:
        r.seed(door.pose_at(0.0) @ se3.exp(np.array([0.05, 0, 0, 0, 0, 0.3])), 0.0)
    counter = itertools.count(1)

    def step() -> None:
        k = next(counter)
        out = r.update(k * DT, OperatorInput(cmds[k % n], constrained, True, k), line)
        assert out is not None and out.blending == seed

    return time_call(step)


def _turning_loop() -> dict[str, float]:
    """Constrained updates while the door turns on and on, 2 deg per update, commands 2 mm /
    1 deg off the path: re-anchoring every 45 updates and its along-line hand-over included."""
    rng = np.random.default_rng(1)
    door = _door()
    per_deg = np.deg2rad(1.0) / float(np.linalg.norm(door.line[3:]))
    noise = [se3.exp(np.concatenate([rng.normal(scale=0.002, size=3),
                                     rng.normal(scale=0.017, size=3)])) for _ in range(256)]
    r = Reshaper()
    counter = itertools.count(1)

    def step() -> None:
        k = next(counter)
        T_cmd = door.pose_at(2 * k * per_deg) @ noise[k % 256]
        r.update(k * DT, OperatorInput(T_cmd, True, True, k), door)

    return time_call(step)


def main() -> None:
    door = _door()
    default = ReshaperConfig()
    # A hand-over that never ends: every update blends (worst case per update).
    endless = ReshaperConfig(handover_min_time=1e9)
    results: dict[str, object] = {
        "baseline": {
            "se3_exp": time_call(lambda: se3.exp(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))),
            "se3_log": time_call(lambda: se3.log(door.pose_at(0.7))),
        },
        "reshaper_update": {
            "passthrough_no_constraint": _update_loop(None, True, default),
            "constrained": _update_loop(door, True, default),
            "constrained_blending": _update_loop(door, True, endless, seed=True),
            "constrained_turning_with_reanchoring": _turning_loop(),
        },
    }
    p = door.pose_at(0.5)[:3, 3] + 0.003
    results["closest_point"] = {
        "ConstraintLine.closest_alpha": time_call(lambda: door.closest_alpha(p, 0.45, 1.0)),
        "metrics.track_closest_alphas_1_sample": time_call(
            lambda: track_closest_alphas(door, p[None, :], 0.45)),
    }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
