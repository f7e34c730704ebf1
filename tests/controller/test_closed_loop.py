"""Closed loop with the REAL MuJoCo simulator core (services/simulator), the scenario's
stated model mismatch (``mismatch.DEFAULT``: friction, unknown payload, inertia errors,
biased/noisy/filtered/delayed F/T sensor, compliant grasp) and ground-truth constraint
paths. Durations are short here (CI); bench/control.py runs 60 s per mode."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_closed_loop import ground_truth_line, path_deviation, run_loop
from ctl_commands import JumpingCommands, WorkspaceCommands

from robots import indy7
from services.controller import make_controller
from services.simulator.scenes import get_scene, scene_names

FREE_SECONDS = 2.0
CONTACT_SECONDS = 2.0
RANDOM_SECONDS = 3.0


@pytest.mark.parametrize("scene", scene_names())
def test_n3_stays_within_1mm_of_ground_truth_path_n1_does_not(scene: str) -> None:
    """Detached, arbitrary commands (±10 cm, ±0.6 rad off the path, jumping)."""
    sc = get_scene(scene)
    line = ground_truth_line(sc.fixture)
    steps = int(FREE_SECONDS * 1000)
    dev = {}
    for mode in ("N3", "N1"):
        cmd = JumpingCommands(sc.fixture.T_base_handle0, seed=7, dp=0.10, dr=0.6)
        r = run_loop(scene, mode, cmd, steps, line, attached=False)
        assert np.all(np.isfinite(r.tau))
        dev[mode] = float(path_deviation(line, r.p_tcp_true, every=5).max())
    assert dev["N3"] < 1e-3, dev
    assert dev["N1"] > 5e-3, dev


CONTACT_SCENES = [
    "prismatic",
    "revolute_r30",
    "helical_r7p7_h3",
    *(
        pytest.param(s, marks=pytest.mark.slow)
        for s in ("revolute_r25", "revolute_r35", "helical_r7p7_h15", "helical_r10p5_h3",
                  "helical_r10p5_h15")
    ),
]


@pytest.mark.parametrize("scene", CONTACT_SCENES)
def test_c4_contact_force_below_c3(scene: str) -> None:
    """Attached; the same off-path commands for both (the paper replays C4's commands for
    C3; our commands are operator-side, so replaying them is the same thing)."""
    sc = get_scene(scene)
    line = ground_truth_line(sc.fixture)
    force = {}
    for mode in ("C4", "C3"):
        cmd = JumpingCommands(sc.fixture.T_base_handle0, seed=3, dp=0.05, dr=0.3)
        r = run_loop(scene, mode, cmd, int(CONTACT_SECONDS * 1000), line, attached=True,
                     log_truth=False)
        f = np.linalg.norm(r.wrench[:, :3], axis=1)
        force[mode] = (float(np.mean(f)), float(np.max(f)))
    assert force["C4"][0] < 0.5 * force["C3"][0], force
    assert force["C4"][1] < force["C3"][1], force


def _workspace_ok(p: np.ndarray) -> bool:
    """Inside the arm's reach (0.9 m sphere about the shoulder) and above the floor."""
    shoulder = np.array([0.0, 0.0, 0.2995])
    return bool(np.all(np.linalg.norm(p - shoulder, axis=1) < 0.9) and np.all(p[:, 2] > 0.0))


@pytest.mark.parametrize("mode", ["N1", "N2", "N3", "N4", "C1", "C2", "C3", "C4", "IDENT"])
def test_random_commands_closed_loop_bounded(mode: str) -> None:
    """1 kHz, random workspace-wide jumping commands (free motion for N/IDENT, attached to the
    30 cm door with ±5 cm / ±0.3 rad commands for C): no NaN, |q̇| and |τ| within limits,
    TCP inside the workspace."""
    steps = int(RANDOM_SECONDS * 1000)
    cmd: JumpingCommands | WorkspaceCommands
    if mode.startswith("C"):
        sc = get_scene("revolute_r30")
        cmd = JumpingCommands(sc.fixture.T_base_handle0, seed=11, dp=0.05, dr=0.3)
        attached = True
    else:
        sc = get_scene("door_free")
        cmd = WorkspaceCommands(sc.fixture.T_base_handle0, seed=11)
        attached = False
    line = ground_truth_line(sc.fixture)
    r = run_loop(sc.name, mode, cmd, steps, line, attached=attached,
                 controller=make_controller(mode))
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.q))
    assert np.all(np.abs(r.tau) <= indy7.TORQUE_LIMITS + 1e-9)
    assert np.all(np.abs(r.dq) < indy7.VELOCITY_LIMITS)
    assert _workspace_ok(r.p_tcp_true)
