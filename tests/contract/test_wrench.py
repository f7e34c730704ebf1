"""Wrench convention: the wrench the environment exerts on the tool, at the F/T sensor
origin, in the sensor frame. The tool (attached to a fixed fixture) pushes on the fixture
with a known force; the environment pushes back, so the reading changes by minus that
force, in sensor axes, with ~no moment about the sensor origin."""

from __future__ import annotations

import numpy as np
import pytest
from contract_harness import PHYSICAL_ATTACHED, DriverClient, DriverFactory, ModelLaws

PUSH_N = 60.0
"""Below the 100 N protective limit with the rest reading and the ramp's overshoot."""
REL_TOL = 0.25
"""|reading change + push| <= REL_TOL * push (the plant's joint friction, payload and inertia
differ from the nominal model the push torque is computed with)."""
MOMENT_LEVER_FRACTION = 0.5
"""The push is a pure force at the sensor origin. Reported about the TCP instead (13 cm
further), the moment would change by push * lever; the suite allows half of that (joint
friction alone shifts it by ~1.5 N m)."""


def _mean_wrench(c: DriverClient, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ws = [c.wait_wrench(s) for s in range(lo, hi + 1)]
    st = c.by_seq[hi]
    return (np.mean([w.force for w in ws], axis=0), np.mean([w.torque for w in ws], axis=0),
            np.asarray(st.q))


def _sensor_to_tcp_m(laws: ModelLaws, q: np.ndarray) -> float:
    T_s = laws.model.fk(q, "ft_sensor")
    T_t = laws.model.fk(q, "tcp")
    return float(np.linalg.norm(T_t[:3, 3] - T_s[:3, 3]))


# directions the fixture resists at the start pose (the free-motion door's handle moves
# along base x, so x is left out: the door would just open)
@pytest.mark.parametrize("direction", [(0.0, 1.0, 0.0), (0.0, 0.0, -1.0)],
                         ids=["base+y", "base-z"])
def test_push_on_fixture_reads_the_reaction(drivers: DriverFactory,
                                            direction: tuple[float, float, float]) -> None:
    c = drivers(PHYSICAL_ATTACHED).client
    laws = c.laws()
    rest = c.run_law_ok(laws.hold, 100, recover=laws.hold)
    f0, n0, _ = _mean_wrench(c, rest[-50].seq, rest[-1].seq)
    d = np.asarray(direction)
    push = c.run_law_ok(laws.push(PUSH_N * d, ramp_steps=100), 300, recover=laws.hold)
    f1, n1, q = _mean_wrench(c, push[-50].seq, push[-1].seq)
    c.run_law(laws.hold, 100)  # release
    assert all(s.status == "ok" for s in push[1:]), [s.status for s in push]
    R, _ = laws.ft_jacobian(q)
    expected = -PUSH_N * (R.T @ d)  # environment on tool, sensor frame
    df, dn = f1 - f0, n1 - n0
    print(f"d {d} f0 {f0} n0 {n0} df {df} expected {expected} dn {dn}")
    assert float(df @ expected) > 0.0, f"wrong sign: change {df} N, expected ~{expected} N"
    assert np.linalg.norm(df - expected) < REL_TOL * PUSH_N, (
        f"reading changed by {df} N, expected ~{expected} N (sensor frame)")
    tol = MOMENT_LEVER_FRACTION * PUSH_N * _sensor_to_tcp_m(laws, q)
    assert np.linalg.norm(dn) < tol, f"moment changed by {dn} N m (> {tol:.2f}): not about " \
        "the sensor origin"
