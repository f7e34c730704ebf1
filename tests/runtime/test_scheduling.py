"""`screwrail up --rt-priority N`: the motion path at SCHED_FIFO, every thread of it.

The variable reaches exactly the router, simulator and controller (docker-compose.yml), and a
real `screwrail run router` started with it has all its threads — Zenoh's included, started
after the policy was set — at SCHED_FIFO (read back from the kernel)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from typing import Any

import pytest

from screwrail.runtime.launcher import add_arguments, build
from screwrail.runtime.scheduling import (
    MOTION_PATH,
    RT_PRIORITY_VARIABLE,
    apply_requested_scheduling,
    requested_priority,
)


@pytest.mark.parametrize(("text", "want"), [("", 0), (" ", 0), ("0", 0), ("50", 50), ("99", 99)])
def test_requested_priority(text: str, want: int) -> None:
    assert requested_priority({RT_PRIORITY_VARIABLE: text}) == want
    assert requested_priority({}) == 0


@pytest.mark.parametrize("text", ["x", "1.5", "-1", "100"])
def test_bad_priority_is_refused_and_scheduling_stays_normal(text: str) -> None:
    with pytest.raises(ValueError, match=RT_PRIORITY_VARIABLE):
        requested_priority({RT_PRIORITY_VARIABLE: text})
    assert apply_requested_scheduling({RT_PRIORITY_VARIABLE: text}) == "normal"


def test_up_rt_priority_reaches_exactly_the_motion_path() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    procs, _ = build(parser.parse_args(["--rt-priority", "50"]))
    raised = {p.name for p in procs if p.env.get(RT_PRIORITY_VARIABLE)}
    assert raised == set(MOTION_PATH)
    assert all(p.env[RT_PRIORITY_VARIABLE] == "50" for p in procs if p.name in raised)
    plain, _ = build(parser.parse_args([]))
    assert not any(p.env.get(RT_PRIORITY_VARIABLE) for p in plain)


def _fifo_permitted() -> bool:
    probe = ("import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))")
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def _policies(pid: int) -> dict[int, int]:
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            out[int(tid)] = os.sched_getscheduler(int(tid))
        except ProcessLookupError:
            continue
    return out


@pytest.mark.skipif(not _fifo_permitted(), reason="SCHED_FIFO not permitted here")
def test_a_service_started_with_the_variable_runs_every_thread_at_fifo(
    procs: Any, port: int
) -> None:
    proc = procs.spawn(["run", "router", "--listen", f"tcp/127.0.0.1:{port}"], "router",
                       **{RT_PRIORITY_VARIABLE: "1"})
    procs.wait_port(port, proc)
    policies = _policies(proc.pid)
    assert len(policies) > 1, "the router should run Zenoh's threads"
    assert set(policies.values()) == {os.SCHED_FIFO}, policies
