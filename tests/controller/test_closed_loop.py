"""Closed loop with the REAL MuJoCo simulator core (services/simulator), the named plant
preset ``services.simulator.mismatch.MISMATCHES["default"]`` (friction, unknown payload,
inertia errors, biased/noisy/filtered/delayed F/T sensor, compliant grasp) and ground-truth
constraint paths. Durations are short here (CI); bench/control.py runs 60 s per mode.

The bounds are docs/control.md's measured figures for that plant plus a stated margin (each
written next to its bound with its reason), not the paper's: a broken controller that still
beats task PD by a little fails here. When the plant preset changes, these figures are
re-measured and the bounds with them."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_closed_loop import ground_truth_line, path_deviation, run_loop
from ctl_commands import JumpingCommands, WorkspaceCommands

from robots import indy7
from services.controller import make_controller
from services.simulator.mismatch import MISMATCHES
from services.simulator.scenes import get_scene, scene_names

PLANT = MISMATCHES["default"]
"""Today's plant: the preset the documented figures were measured with."""

FREE_SECONDS = 2.0
CONTACT_SECONDS = 2.0
RANDOM_SECONDS = 3.0

# Free motion (detached, commands +-10 cm / +-0.6 rad off the path). docs/control.md: max
# deviation over 3 s, all fixtures: N2 20.6-23.1 mm, N3 = N4 0.36-0.45 mm; these 2 s runs
# measure N1 47.8, N2 24.8, N3 = N4 0.32-0.38 mm (load 13-15, deterministic).
N34_MAX_MM = 0.6
"""N3/N4: documented 0.45 mm + 0.15 mm margin (other command timing of a 2 s run)."""
N4_MINUS_N3_MM = 0.05
"""N4 = N3 here (the bound c is never reached in free motion in this plant); 0.05 mm slack."""
N2_RANGE_MM = (15.0, 29.0)
"""N2: documented 20.6-23.1 mm, -25 % / +25 % margin (the virtual fixture halves task PD's
deviation; a fixture that does nothing gives N1's ~48 mm, one that clamps gives ~0)."""
# Contact (attached, commands +-5 cm / +-0.3 rad). docs/control.md over 3 s: mean |f| C3
# 11-15.5 N, C4 1.0-1.3 N (ratio ~0.09), no protective stop; these 2 s runs measure ratios
# 0.079-0.105 and C4 means 1.10-1.59 N on the 8 Table I fixtures.
C4_OVER_C3_MAX = 0.15
"""Mean-force ratio C4 / C3: documented ~0.09, + 0.06 margin (shorter runs, per fixture)."""
C4_MEAN_MAX_N = 2.0
"""C4 mean |f|: documented 1.0-1.3 N, measured up to 1.6 N over 2 s; 2.0 N bound."""


@pytest.mark.parametrize("scene", scene_names())
def test_free_motion_deviations_match_the_documented_figures(scene: str) -> None:
    """Detached, arbitrary commands (±10 cm, ±0.6 rad off the path, jumping): N3 and N4 stay
    within a fraction of a mm of the ground-truth path, N2 halves task PD's deviation, N1
    leaves the path; no protective stop."""
    sc = get_scene(scene)
    line = ground_truth_line(sc.fixture)
    steps = int(FREE_SECONDS * 1000)
    dev = {}
    for mode in ("N3", "N4", "N2", "N1"):
        cmd = JumpingCommands(sc.fixture.T_base_handle0, seed=7, dp=0.10, dr=0.6)
        r = run_loop(scene, mode, cmd, steps, line, mismatch=PLANT, attached=False)
        assert np.all(np.isfinite(r.tau))
        assert r.protective_stops == 0, mode
        dev[mode] = float(path_deviation(line, r.p_tcp_true, every=5).max()) * 1e3
    assert dev["N3"] < N34_MAX_MM and dev["N4"] < N34_MAX_MM, dev
    assert abs(dev["N4"] - dev["N3"]) <= N4_MINUS_N3_MM, dev
    assert N2_RANGE_MM[0] <= dev["N2"] <= N2_RANGE_MM[1], dev
    assert dev["N2"] < 0.6 * dev["N1"], dev
    assert dev["N1"] > 5.0, dev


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
def test_c4_contact_force_an_order_below_c3(scene: str) -> None:
    """Attached; the same off-path commands for both (the paper replays C4's commands for
    C3; our commands are operator-side, so replaying them is the same thing). C4's mean
    contact force is about a tenth of C3's; neither hits a protective stop."""
    sc = get_scene(scene)
    line = ground_truth_line(sc.fixture)
    force = {}
    for mode in ("C4", "C3"):
        cmd = JumpingCommands(sc.fixture.T_base_handle0, seed=3, dp=0.05, dr=0.3)
        r = run_loop(scene, mode, cmd, int(CONTACT_SECONDS * 1000), line, mismatch=PLANT,
                     attached=True, log_truth=False)
        assert r.protective_stops == 0, mode
        f = np.linalg.norm(r.wrench[:, :3], axis=1)
        force[mode] = (float(np.mean(f)), float(np.max(f)))
    assert force["C4"][0] < C4_OVER_C3_MAX * force["C3"][0], force
    assert force["C4"][0] < C4_MEAN_MAX_N, force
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
    r = run_loop(sc.name, mode, cmd, steps, line, mismatch=PLANT, attached=attached,
                 controller=make_controller(mode))
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.q))
    assert np.all(np.abs(r.tau) <= indy7.TORQUE_LIMITS + 1e-9)
    assert np.all(np.abs(r.dq) < indy7.VELOCITY_LIMITS)
    assert _workspace_ok(r.p_tcp_true)
