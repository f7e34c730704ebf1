"""Clock 1 as the reference of the parity test: a runtime scenario in one process.

The composition is the experiments' (`experiments.lockstep.run`); this picks what the
distributed lock-step stack does: the wire's edge conversions (screwrail/runtime/edges.py),
the scenario's emulated operator answering the bridge's clock ticks through the bridge's
device stage, the reshaper's stage (unseeded; the operator's constrain latch decides the
projection), the identifier node's keyed fit of each demonstration (with the simulated
grasp's stated stiffness, as docker-compose.yml gives the identifier node), no automatic
re-enable. A run of `steps` steps
equals `screwrail up` / `tests/runtime/test_parity.py`'s stack bit for bit.
"""

from __future__ import annotations

import math

from experiments.lockstep import ConstraintSource, RunSpec, ScenarioSource, Trajectory, run
from schemas.budgets import PERIOD_S as DT
from screwrail.runtime.scenarios import get_scenario
from services.identifier.compliance import grasp_config
from services.simulator.mismatch import DEFAULT


def run_inprocess(
    scenario: str,
    steps: int,
    seed: int = 0,
    tick_every: int = 20,
    mode: str | None = None,
    sample_every: int = 10,
) -> Trajectory:
    """Run `steps` simulator steps of `scenario` with every core in this process, as the
    distributed stack runs it (`Trajectory.q`/`.dq`: states 0..steps;
    `.constraint_changes`: the identified lines, from the tick they are in force)."""
    sc = get_scenario(scenario)
    return run(RunSpec(
        scene=sc.get_scene(), controller=mode or sc.mode,
        source=ScenarioSource(scenario, seed), duration=steps * DT, seed=seed,
        constraint_source=ConstraintSource.DEMONSTRATION, identify=True,
        tail=math.inf, re_enable_after=None, tick_every=tick_every,
        identifier_every=sample_every, name=f"{scenario}_inprocess",
        identifier_config=grasp_config(DEFAULT.attachment_stiffness),
        operator_constrains=True, seed_reshaper=False, wire=True,
    ))
