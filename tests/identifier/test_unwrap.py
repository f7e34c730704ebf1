"""Beyond 180 degrees: a valve turned 200 and 720 degrees still fits one line in se(3)."""

from __future__ import annotations

import numpy as np
import pytest

import se3
from services.identifier import ConstraintKind, IdentifierConfig, OnlineIdentifier, identify
from services.identifier.synthetic import BENCH_NOISE, NOISE_FREE, make_truth, synthesize
from services.identifier.unwrap import AnchorTracker, plan_anchors, unwrapped_lambdas


def valve(turn_deg: float, pitch: float = 4.8e-3, kind: str = "helical"):  # type: ignore[no-untyped-def]
    return make_truth(kind, [0, 0, -1.0], 0.077, pitch, np.deg2rad(turn_deg))


@pytest.mark.parametrize("turn_deg", [200.0, 720.0])
def test_noise_free_unwrapped_coordinates_lie_on_one_line(turn_deg: float) -> None:
    truth = valve(turn_deg)
    demo = synthesize(truth, NOISE_FREE, np.random.default_rng(0), n=1500)
    T0 = demo.poses[0]
    plan = plan_anchors(T0, demo.poses, None, np.deg2rad(90), 25, 2.0, 0.2)
    assert len(plan.anchors) >= int(turn_deg // 90) - 1
    lam = unwrapped_lambdas(T0, demo.poses, plan, np.arange(len(demo.poses)))
    l_body = se3.Ad(se3.inverse(T0)) @ truth.twist  # the screw in T0's body frame
    alpha = lam @ l_body / (l_body @ l_body)
    np.testing.assert_allclose(lam, alpha[:, None] * l_body, atol=1e-9)
    assert np.max(np.linalg.norm(lam[:, 3:], axis=1)) == pytest.approx(np.deg2rad(turn_deg))
    # The principal log alone does not: beyond 180 degrees it leaves the line.
    principal = se3.log(se3.inverse(T0)[None] @ demo.poses)
    assert np.max(np.abs(principal - lam)) > 1.0


def test_online_tracker_places_the_same_anchors_as_the_batch_plan() -> None:
    demo = synthesize(valve(720.0), BENCH_NOISE, np.random.default_rng(1), n=1200)
    batch = plan_anchors(demo.poses[0], demo.poses, demo.wrenches, np.deg2rad(90), 25, 2.0, 0.2)
    tracker = AnchorTracker(demo.poses[0], np.deg2rad(90), 25, 2.0, 0.2)
    for i in range(len(demo.poses)):
        tracker.push(demo.poses, demo.wrenches, i)
    online = tracker.plan()
    np.testing.assert_array_equal(online.segment, batch.segment)
    np.testing.assert_allclose(online.anchors, batch.anchors, atol=1e-12)
    assert 7 <= len(batch.anchors) <= 8  # one per ~90 degrees


@pytest.mark.parametrize(
    ("turn_deg", "kind", "pitch"),
    [(200.0, "helical", 4.8e-3), (720.0, "helical", 4.8e-3), (720.0, "revolute", 0.0)],
)
def test_valve_beyond_half_a_turn_is_identified(turn_deg: float, kind: str, pitch: float) -> None:
    truth = valve(turn_deg, pitch, kind)
    n = 600 if turn_deg < 360 else 2000
    demo = synthesize(truth, BENCH_NOISE, np.random.default_rng(2), n=n, duration=n / 100)
    e = identify(demo.poses, demo.wrenches)
    assert e.kind is ConstraintKind(kind), e.evidence.reason
    assert np.rad2deg(np.arccos(e.base.axis @ truth.axis)) < 0.2
    assert e.base.radius is not None and truth.radius is not None
    assert abs(e.base.radius - truth.radius) < 0.5e-3
    assert e.evidence.pitch_fit is not None and abs(e.evidence.pitch_fit - pitch) < 0.1e-3
    assert e.evidence.extent_rotation == pytest.approx(np.deg2rad(turn_deg), rel=0.01)
    # Online, fed sample by sample, with re-fits every 10 degrees.
    ident = OnlineIdentifier(IdentifierConfig())
    for t, T, F in zip(demo.t, demo.poses, demo.wrenches, strict=True):
        ident.push(float(t), T, F)
    assert ident.estimate is not None and ident.estimate.kind is ConstraintKind(kind)
    assert ident.fits >= 0.9 * turn_deg / 10
