"""Invalid torque payloads are rejected at the edge and counted; they never move the arm."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import pytest
from contract_harness import (
    LOCKSTEP_FREE,
    DriverClient,
    DriverFactory,
    ModelLaws,
    raw_command,
    same_torque,
)

from schemas import JointState, Wrench, encode

QUIET_S = 0.5
KICK_NM = 8.0
"""Added on the last three joints to the hold torque of every invalid payload that carries
one: applied for even a few steps it would visibly spin the wrist."""

Builder = Callable[[int, int, list[float]], bytes]
"""(command seq, answered state seq, a torque that would move the arm) -> payload."""

INVALID: dict[str, Builder] = {
    "nan": lambda s, p, t: raw_command(seq=s, answers_state_seq=p, tau=[math.nan, *t[1:]]),
    "inf": lambda s, p, t: raw_command(seq=s, answers_state_seq=p, tau=[*t[:-1], math.inf]),
    "too_short": lambda s, p, t: raw_command(seq=s, answers_state_seq=p, tau=t[:-1]),
    "too_long": lambda s, p, t: raw_command(seq=s, answers_state_seq=p, tau=[*t, 1.0]),
    "string_numbers": lambda s, p, t: raw_command(
        seq=s, answers_state_seq=p, tau=[str(x) for x in t]),
    "unknown_schema_version": lambda s, p, t: raw_command(
        seq=s, answers_state_seq=p, tau=t, schema_version=2),
    "wrong_type_field": lambda s, p, t: raw_command(
        seq=s, answers_state_seq=p, tau=t, type="joint_state"),
    "wrench_on_torque_key": lambda s, p, t: encode(
        Wrench(seq=s, stamp=0.0, force=tuple(t[:3]), torque=tuple(t[3:]), state_seq=p)),
    "joint_state_on_torque_key": lambda s, p, t: encode(JointState(
        seq=s, stamp=0.0, q=tuple(t), dq=tuple(t), tau_measured=tuple(t), status="ok",
        sim_step=p)),
    "missing_answers_state_seq": lambda s, p, t: raw_command(
        seq=s, tau=t, answers_state_seq=None).replace(b', "answers_state_seq": null', b""),
    "unexpected_field": lambda s, p, t: raw_command(
        seq=s, answers_state_seq=p, tau=t, gain=2.0),
    "garbage_bytes": lambda s, p, t: b"\x00\xff\xfegarbage{[",
    "truncated_json": lambda s, p, t: raw_command(seq=s, answers_state_seq=p, tau=t)[:-7],
    "oversized_frame": lambda s, p, t: raw_command(
        seq=s, answers_state_seq=p, tau=t, padding="x" * 100_000),
}


def _pending(c: DriverClient) -> JointState:
    answered = c.stop_answering()
    return c.wait_seq(answered + 1)


def _send_invalid(c: DriverClient, laws: ModelLaws, name: str) -> tuple[JointState, np.ndarray]:
    st = _pending(c)
    bad = laws.hold(st) + laws.on_last_joints(KICK_NM)
    c.send_raw(INVALID[name](c.next_cmd_seq(), st.seq, [float(x) for x in bad]))
    return st, bad


def _assert_no_motion(c: DriverClient, st: JointState, bad: np.ndarray, what: str) -> None:
    """Nothing after state `st` applied `bad` or moved the arm (a driver may run the step
    in safe hold, as the contract allows, or keep waiting for a valid answer)."""
    for s in c.states_between(st.seq + 1, c.max_seq()):
        assert not same_torque(s.tau_measured, bad), f"{what}: applied at state {s.seq}"
        assert s.status != "ok" or s.seq == st.seq, f"{what}: state {s.seq} reports ok"
        dq = np.max(np.abs(np.asarray(s.q) - np.asarray(st.q)))
        assert dq < 2e-3, f"{what}: the arm moved {dq} rad by state {s.seq}"


def _resume(c: DriverClient, laws: ModelLaws) -> None:
    """A valid answer to the newest state is applied (the driver did not wedge)."""
    st = c.latest()
    assert st is not None
    cmd = c.send(laws.hold(st), st.seq)
    nxt = c.wait_seq(st.seq + 1)
    assert same_torque(nxt.tau_measured, cmd.tau), "valid command after an invalid one"


@pytest.mark.parametrize("name", sorted(INVALID))
def test_invalid_payload_never_moves_the_arm(drivers: DriverFactory, name: str) -> None:
    c = drivers(LOCKSTEP_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 3)
    st, bad = _send_invalid(c, laws, name)
    time.sleep(QUIET_S)
    _assert_no_motion(c, st, bad, name)
    _resume(c, laws)
    c.run_law(laws.hold, 2)


def test_invalid_payloads_counted_as_rejected_commands(drivers: DriverFactory) -> None:
    """Every rejected torque payload adds one to the contract counter `rejected_commands`."""
    c = drivers(LOCKSTEP_FREE).client
    laws = c.laws()
    c.run_law(laws.hold, 3)
    before = c.fresh_counters()
    for name in INVALID:
        st, bad = _send_invalid(c, laws, name)
        time.sleep(0.05)
        _resume(c, laws)
    after = c.fresh_counters()
    bus_rej = {k: after[k] - before.get(k, 0) for k in after if k.startswith("bus.rejected")}
    assert "rejected_commands" in after, (
        f"NodeStats has no 'rejected_commands' counter (contract, safety item 5); the driver "
        f"publishes {sorted(after)}; of these bus.rejected.* grew by {bus_rej}")
    got = after["rejected_commands"] - before.get("rejected_commands", 0)
    assert got >= len(INVALID), f"rejected_commands grew by {got}, sent {len(INVALID)} invalid"
