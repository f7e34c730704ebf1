"""The network misbehaves: latency, loss and latency spikes between the controller and the
simulator (a relay process in between), and a router restart while running. Real time: the
watchdog (own steps, freshness by sequence number) trips and recovery needs fresh commands
and a re-enable. Asserts on events, statuses and counters, never on wall-clock time."""

from __future__ import annotations

import json
import time
from pathlib import Path

from reliability_harness import (
    REPO,
    Enabler,
    Observer,
    Processes,
    Stack,
    client_bus,
    observe,
    wait_port,
)

START_TIMEOUT = 150.0
RELAY = str(REPO / "tests" / "reliability" / "relay.py")
CTL_ROBOT = "ctlr"
RELAY_WATCHDOG = 100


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
    """Real time, arm holding, watchdog limit RELAY_WATCHDOG steps (the relay's two extra
    Python hops make the round trip exceed 20 ms often on this loaded 2-core machine, so the
    default 20 trips continually; measured, docs/performance.md). (1) 50 % of the commands
    lost: still runs ok (re-enabled if a stall trips it). (2) 3x the limit of one-way command
    latency: every command answers a state older than the freshness window -> never fresh
    (stale_commands counted), watchdog trip, re-enables refused while it lasts. (3) latency
    removed -> re-enable recovers. (4) a latency spike (everything held, then released in a
    burst): trip; the burst's stale commands do not re-enable; a re-enable recovers."""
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
        trips = obs.n_events("watchdog_trip")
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
              "stale", obs.counter("simulator", "stale_commands"))


def test_router_restart_services_reconnect_without_restarts(
    procs: Processes, zport: int
) -> None:
    """Real time, the whole stack but the operator: SIGKILL the router, start a new one on the
    same port. No service is restarted (same processes); each publishes NodeStats again; the
    watchdog trip this causes is reported (counter + status; its event, raised while no router
    was there, is lost) and a re-enable recovers."""
    ep = f"tcp/127.0.0.1:{zport}"
    stack = Stack(ep, clock="realtime", scenario="hold")
    services = ("simulator", "controller", "reshaper", "identifier", "operator_bridge")
    obs = Observer()
    stack.start(procs, services=())
    with client_bus(ep) as bus:
        observe(bus, obs)
        en = Enabler(bus)
        stack.start(procs, services, router=False)
        obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
        en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
        pids = {s: procs.proc(s).pid for s in services}
        obs.wait(lambda: "simulator" in obs.stats, 30, "simulator NodeStats")
        trips = obs.counter("simulator", "watchdog_trips")
        step_before = obs.step()
        procs.kill("router")
        time.sleep(1.0)  # the clients notice the lost router
        with obs.cond:
            obs.stats.clear()
            n_before = len(obs.states)
        procs.spawn("router", stack.args("router"))
        wait_port(zport, proc=procs.proc("router"))
        obs.wait(lambda: obs.step() > step_before + 100, 60, "states through the new router",
                 procs.logs)
        obs.wait(lambda: all(s in obs.stats for s in services), 30,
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
        assert {s: procs.proc(s).pid for s in services} == pids
        assert all(procs.alive(s) for s in services)
        assert obs.non_finite == 0
