"""n joints on the wire: the driver publishes its robot's n joints, and a torque command of
another joint count is refused at the edge and counted, never applied (on either clock)."""

from __future__ import annotations

import numpy as np
from contract_harness import PHYSICAL_FREE, DriverFactory, raw_command, same_torque

from schemas import MAX_JOINTS

KICK_NM = 8.0
"""Added on the last three joints of the refused commands: applied it would spin the wrist."""
WATCH_STEPS = 50
"""Steps watched after the refused commands for one that applied them."""


def test_other_joint_count_refused_counted_never_applied(drivers: DriverFactory) -> None:
    c = drivers(PHYSICAL_FREE).client
    laws = c.laws()
    n = laws.n
    states = c.run_law_ok(laws.hold, 20, recover=laws.hold)
    assert all(len(s.q) == n for s in states), f"the robot has {n} joints: {states[-1]}"
    before = c.fresh_counters()
    sizes = [m for m in (n - 1, n + 1) if 1 <= m <= MAX_JOINTS]
    bad: list[np.ndarray] = []
    c.set_law(laws.hold)  # valid commands keep flowing around the refused ones
    try:
        for size in sizes:
            st = c.latest()
            assert st is not None
            tau = np.resize(laws.hold(st) + laws.on_last_joints(KICK_NM), size)
            c.send_raw(raw_command(seq=c.next_cmd_seq(), answers_state_seq=st.seq,
                                   tau=[float(x) for x in tau]))
            bad.append(tau)
        mark = c.max_seq()
        c.wait(lambda: c.max_seq() >= mark + WATCH_STEPS, f"{WATCH_STEPS} steps after them")
    finally:
        c.stop_answering()
    after = c.fresh_counters()
    for s in c.states_between(states[0].seq, c.max_seq()):
        for tau in bad:
            m = min(n, len(tau))
            assert not same_torque(np.asarray(s.tau_measured)[:m], tau[:m]), (
                f"state {s.seq} applied a command of {len(tau)} joints (the robot has {n})")
    got = after.get("rejected_commands", 0) - before.get("rejected_commands", 0)
    assert got >= len(sizes), (
        f"rejected_commands grew by {got} for {len(sizes)} commands of joint counts {sizes} "
        f"(the robot has {n}); counters {after}")
