"""Parity: clock 1 (cores composed in one process) == clock 2 (paced lock-step over Zenoh).

Same scenario and seed; the operator moves (door_short: a 20 degree door opening after a 1 s
lead-in; door_identify: the same motion as a demonstration with identification, then 0.6 s
with the identified constraint in force under N2). Tolerance: bit-identical joint
trajectories (np.array_equal): every float crosses the wire as repr-precision JSON (exact),
both runs use the same edge conversions, and the 50 Hz chain and the identification are
keyed to simulator steps.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest

from schemas import ConstraintEstimate, JointState, Message, Setpoint
from schemas.convert import constraint_line
from screwrail.bus import ZenohBus
from screwrail.runtime.compose import services
from screwrail.runtime.inprocess import run_inprocess

SEED = 3
CASES = [("door_short", 1600), ("door_identify", 3400)]
IDENTIFIER_ENV = {s.name: s for s in services({})}["identifier"].environment


class Recorder:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.states: dict[int, JointState] = {}
        self.setpoints: list[Setpoint] = []
        self.estimates: list[ConstraintEstimate] = []

    def __call__(self, key: str, msg: Message) -> None:
        with self.lock:
            if isinstance(msg, JointState):
                self.states[msg.seq] = msg
            elif isinstance(msg, Setpoint):
                self.setpoints.append(msg)
            elif isinstance(msg, ConstraintEstimate):
                self.estimates.append(msg)


@pytest.mark.parametrize(("scenario", "steps"), CASES)
def test_lockstep_over_zenoh_equals_in_process(
    router: str, procs: Any, port: int, scenario: str, steps: int
) -> None:
    ref = run_inprocess(scenario, steps, seed=SEED)
    moved = np.abs(ref.q[-1] - ref.q[0]).max()
    assert moved > 1e-3, f"the reference run barely moves ({moved} rad): not a useful check"
    env = {"SCREWRAIL_SCENARIO": scenario, "SCREWRAIL_SEED": str(SEED),
           "SCREWRAIL_TICK_EVERY": "20", "OPERATOR_PORT": str(port),
           "SIM_WAIT_FOR": "controller,reshaper,identifier,operator_bridge",
           # as `screwrail up` gives it (docker-compose.yml): the simulated grasp's stiffness
           "IDENTIFIER_GRASP_STIFFNESS": IDENTIFIER_ENV["IDENTIFIER_GRASP_STIFFNESS"]}
    common = ["--connect", router]
    rec = Recorder()
    with ZenohBus.connect(router) as bus:
        bus.subscribe("screwrail/indy7/state/joint", rec)
        bus.subscribe("screwrail/indy7/reshaper/setpoint", rec)
        bus.subscribe("screwrail/indy7/identifier/constraint", rec)
        procs.spawn(["run", "controller", *common], "controller", **env)
        procs.spawn(["run", "reshaper", *common], "reshaper", **env)
        procs.spawn(["run", "identifier", *common], "identifier", **env)
        procs.spawn(["run", "operator_bridge", *common], "operator_bridge", **env)
        procs.spawn(["run", "emulated_operator"], "emulated_operator", **env)
        sim = procs.spawn(["run", "simulator", *common, "--max-steps", str(steps)],
                          "simulator", **env)
        rc = sim.wait(timeout=240)
        assert rc == 0, procs.log("simulator")
    with rec.lock:
        states = dict(rec.states)
        n_setpoints = len({tuple(s.pose_des.position) for s in rec.setpoints})
    assert set(range(steps + 1)) <= set(states), procs.log("simulator")
    q = np.array([states[k].q for k in range(steps + 1)])
    dq = np.array([states[k].dq for k in range(steps + 1)])
    assert n_setpoints > 5, "the operator chain produced no motion"
    diff = float(np.abs(q - ref.q).max())
    first = np.flatnonzero(np.any(q != ref.q, axis=1))[:1]
    with rec.lock:
        ests = [(e.stamp, e.line) for e in rec.estimates]
    ref_lines = [line for _, line in ref.constraint_changes]
    want = [(k, c.line) for k, c in ref.constraint_changes]
    assert np.array_equal(q, ref.q), (
        f"max |q_zenoh - q_inprocess| = {diff} rad, first differing step {first}, estimates "
        f"{ests} vs {want}"
    )
    assert np.array_equal(dq, ref.dq)
    with rec.lock:
        lines = [constraint_line(e) for e in rec.estimates]
    assert len(lines) == len(ref_lines)
    for got, line in zip(lines, ref_lines, strict=True):
        assert np.array_equal(got.line, line.line) and np.array_equal(got.T0, line.T0)
