"""NodeStats: the driver publishes the contract's counters on stats/{service}, and they count
what happened (safety item 5: every trip is published and counted, never hidden)."""

from __future__ import annotations

import time

from contract_harness import (
    CONTRACT_COUNTERS,
    LOCKSTEP_FREE,
    PHYSICAL_FREE,
    DriverFactory,
)


def test_node_stats_carry_the_contract_counters(drivers: DriverFactory) -> None:
    c = drivers(PHYSICAL_FREE).client
    c.run_law(c.laws().hold, 20)
    counters = c.fresh_counters()
    missing = [k for k in CONTRACT_COUNTERS if k not in counters]
    assert not missing, (
        f"NodeStats on stats/{c.service} lacks the contract counters {missing}; it has "
        f"{sorted(counters)}")


def test_steps_counter_counts_steps(drivers: DriverFactory) -> None:
    c = drivers(PHYSICAL_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 5)
    before = c.fresh_counters()
    c.run_law(laws.hold, 100)
    after = c.fresh_counters()
    assert after.get("steps", 0) - before.get("steps", 0) >= 100, (before, after)


def test_late_command_counted(drivers: DriverFactory) -> None:
    """A command answering an older state is counted as late (contract: Freshness)."""
    c = drivers(LOCKSTEP_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 5)
    p = c.stop_answering() + 1
    st = c.wait_seq(p)
    before = c.fresh_counters()
    c.send(laws.hold(st) + laws.on_last_joints(3.0), p - 1)
    time.sleep(0.2)
    c.send(laws.hold(st), p)
    c.wait_seq(p + 1)
    after = c.fresh_counters()
    assert "late_commands" in after, (
        f"no 'late_commands' counter; the driver publishes {sorted(after)}")
    assert after["late_commands"] - before.get("late_commands", 0) >= 1, (before, after)


def test_torque_clipping_counted(drivers: DriverFactory) -> None:
    """A command beyond the torque limits is clipped (tau_measured at the limit) and counted."""
    c = drivers(LOCKSTEP_FREE).client
    laws = c.laws()
    limit = float(laws.torque_limits[-1])
    c.run_law(laws.hold, 5)
    p = c.stop_answering() + 1
    st = c.wait_seq(p)
    before = c.fresh_counters()
    tau = laws.hold(st)
    tau[-1] = 1.5 * limit  # one step only: the wrist roll barely turns
    c.send(tau, p)
    nxt = c.wait(lambda: c.by_seq.get(p + 1), (
        f"state {p + 1}: a command with tau[-1] = {tau[-1]} N m (limit {limit}) was not "
        "applied clipped (contract: the driver clips each joint to its limit and counts "
        "it); rejected instead?"), timeout=10.0)
    c.run_law(laws.hold, 100)
    after = c.fresh_counters()
    assert abs(nxt.tau_measured[-1] - limit) < 1e-9, nxt.tau_measured
    assert "torque_clipped_steps" in after, (
        f"no 'torque_clipped_steps' counter; the driver publishes {sorted(after)}")
    assert after["torque_clipped_steps"] - before.get("torque_clipped_steps", 0) >= 1
