"""Simulator cost per 1 kHz step and in-process real-time factor, bare-MuJoCo baseline (JSON).

Run: .venv/bin/python bench/sim.py [--scene revolute_r30] [--steps 5000]

- ``step_us``: ``Simulator.step(tau)`` including the F/T compensation, the sensor model
  (noise, low-pass, delay), the protective-stop check, clipping and the assembly of the two
  output samples (aim <= 100 us).
- ``step_hold_us``: the same in safe hold (Pinocchio gravity each step).
- ``step_and_messages_us``: step + building the schemas' JointState and Wrench messages
  (pydantic objects, not encoded), if ``schemas`` is importable.
- ``baseline_mj_step_us``: bare ``mujoco.mj_step`` on the same compiled plant.
- ``realtime_factor``: simulated seconds per wall second over ``--steps`` steps (aim >= 10).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

from bench.timing import time_call  # noqa: E402
from robots import indy7  # noqa: E402
from services.simulator.core import Simulator  # noqa: E402
from services.simulator.mismatch import DEFAULT  # noqa: E402


def _rtf(fn, steps: int, dt: float) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    return steps * dt / (time.perf_counter() - t0)


def _message_builder(sim: Simulator, tau: np.ndarray):  # type: ignore[no-untyped-def]
    try:
        from schemas.robot import JointState, Wrench
    except ImportError as exc:  # the message layer is optional for this bench
        return None, f"schemas not importable: {exc}"
    probe = sim.step(tau)
    try:

        def build() -> None:
            st, w = sim.step(tau)
            JointState.model_construct(
                seq=st.seq,
                stamp=st.t,
                q=st.q.tolist(),
                dq=st.dq.tolist(),
                tau_measured=st.tau_measured.tolist(),
                status=str(st.status),
                sim_step=st.seq,
            )
            Wrench.model_construct(
                seq=w.state_seq,
                stamp=w.t,
                force=w.wrench[:3].tolist(),
                torque=w.wrench[3:].tolist(),
                state_seq=w.state_seq,
            )

        build()
    except Exception as exc:  # noqa: BLE001 - report, do not fail the bench
        return None, f"message build failed: {exc!r} (probe {probe[0].seq})"
    return build, "pydantic model_construct (no validation, no encoding)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scene", default="revolute_r30")
    parser.add_argument("--steps", type=int, default=5000)
    args = parser.parse_args()

    sim = Simulator(args.scene, DEFAULT)
    tau = indy7.RobotModel().gravity(np.asarray(sim.scene.start_q))
    results: dict[str, object] = {
        "scene": args.scene,
        "mismatch": DEFAULT.name,
        "nq": sim.model.nq,
        "step_us": time_call(lambda: sim.step(tau), repeat=3000),
        "step_hold_us": time_call(lambda: sim.step(None), repeat=3000),
    }
    sim.reset()
    build, note = _message_builder(sim, tau)
    if build is not None:
        results["step_and_messages_us"] = time_call(build, repeat=3000)
    results["step_and_messages_note"] = note

    bare = mujoco.MjData(sim.model)
    bare.qpos[sim.index.arm_qpos] = sim.scene.start_q
    bare.ctrl[:6] = tau
    results["baseline_mj_step_us"] = time_call(lambda: mujoco.mj_step(sim.model, bare), repeat=3000)
    sim.reset()
    results["realtime_factor"] = {
        "simulator": _rtf(lambda: sim.step(tau), args.steps, sim.dt),
        "baseline_mj_step": _rtf(lambda: mujoco.mj_step(sim.model, bare), args.steps, sim.dt),
        "aim": 10.0,
        "steps": args.steps,
    }
    results["aim_step_us"] = 100.0
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
