"""Beyond one machine: the simulator, the controller and the router in three network
namespaces made by the test (veth pairs to the router's namespace; this process reaches the
router over a fourth pair), the way the stack runs on separate hosts. Then the controller's
link is cut (safe hold within the watchdog's limit) and restored (recovery after re-enable).
Needs root and `ip netns`; skipped with the exact error otherwise. Namespaces are deleted in
a finally."""

from __future__ import annotations

import random
import subprocess
from collections.abc import Iterator

import pytest
from reliability_harness import (
    WATCHDOG_STEPS,
    Enabler,
    Observer,
    Processes,
    Stack,
    client_bus,
    observe,
    wait_port,
)

START_TIMEOUT = 150.0
DT = 1e-3


def ip(*args: str, ns: str | None = None) -> None:
    cmd = ["ip", *args] if ns is None else ["ip", "netns", "exec", ns, "ip", *args]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip()}")


class Hosts:
    """Three namespaces (router, sim, ctl) + veth pairs; 10.<net>.{1,2,3}.0/24 subnets."""

    def __init__(self) -> None:
        tag = f"{random.randrange(16**4):04x}"
        self.net = random.randrange(100, 250)
        self.ns = {h: f"sr{tag}{h}" for h in ("rt", "sim", "ctl")}
        self.veth = {h: (f"v{tag}{h}a", f"v{tag}{h}b") for h in ("sim", "ctl", "obs")}
        self.made: list[str] = []
        self.root_links: list[str] = []

    def addr(self, subnet: int, host: int) -> str:
        return f"10.{self.net}.{subnet}.{host}"

    def up(self) -> None:
        for ns in self.ns.values():
            ip("netns", "add", ns)
            self.made.append(ns)
            ip("link", "set", "lo", "up", ns=ns)
        rt = self.ns["rt"]
        for subnet, h in ((1, "sim"), (2, "ctl"), (3, "obs")):
            a, b = self.veth[h]
            ip("link", "add", a, "type", "veth", "peer", "name", b)
            if h == "obs":
                self.root_links.append(a)
            else:
                ip("link", "set", a, "netns", self.ns[h])
            ip("link", "set", b, "netns", rt)
            ip("addr", "add", f"{self.addr(subnet, 1)}/24", "dev", b, ns=rt)
            ip("link", "set", b, "up", ns=rt)
            where = None if h == "obs" else self.ns[h]
            ip("addr", "add", f"{self.addr(subnet, 2)}/24", "dev", a, ns=where)
            ip("link", "set", a, "up", ns=where)

    def set_link(self, host: str, up: bool) -> None:
        ip("link", "set", self.veth[host][0], "up" if up else "down", ns=self.ns[host])

    def down(self) -> None:
        for link in self.root_links:
            subprocess.run(["ip", "link", "del", link], capture_output=True, timeout=20)
        for ns in self.made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"ip netns unavailable: {probe.stderr.strip()}")
    h = Hosts()
    try:
        h.up()
    except RuntimeError as exc:
        h.down()
        pytest.skip(f"cannot build network namespaces: {exc}")
    try:
        yield h
    finally:
        h.down()


def test_stack_across_namespaces_link_cut_holds_and_recovers(
    procs: Processes, hosts: Hosts, zport: int
) -> None:
    """Real time. Router listening only on its veth addresses; simulator and controller
    connect to it from their own namespaces. Runs ok across them; cut the controller's link
    -> safe hold within the watchdog's step limit (the simulator keeps stepping, alone);
    restore it -> the controller's session resumes or reconnects, and a re-enable recovers."""
    rt_eps = [f"tcp/{hosts.addr(n, 1)}:{zport}" for n in (1, 2, 3)]
    stack = Stack(rt_eps[0], clock="realtime", scenario="hold")
    try:
        procs.spawn("router", ["run", "router", "--listen", ",".join(rt_eps)],
                    netns=hosts.ns["rt"])
        wait_port(zport, host=hosts.addr(3, 1), proc=procs.proc("router"))
        procs.spawn("simulator", stack.args("simulator", rt_eps[0]), netns=hosts.ns["sim"])
        procs.spawn("controller", stack.args("controller", rt_eps[1]), netns=hosts.ns["ctl"])
        obs = Observer()
        with client_bus(rt_eps[2]) as bus:
            observe(bus, obs)
            en = Enabler(bus)
            obs.wait(lambda: bool(obs.states), START_TIMEOUT, "first state", procs.logs)
            en.until_ok(obs, START_TIMEOUT, on_fail=procs.logs)
            en.until_ok(obs, 60, run=300)  # across namespaces, running
            step_at_trip, last_answered = cut_until_trip(obs, en, hosts, procs)
            # the last fresh command answered a state <= last_answered and was applied at
            # most WATCHDOG_STEPS later; the trip follows WATCHDOG_STEPS after that
            assert last_answered < step_at_trip <= last_answered + 2 * WATCHDOG_STEPS + 1
            rows = obs.states_since(step_at_trip + 1)
            assert all(r.status == "safe_hold" for r in rows), {r.status for r in rows}
            en.once()  # refused: no fresh commands
            obs.wait_steps(300, 60)
            assert obs.last is not None and obs.last.status == "safe_hold"
            hosts.set_link("ctl", up=True)
            en.until_ok(obs, 90, on_fail=procs.logs)
            assert procs.alive("controller") and procs.alive("simulator")
            assert obs.non_finite == 0
            print(f"netns: trip at {step_at_trip}, last answered {last_answered}, "
                  f"trips {obs.n_events('watchdog_trip')}")
    finally:
        procs.stop_all()


CUT_ATTEMPTS = 3


def cut_until_trip(obs: Observer, en: Enabler, hosts: Hosts, procs: Processes) -> tuple[int, int]:
    """Cut the controller's link and return (step of the trip it caused, last state answered).

    The trip that the cut causes is the first one after the last command that got through.
    A trip the OS caused just before the cut (a stall of the real-time loop) is not it: the
    controller went on answering states until the cut. If such a trip left the stack in safe
    hold when the link went down, the cut cannot trip it again; the link is restored, the
    stack re-enabled and the cut repeated (bounded)."""
    for attempt in range(CUT_ATTEMPTS):
        trips_before = obs.n_events("watchdog_trip")
        cut_step = obs.step()
        hosts.set_link("ctl", up=False)
        obs.wait(lambda n=trips_before, c=cut_step: obs.n_events("watchdog_trip") > n
                 or obs.step() >= c + 1000, 60, "a trip or 1000 steps after the cut")
        obs.wait_steps(1000, 60, "held steps while the link is cut")
        with obs.cond:  # every command that got through before the cut has arrived
            last_answered = obs.last_cmd_answers
            trips = [e for e in obs.events if e.kind == "watchdog_trip"][trips_before:]
        caused = [e for e in trips if round(e.stamp / DT) > last_answered]
        if caused:
            trip = caused[0]
            assert trip.values["steps_without_command"] == WATCHDOG_STEPS
            return round(trip.stamp / DT), last_answered
        print(f"netns: attempt {attempt}: trips {[round(e.stamp / DT) for e in trips]} all "
              f"before the last answered state {last_answered} (an OS stall); cut again")
        hosts.set_link("ctl", up=True)
        en.until_ok(obs, 90, on_fail=procs.logs)
    raise AssertionError(f"no trip caused by the cut in {CUT_ATTEMPTS} attempts")
