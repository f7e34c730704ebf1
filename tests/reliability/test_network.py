"""The network misbehaves: latency, loss and latency spikes between the controller and the
simulator (a relay process in between), a command answering a state from the future, and a
router restart while running. Real time: the watchdog (own steps, freshness by sequence
number) trips and recovery needs fresh commands and a re-enable. Asserts on events,
statuses and counters, never on wall-clock time. The relay test has its own stack; the
other two share one (module fixture `held_rt`, the router restart last)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from reliability_harness import (
    REPO,
    ROBOT,
    WATCHDOG_STEPS,
    Enabler,
    Observer,
    Processes,
    Stack,
    client_bus,
    free_port,
    observe,
    wait_port,
)

import schemas as s

START_TIMEOUT = 150.0
RELAY = str(REPO / "tests" / "reliability" / "relay.py")
CTL_ROBOT = "ctlr"
RELAY_WATCHDOG = 5 * WATCHDOG_STEPS
"""The simulator's limit in this test (100 steps; default 20). A property of the test rig,
not of the stack: the relay puts two more router traversals and a Python process (one
callback per message and direction, forwarded from Zenoh's callback itself since this
session) into each state -> command round trip, and phase (1) drops every other command;
on this shared 2-core machine (load 27-29 at 13:49 UTC) the default 20-step limit then
tripped again right after every re-enable: 300 consecutive ok steps never came within 60
s. The rules under test (freshness = answers one of the last N states; trip after N steps
without a fresh command) are the same for any N; the stack's own loop meets the default
(test_chain.py, test_faults.py, test_netns.py run with it)."""


class Relay:
    def __init__(self, procs: Processes, endpoint: str, tmp: Path, sim_robot: str) -> None:
        self.control = tmp / "relay_control.json"
        self.stats_path = tmp / "relay_stats.json"
        self.set()
        procs.spawn("relay", ["--connect", endpoint, "--sim-robot", sim_robot,
                              "--ctl-robot", CTL_ROBOT, "--control", str(self.control),
                              "--stats", str(self.stats_path)], script=RELAY)

    def set(self, **params: object) -> None:
        tmp = self.control.with_suffix(".tmp")
        tmp.write_text(json.dumps(params))
        tmp.replace(self.control)

    def stats(self) -> dict[str, int]:
        try:
            data = json.loads(self.stats_path.read_text())
        except (OSError, ValueError):
            return {}
        return {k: v for k, v in data.items() if isinstance(v, int)}

    def wait_applied(self, params: dict[str, object], timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                if json.loads(self.stats_path.read_text()).get("params") == params:
                    return
            except (OSError, ValueError):
                pass
            time.sleep(0.05)
        raise AssertionError(f"relay did not apply {params}")


def test_delay_loss_and_spikes_between_controller_and_simulator(
    procs: Processes, zport: int, tmp_path: Path
) -> None:
    """Real time, arm holding, watchdog limit RELAY_WATCHDOG steps (why: its docstring).
    (1) 50 % of the commands lost: still runs ok (re-enabled if a stall trips it).
    (2) 3x the limit of one-way command latency: every command answers a state older than
    the freshness window -> never fresh (stale_commands counted), watchdog trip, re-enables
    refused while it lasts. (3) latency removed -> re-enable recovers. (4) a latency spike
    (everything held, then released in a burst): trip; the burst's stale commands do not
    re-enable; a re-enable recovers."""
    ep = f"tcp/127.0.0.1:{zport}"
    sim = Stack(ep, clock="realtime", scenario="hold",
                sim_extra=("--watchdog-steps", str(RELAY_WATCHDOG)))
    ctl = Stack(ep, clock="realtime", robot=CTL_ROBOT)
    obs = Observer()
    sim.start(procs, services=())
    relay = Relay(procs, ep, tmp_path, sim.robot)
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        procs.spawn("simulator", sim.args("simulator"))
        procs.spawn("controller", ctl.args("controller"))
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        assert relay.stats()["up_forwarded"] > 0

        # (1) loss
        relay.set(up_drop=0.5)
        relay.wait_applied({"up_drop": 0.5})
        deadline = time.monotonic() + 60
        while relay.stats().get("up_dropped", 0) < 300 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert relay.stats()["up_dropped"] >= 300
        en.until_ok(obs, 60, run=300, on_fail=procs.logs)  # still running under the loss

        # (2) latency beyond the freshness window
        trips = spurious = obs.n_events("watchdog_trip")
        stale0 = obs.counter("simulator", "stale_commands")
        relay.set(up_delay_ms=3 * RELAY_WATCHDOG)
        relay.wait_applied({"up_delay_ms": 3 * RELAY_WATCHDOG})
        obs.wait(lambda: obs.n_events("watchdog_trip") > trips, 60, "trip under latency")
        obs.wait(lambda: obs.counter("simulator", "stale_commands") > stale0 + 100, 30,
                 "stale commands counted")
        refused0 = obs.counter("simulator", "re_enable_refused")
        held_from = obs.step()
        for _ in range(5):
            en.once()
            obs.wait_steps(200, 60)
        rows = obs.states_since(held_from)
        assert all(r.status == "safe_hold" for r in rows), {r.status for r in rows}
        obs.wait(lambda: obs.counter("simulator", "re_enable_refused") > refused0, 30,
                 "refused re-enables counted")

        # (3) latency gone: fresh commands, re-enable works
        relay.set()
        relay.wait_applied({})
        en.until_ok(obs, 60, on_fail=procs.logs)

        # (4) a latency spike: hold everything, release the burst
        trips = obs.n_events("watchdog_trip")
        relay.set(hold=True)
        relay.wait_applied({"hold": True})
        obs.wait(lambda: obs.n_events("watchdog_trip") > trips, 60, "trip in the spike")
        obs.wait_steps(300, 60)
        relay.set()
        relay.wait_applied({})
        obs.wait_steps(100, 60)
        assert obs.last is not None and obs.last.status == "safe_hold"  # burst never re-enables
        en.until_ok(obs, 60, on_fail=procs.logs)
        assert obs.non_finite == 0
        assert obs.n_events("protective_stop") == 0
        print("relay", relay.stats(), "trips", obs.n_events("watchdog_trip"),
              "spurious trips before the latency phase", spurious,
              "stale", obs.counter("simulator", "stale_commands"))


@dataclass
class HeldRealtime:
    procs: Processes
    stack: Stack
    obs: Observer
    en: Enabler
    endpoint: str


HELD_SERVICES = ("simulator", "controller", "reshaper", "identifier", "operator_bridge")


@pytest.fixture(scope="module")
def held_rt(module_procs: Processes) -> Iterator[HeldRealtime]:
    """Real time, the whole stack but the operator, arm holding (one stack for the tests
    below; the router restart goes last)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    stack = Stack(ep, clock="realtime", scenario="hold")
    obs = Observer()
    stack.start(module_procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(module_procs, HELD_SERVICES, router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", module_procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=module_procs.logs)
        yield HeldRealtime(module_procs, stack, obs, en, ep)


def test_one_command_answering_a_future_state_does_not_lock_out_the_controller(
    held_rt: HeldRealtime
) -> None:
    """Real time, arm holding: one TorqueCommand (zero torque, seq 2^62) answering a state a
    million steps ahead. The simulator has not published that state, so it must not count as
    fresh (`commands_future`), and the real controller's next answers must still be
    accepted: the arm keeps running ok, or at worst a re-enable brings it back."""
    obs, en, procs = held_rt.obs, held_rt.en, held_rt.procs
    en.until_ok(obs, 60)
    with client_bus(held_rt.endpoint) as attacker:
        k = obs.step()
        attacker.publish(s.key_for(s.TorqueCommand, ROBOT), s.TorqueCommand(
            seq=2**62, stamp=0.0, tau=(0.0,) * 6, answers_state_seq=k + 10**6))
        obs.wait_steps(500, 60)
    try:
        en.until_ok(obs, 30)
    except AssertionError:
        obs.wait_fresh_stats(("simulator",), 30)
        sim = obs.stats["simulator"].counters
        pytest.fail(
            "one command answering state k + 1e6 locked the controller out "
            f"(commands_out_of_order {sim.get('commands_out_of_order', 0)}, "
            f"stale_commands {sim.get('stale_commands', 0)}, re_enable_refused "
            f"{sim.get('re_enable_refused', 0)}); status {obs.last}")
    assert procs.alive("simulator") and procs.alive("controller")


def test_router_restart_services_reconnect_without_restarts(held_rt: HeldRealtime) -> None:
    """SIGKILL the router, start a new one on the same port. No service is restarted (same
    processes); each publishes NodeStats again; the watchdog trip this causes is reported
    (counter + status; its event, raised while no router was there, is lost) and a re-enable
    recovers."""
    obs, en, procs, stack = held_rt.obs, held_rt.en, held_rt.procs, held_rt.stack
    zport = int(held_rt.endpoint.rsplit(":", 1)[1])
    en.until_ok(obs, 60)
    pids = {s: procs.proc(s).pid for s in HELD_SERVICES}
    obs.wait(lambda: "simulator" in obs.stats, 30, "simulator NodeStats")
    trips = obs.counter("simulator", "watchdog_trips")
    step_before = obs.step()
    procs.kill("router")
    # the clients notice the lost router: the simulator trips on its own clock meanwhile
    with obs.cond:
        obs.stats.clear()
        n_before = len(obs.states)
    time.sleep(0.5)  # no router at all for a while (nothing to wait for: nothing arrives)
    procs.spawn("router", stack.args("router"))
    wait_port(zport, proc=procs.proc("router"))
    obs.wait(lambda: obs.step() > step_before + 100, 60, "states through the new router",
             procs.logs)
    obs.wait(lambda: all(s in obs.stats for s in HELD_SERVICES), 30,
             "NodeStats of every service through the new router", procs.logs)
    # the trip happened while no router carried events/safety: that event is lost (no
    # history on the key), but the simulator's counter and its status report it
    with obs.cond:
        first = obs.states[n_before]  # the first state through the new router
    print("router restart: step before", step_before, "first after", first,
          "trips", trips, obs.counter("simulator", "watchdog_trips"))
    # (a spurious trip just before the kill may already have been counted in `trips`)
    assert obs.counter("simulator", "watchdog_trips") >= max(trips, 1)
    assert first.status == "safe_hold", first
    en.until_ok(obs, 60, on_fail=procs.logs)
    assert {s: procs.proc(s).pid for s in HELD_SERVICES} == pids
    assert all(procs.alive(s) for s in HELD_SERVICES)
    assert obs.non_finite == 0
