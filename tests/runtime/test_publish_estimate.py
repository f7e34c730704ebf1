"""`screwrail run identifier --publish-estimate FILE`: a stored estimate (the wire message,
the demo's summary.json, or `screwrail identify --json`) published at start-up, over a real
router, to a real reshaper and controller, before the identifier reports itself up."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from schemas import ConstraintEstimate, Message, NodeStats, encode
from screwrail.bus import ZenohBus
from services.identifier.cli import estimate_to_json
from services.identifier.identify import identify
from services.identifier.node import load_estimate
from services.identifier.stage import estimate_msg
from services.identifier.synthetic import BENCH_NOISE, make_truth, synthesize

ROBOT = "indy7"


@pytest.fixture(scope="module")
def core_estimate() -> Any:
    truth = make_truth("revolute", (0.0, 0.0, 1.0), radius=0.3, travel=np.deg2rad(40.0))
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(7))
    return identify(demo.poses, demo.wrenches)


def test_every_stored_format_loads_to_the_same_line(tmp_path: Path, core_estimate: Any) -> None:
    wire = estimate_msg(core_estimate, 4, 2.5)
    (tmp_path / "wire.json").write_bytes(encode(wire))
    (tmp_path / "summary.json").write_text(
        json.dumps({"screw": {}, "estimate": wire.model_dump(mode="json")}))
    (tmp_path / "identify.json").write_text(json.dumps(estimate_to_json(core_estimate)))
    loaded = {name: load_estimate(tmp_path / f"{name}.json")
              for name in ("wire", "summary", "identify")}
    assert loaded["wire"] == wire and loaded["summary"] == wire
    ident = loaded["identify"]  # full precision, not the node's 1e-12 rounding
    assert ident.kind == wire.kind == "revolute"
    np.testing.assert_allclose(ident.line, wire.line, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ident.t0.position, wire.t0.position, rtol=0, atol=1e-11)


def test_a_broken_file_is_refused_with_its_name(tmp_path: Path, core_estimate: Any) -> None:
    bad = json.loads(encode(estimate_msg(core_estimate, 0, 0.0)))
    bad["line"] = [2.0 * v for v in bad["line"]]  # not unit in the rho metric
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="bad.json"):
        load_estimate(path)
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ValueError, match="junk.json"):
        load_estimate(tmp_path / "junk.json")


class Seen:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.estimates: list[ConstraintEstimate] = []
        self.stats: dict[str, list[dict[str, int]]] = {}

    def __call__(self, key: str, msg: Message) -> None:
        with self.lock:
            if isinstance(msg, ConstraintEstimate):
                self.estimates.append(msg)
            elif isinstance(msg, NodeStats):
                self.stats.setdefault(msg.service, []).append(dict(msg.counters))

    def wait(self, cond: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if cond():
                    return True
            time.sleep(0.05)
        return False


def test_identifier_publishes_the_stored_estimate_over_zenoh(
    router: str, procs: Any, tmp_path: Path, core_estimate: Any
) -> None:
    path = tmp_path / "identify.json"
    path.write_text(json.dumps(estimate_to_json(core_estimate)))
    want = load_estimate(path)
    seen = Seen()
    common = ["--connect", router]
    with ZenohBus.connect(router) as bus:
        bus.subscribe(f"screwrail/{ROBOT}/identifier/constraint", seen)
        bus.subscribe(f"screwrail/{ROBOT}/stats/*", seen)
        ident = procs.spawn(["run", "identifier", *common, "--publish-estimate", str(path)],
                            "identifier")
        procs.spawn(["run", "reshaper", *common], "reshaper")
        procs.spawn(["run", "controller", *common], "controller")
        ok = seen.wait(lambda: "identifier" in seen.stats, 120)
        assert ok, procs.log("identifier")
        assert ident.poll() is None, procs.log("identifier")
        with seen.lock:
            first_up = seen.stats["identifier"][0]
            estimates = list(seen.estimates)
        # the identifier reported itself up only after both consumers had counted it
        assert first_up.get("preset_published", 0) >= 1, first_up
        assert seen.wait(lambda: all(
            s[-1].get("constraints", 0) >= 1 for n, s in seen.stats.items()
            if n in ("reshaper", "controller")) and len(seen.stats.keys() & {
                "reshaper", "controller"}) == 2, 30), seen.stats
    assert estimates, "no estimate on identifier/constraint"
    got = estimates[0]
    assert got.stamp == 0.0 and got.kind == want.kind
    assert got.line == want.line and got.t0 == want.t0 and got.lambda_bar == want.lambda_bar
