"""End-to-end demo over real Zenoh processes: `python -m screwrail.demo --quick`.

Three `screwrail up` stacks (router + simulator + controller + reshaper + operator bridge,
+ identifier in the first) in paced lock-step, the demo's orchestrator as Zenoh client and
operator-protocol client. Passes when the identified screw is a revolute joint within the
documented accuracy of the fixture (recomputed here from the estimate and the scene, not
from the demo's own verdict), C4 has no protective stop, and summary.json and the Rerun
recording are written (read back with Rerun's chunk reader, as tests/telemetry does).
Takes 2-5 min on the shared machines.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.chunk as rrc

from experiments.scenes import ground_truth
from screwrail.runtime.compose import REPO_ROOT
from screwrail.runtime.scenarios import get_scenario
from services.simulator.mismatch import DEFAULT
from services.telemetry import paths

# the demo subprocess may take up to 1500 s on a loaded machine (its own timeout below);
# pytest's default 300 s per test would cut the module's fixture short
pytestmark = [pytest.mark.timeout(1600), pytest.mark.slow]

# docs/demo.md, `--quick` with the grasp correction: revolute, axis error 0.004 deg, axis
# location 0.01 mm, radius 0.3000 m. Lock-step makes the run repeatable on one machine; the
# margins cover other CPUs / BLAS builds (the fit's last bits) and stay far inside the
# demo's own 1 deg / 5 mm tolerance, so a regression to the uncorrected grasp (helical,
# 0.2-0.5 deg) fails here.
AXIS_MAX_DEG = 0.02
"""Documented 0.004 deg + 0.016 deg margin."""
LOCATION_MAX_M = 0.1e-3
"""Documented 0.01 mm + 0.09 mm margin."""
RADIUS_MAX_M = 0.1e-3
"""Documented 0.3000 m (error < 0.05 mm) + margin: 0.1 mm."""


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "screwrail.demo", "--out", str(out), "--quick"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=1500,
    )
    assert proc.returncode == 0, f"demo failed:\n{proc.stderr[-6000:]}"
    summary = json.loads((out / "summary.json").read_text())
    return out, summary, proc.stdout


def test_identified_screw_matches_the_fixture(demo: tuple[Path, dict[str, Any], str]) -> None:
    _, summary, _ = demo
    est = summary["estimate"]
    truth = ground_truth(get_scenario("demo_identify").get_scene(), DEFAULT)
    assert truth.kind.value == "revolute"
    assert est["kind"] == "revolute", est  # a door, typed from the data
    a = np.asarray(est["axis"], dtype=float)
    angle = math.degrees(math.acos(float(np.clip(a @ truth.axis / np.linalg.norm(a), -1, 1))))
    assert angle < AXIS_MAX_DEG, f"axis off by {angle:.4f} deg"
    assert truth.point is not None and truth.radius is not None
    d = np.asarray(est["point"], dtype=float) - truth.point
    off = float(np.linalg.norm(d - (d @ truth.axis) * truth.axis))
    assert off < LOCATION_MAX_M, f"axis {off * 1e3:.3f} mm from the hinge"
    assert abs(est["radius"] - truth.radius) < RADIUS_MAX_M, est["radius"]
    assert est["pitch"] == 0.0  # revolute: the type rule sets it
    assert summary["screw"]["within_tolerance"] and summary["screw"]["kind_correct"]


def test_c4_has_no_protective_stop(demo: tuple[Path, dict[str, Any], str]) -> None:
    _, summary, stdout = demo
    c4, c3 = summary["phases"]["C4"], summary["phases"]["C3"]
    assert c4["protective_stops"] == 0
    assert c4["simulator_counters"].get("sim.protective_stops", 0) == 0
    # both replay phases ran the same stream to the same simulated end
    assert summary["comparison"]["replayed_frames"] > 100
    assert c3["simulated_s"] >= c4["simulated_s"] - 0.05
    for name in ("identify", "C4", "C3"):
        p = summary["phases"][name]
        assert p["steps"] > 1000 and p["services_given_up"] == []
        assert math.isfinite(p["force_peak_N"])
    assert "C4 vs C3: peak contact force" in stdout
    assert "open the recording:" in stdout and "demo.rrd" in stdout  # where, and how to view


def test_recording_has_every_phase(demo: tuple[Path, dict[str, Any], str]) -> None:
    out, summary, _ = demo
    rrd = Path(summary["files"]["recording"])
    assert rrd == out / "demo.rrd" and rrd.stat().st_size > 0
    reader = rrc.RrdReader(rrd)
    assert len(reader.recordings()) == 1
    chunks = reader.stream().to_chunks()
    entities = {c.entity_path for c in chunks}
    for entity in (paths.WRENCH_FORCE, paths.CONSTRAINT_PATH, paths.TCP_ACTUAL, "demo/phase"):
        assert f"/{entity}" in entities, f"{entity} missing; have {sorted(entities)[:40]}"
    phases = [v for c in chunks if c.entity_path == "/demo/phase"
              for v in c.to_record_batch().column("TextLog:text").to_pylist()]
    names = [str(p[0] if isinstance(p, list) else p).split(":")[0] for p in phases]
    assert names == ["identify", "C4", "C3"]
    # demo_time orders the phases: the force samples span all three stacks
    forces = [c.to_record_batch() for c in chunks
              if c.entity_path == f"/{paths.WRENCH_FORCE}" and not c.is_static]
    t = np.concatenate([np.asarray(b.column("demo_time").cast("int64").to_pylist()) * 1e-9
                        for b in forces if "demo_time" in b.schema.names])
    total = sum(summary["phases"][n]["simulated_s"] for n in ("identify", "C4", "C3"))
    assert t.max() - t.min() > 0.9 * total
    assert (out / "careless_stream.jsonl").stat().st_size > 0
