"""The sensitivity grid as declared, its statistics, and the NRIC bandwidth parameter."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import EmulatedSource, RunSpec, run, same_result
from experiments.run_metrics import OSCILLATION_THRESHOLD_N, oscillation
from experiments.scenes import task_for_scene
from experiments.sensitivity import (
    HEADLINE,
    OMEGAS,
    STIFFNESSES,
    CellResult,
    answers,
    default_cells,
    full_cells,
    heatmaps,
    markdown,
    select_cells,
    tasks,
    verdicts,
)
from experiments.settings import nric_gains
from services.controller.configs import NRIC_GAINS
from services.operator_bridge.emulated_operator import CARELESS


def test_default_grid_is_the_declared_one() -> None:
    cells = default_cells()
    at_headline = [c for c in cells if (c.ft, c.friction, c.elastic)
                   == (HEADLINE.ft, HEADLINE.friction, HEADLINE.elastic)]
    plane = {(c.omega, c.k) for c in at_headline}
    assert plane == {(w, k) for w in OMEGAS for k in STIFFNESSES}
    assert len(cells) == 12 and cells.count(HEADLINE) == 1 and not HEADLINE.elastic
    assert HEADLINE.seeds == (0, 1, 2) and all(c.seeds == (0,) for c in cells if c != HEADLINE)
    one_at_a_time = [c for c in cells if c not in at_headline]
    assert {(c.ft, c.friction, c.elastic) for c in one_at_a_time} == {
        ("mild", 3.0, False), ("rft80", 1.0, False), ("rft80", 3.0, True)}
    assert all((c.omega, c.k) == (HEADLINE.omega, HEADLINE.k) for c in one_at_a_time)
    elastic = next(c for c in one_at_a_time if c.elastic)
    assert elastic.name == HEADLINE.name + "_elastic"
    assert elastic.mismatch().joint_elasticity is not None
    assert HEADLINE.mismatch().joint_elasticity is None
    full = full_cells()
    assert len({c.name for c in full}) == 72 and HEADLINE in full
    assert HEADLINE.rotational_stiffness == pytest.approx(1e3)
    assert select_cells(False, ["headline"]) == [HEADLINE]
    with pytest.raises(ValueError, match="unknown grid cells"):
        select_cells(False, ["w1_k1_x_f1"])


@pytest.mark.slow
def test_every_cell_runs_every_declared_run() -> None:
    graph = tasks([default_cells()[0], HEADLINE])
    labels = [t.label for t in graph]
    assert len(labels) == len(set(labels)) == 2 * 18 + 2 * 3
    records = {t.label for t in graph if not t.after}
    assert all(set(t.after) <= records for t in graph)
    head = [lab for lab in labels if lab.startswith(HEADLINE.name + "/")]
    assert {lab.split("/")[-1] for lab in head} >= {
        "interaction_prismatic_C1", "interaction_revolute_r30_C3",
        "interaction_helical_r7p7_h3_C4", "interaction_revolute_r30_N3", "free_N1", "free_N3",
        "free_N4"}


def test_oscillation_statistic_passes_vibration_not_motion() -> None:
    t = np.arange(8000) * 1e-3
    w = np.zeros((len(t), 6))
    w[:, 0] = 20.0 + 8.0 * np.sin(2 * np.pi * 0.5 * t)  # operator-rate force
    slow = oscillation(w)
    assert slow < 0.1 * OSCILLATION_THRESHOLD_N
    w[:, 0] += 4.0 * np.sin(2 * np.pi * 20.0 * t)  # a 20 Hz vibration, RMS 2.83 N
    assert oscillation(w) == pytest.approx(4.0 / np.sqrt(2), rel=0.03)


def test_nric_bandwidth_is_a_parameter_of_the_run() -> None:
    g = nric_gains(50.0)
    for f in ("K_gamma", "K_p", "K_i"):
        assert np.array_equal(getattr(g, f), getattr(NRIC_GAINS, f))
    task = task_for_scene("door_free", duration=0.3, travel=0.05)
    base = RunSpec("door_free", "N4", EmulatedSource(task, replace(CARELESS, lead_in=0.05), 1),
                   duration=0.4, tail=0.05)
    a = run(base)
    assert same_result(a, run(replace(base, nric_bandwidth=50.0)))
    b = run(replace(base, nric_bandwidth=200.0))
    assert not same_result(a, b)
    assert np.isfinite(a.max_tau_a_over_c) and a.max_tau_a_over_c >= 0.0
    with pytest.raises(ValueError, match="nric_bandwidth"):
        replace(base, nric_bandwidth=0.0)


def _m(peak: float, stops: int = 0, bound: int = 0, osc: float = 0.1) -> dict[str, float | int]:
    return {"force_peak_N": peak, "force_rms_N": peak / 2, "protective_stops": stops,
            "bound_active_steps": bound, "max_tau_a_over_c": 1.0, "oscillation": osc}


def test_verdicts_follow_the_declared_rules() -> None:
    runs = {"door/C1": _m(120.0, stops=3, osc=5.0), "door/C2": _m(100.0),
            "door/C3": _m(60.0, bound=10), "door/C4": _m(15.0)}
    dev = {"N3": [1.0, 1.2, 1.1], "N4": [2.0, 2.1, 2.2]}
    v = verdicts(runs, ("door",), dev)
    assert v["door: C1 oscillates / stops"].startswith("yes (5.00 N) / yes")
    assert v["door: C3 differs from C1"].startswith("yes")
    assert v["door: C4 peak <= C3/3 with 0 stops"].startswith("yes")
    assert v["door: N4 vs N3 (RMS deviation)"].startswith("N4 deviates more")
    close = verdicts(runs, ("door",), {"N3": [1.0, 1.5, 1.2], "N4": [1.1, 1.4, 1.3]})
    assert close["door: N4 vs N3 (RMS deviation)"].startswith("no difference resolved")
    assert "door: N3 attached oscillates / stops" not in v
    runs["door/N3"] = _m(130.0, stops=2, osc=6.0)
    assert verdicts(runs, ("door",), dev)["door: N3 attached oscillates / stops"].startswith(
        "yes (6.00 N) / yes (2); peak 130.0 N vs C4's 15.0 N")
    runs["door/C4"] = _m(25.0)
    assert verdicts(runs, ("door",), dev)["door: C4 peak <= C3/3 with 0 stops"].startswith("no")


def test_report_answers_each_question_plainly_from_the_declared_rules() -> None:
    """report.md's overall answer per question follows the per-fixture answers: every
    fixture for C1/C3/C4 and N4 vs N3; some fixture for N3 attached being unusable."""
    from experiments.report import questions_markdown

    runs = {"door/C1": _m(120.0, stops=3, osc=5.0), "door/C2": _m(100.0),
            "door/C3": _m(60.0, bound=10), "door/C4": _m(15.0), "door/N3": _m(14.0),
            "prismatic/C1": _m(20.0, osc=0.5), "prismatic/C2": _m(20.0),
            "prismatic/C3": _m(20.0), "prismatic/C4": _m(2.0), "prismatic/N3": _m(150.0, 2)}
    got = answers(runs, ("door", "prismatic"), {"N3": [1.0], "N4": [1.1]})
    by = {a.key: a.yes for a in got}
    assert by["door: C1 oscillates / stops"] and not by["prismatic: C1 oscillates / stops"]
    assert not by["prismatic: C3 differs from C1"]
    assert by["door: N3 attached oscillates / stops"] is False
    assert by["prismatic: N3 attached oscillates / stops"] is True
    assert by["door: N4 vs N3 (RMS deviation)"] is None  # one seed: not resolved
    text = "\n".join(questions_markdown(got))
    assert ("Does C1 oscillate and stop on each fixture? **on 1 of 2** (door). Paper: C1 "
            "oscillates severely and hits protective stops on all three constraints: "
            "**does not reproduce**.") in text
    assert ("Can N3 (C4 without the bound) be used for interaction? **no**: N3 attached "
            "stops or oscillates on drawer.") in text
    assert "Is C4's peak force at most 1/3 of C3's, with 0 protective stops? **yes**" in text
    assert "free motion (a mean difference larger than the spread over the three seeds)? " \
           "**not resolved**" in text
    runs["prismatic/N3"] = _m(2.0)
    text = "\n".join(questions_markdown(answers(runs, ("door", "prismatic"), {}),
                                         only=("N3 attached oscillates / stops",)))
    assert text.startswith("- Can N3 (C4 without the bound) be used for interaction? **yes** "
                           "here: N3 attached neither stops nor oscillates on any fixture. "
                           "Paper: N3 cannot be used for interaction: **does not reproduce**.")
    assert "Does C1" not in text


@pytest.mark.slow
def test_report_and_heat_maps_name_every_cell(tmp_path: Path) -> None:
    runs = {"door/C1": _m(120.0), "door/C3": _m(60.0), "door/C4": _m(15.0),
            "door/C2": _m(90.0)}
    results = [CellResult(c, "plant", dict(runs), {"q": "a"}) for c in default_cells()[:3]]
    text = markdown(results, 12.0, 45)
    assert all(f"## {r.cell.name}" in text for r in results)
    files = heatmaps(results, tmp_path)
    assert {f.name for f in files} >= {"sensitivity_force_peak_N.png",
                                      "sensitivity_oscillation.png"}
    assert all(f.stat().st_size > 1000 for f in files)
