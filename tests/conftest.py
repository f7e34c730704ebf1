"""The suite's two marks, assigned by one rule (markers: pyproject.toml).

``slow``: the test starts processes (a service, the stack, a router, a CLI in a subprocess),
waits on real time, talks through a real Zenoh router, or runs MuJoCo for long. ``containers``:
it needs a Docker engine. `make test-fast` deselects both; `make test` runs everything.

The rule is applied by place: every test under a path in `SLOW` (a folder, a module, or one
test of a module that mixes, ``module::test``) is slow, as is every test marked so in its
module. Everything else must be pure: no process, no socket wait, no long simulation.

The fixture `zenoh_rig` runs nodes of this process over a real Zenoh router (`ZenohRig`).
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import pytest

if TYPE_CHECKING:
    from screwrail.bus import ZenohBus

TESTS = Path(__file__).resolve().parent

SLOW: tuple[str, ...] = (
    # folders, modules or tests (paths relative to tests/)
    # a router process and one driver process per configuration
    "contract/",
    # whole stacks, faults, namespaces, TLS: processes and real time
    "reliability/",
    # the demo: three `screwrail up` stacks
    "demo/",
    # the paper's experiments: long MuJoCo runs
    "experiments/",
    # the recorded whole-task trajectory and experiment numbers, reproduced
    "golden/",
    # the runtime over real routers and processes
    "runtime/test_bridge_shutdown.py",
    "runtime/test_bus.py",
    "runtime/test_colocated.py",
    "runtime/test_controller_outbox.py",
    "runtime/test_e2e_lockstep.py",
    "runtime/test_event_dedupe.py",
    "runtime/test_launcher.py",
    "runtime/test_parity.py",
    "runtime/test_publish_estimate.py",
    "runtime/test_realtime.py",
    "runtime/test_scheduling.py",
    "simulator/test_realtime_node.py",
    "simulator/test_wall_clock_plant.py",
    "controller/test_stage.py::test_a_hosting_driver_gets_the_torque_a_node_would_publish_bit_for_bit",
    # closed loops over many MuJoCo steps, long simulated sessions and sweeps
    "controller/test_closed_loop.py",
    "controller/test_energy_flow.py::test_blocked_real_robot_bound_respected_no_chatter_no_windup",
    "controller/test_mode_switch.py::test_switches_are_rate_limited",
    "controller/test_return_limit.py::test_limited_from_the_held_pose_on_a_straight_path_then_passed_through",
    "controller/test_return_limit.py::test_lambda_setpoint_approached_along_the_constraint_line",
    "controller/test_virtual_fixture.py::test_tracked_alpha_follows_the_bracketed_search_over_two_turns",
    "identifier/test_calibration.py",
    "identifier/test_online.py::test_bin_means_beat_the_paper_draw_online",
    "identifier/test_online.py::test_keeps_the_line_with_the_smaller_direction_error",
    "identifier/test_table1.py::test_online_identifies_table1_row",
    "identifier/test_table1.py::test_wrench_weighting_beats_uniform_weights",
    "identifier/test_online.py::test_noise_alone_does_not_trigger_refits",
    "identifier/test_unwrap.py::test_valve_beyond_half_a_turn_is_identified",
    "metrics/test_metrics.py::test_deviation_from_an_identified_line_matches_a_dense_oracle",
    "reshaper/test_handover_and_hold.py::test_no_setpoint_jump_with_a_moving_operator",
    "reshaper/test_projection.py::test_random_session_keeps_every_invariant",
    "reshaper/test_projection.py::test_turning_beyond_half_a_turn_off_the_path",
    "reshaper/test_projection.py::test_turning_beyond_half_a_turn_along_the_path",
    "reshaper/test_projection.py::test_reanchor_blend_adds_bounded_speed",
    "runtime/test_nodes.py::test_nodes_on_the_in_memory_bus_equal_the_in_process_composition",
    "simulator/test_fixtures.py::test_realised_constants_are_cached_ground_truth",
    "simulator/test_fixtures.py::test_grasp_stiffness_is_measured",
    # the operator's TCP stream paced in real time
    "operator_bridge/test_operator_cli.py",
    "operator_bridge/test_emulated_client.py::test_haptic_from_bridge_stops_the_operator",
    "operator_bridge/test_emulated_client.py::test_emulated_operator_drives_the_real_bridge_and_replays",
    "operator_bridge/test_emulated_client.py::test_in_process_operator_equals_the_tcp_run_bit_for_bit",
    "operator_bridge/test_emulated_operator.py::test_careful_identify_presses_and_careless_is_dangerous",
    "operator_bridge/test_emulated_operator.py::test_tremor_lies_in_the_8_to_12_hz_band",
    # CLIs and example scripts in subprocesses
    "identifier/test_cli.py::test_module_entry_point_in_a_subprocess",
    "identifier/test_cli.py::test_screwrail_console_script_runs_identify",
    "operator_bridge/test_circle_example.py",
    "schemas/test_schema_bench.py",
    # the telemetry node over a real router; the rerun CLI on a recording
    "telemetry/test_telemetry.py::test_node_over_real_zenoh",
    "telemetry/test_telemetry.py::test_rerun_cli_verifies_the_recording",
)

CONTAINERS: tuple[str, ...] = ()
"""Tests that need a Docker engine (same form as `SLOW`)."""


def _matches(nodeid: str, places: tuple[str, ...]) -> bool:
    for place in places:
        if "::" in place:
            if nodeid == place or nodeid.startswith(place + "[") or nodeid.startswith(
                    place + "::"):
                return True
        elif nodeid.startswith(place) and (place.endswith("/") or nodeid[len(place):][:2]
                                           in ("::", "")):
            return True
    return False


def _relative_nodeid(item: pytest.Item) -> str:
    path = Path(str(item.path)).resolve()
    try:
        rel = path.relative_to(TESTS).as_posix()
    except ValueError:
        return item.nodeid
    rest = item.nodeid.split("::", 1)[1] if "::" in item.nodeid else ""
    return f"{rel}::{rest}" if rest else rel


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        nodeid = _relative_nodeid(item)
        if _matches(nodeid, SLOW):
            item.add_marker(pytest.mark.slow)
        if _matches(nodeid, CONTAINERS):
            item.add_marker(pytest.mark.containers)


# ---- nodes of this process over a real Zenoh router -------------------------------------

NodeT = TypeVar("NodeT")


class ZenohRig:
    """A Zenoh router on a free loopback port; `session()` opens a bus on it, `start(make)`
    runs a node (built by `make(bus)` on a session of its own) on a thread of this process.
    `close()` stops every node and joins its thread (each must end within `join_s`), then
    closes the sessions, newest first, and the router. The fixture closes it after the test;
    a test that checks its nodes once they stopped closes it itself first (idempotent).

    Modules use it through the fixture (``zenoh_rig: ZenohRig``, the type imported under
    ``TYPE_CHECKING`` from ``conftest``)."""

    join_s = 30.0

    @staticmethod
    def free_port() -> int:
        """A TCP port on loopback that was free a moment ago."""
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])

    @staticmethod
    def wait(pred: Callable[[], bool], what: str, timeout: float, poll: float = 0.01) -> None:
        """Wait until `pred()` holds, checking every `poll` s; fail after `timeout` s (a bound
        on a loaded machine, never a timing assertion)."""
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            time.sleep(poll)

    def __init__(self) -> None:
        from screwrail.bus import open_router

        self.endpoint = f"tcp/127.0.0.1:{self.free_port()}"
        self.router: Any = open_router([self.endpoint])
        self._sessions: list[ZenohBus] = []
        self._nodes: list[tuple[Any, threading.Thread]] = []
        self.closed = False

    @property
    def connect(self) -> tuple[str, ...]:
        """The endpoints a node's config connects to (`NodeConfig.connect`)."""
        return (self.endpoint,)

    def session(self) -> ZenohBus:
        """A new session on the router (closed by `close`)."""
        from screwrail.bus import ZenohBus, ZenohSettings

        bus = ZenohBus(ZenohSettings(connect=self.connect))
        self._sessions.append(bus)
        return bus

    def start(self, make: Callable[[ZenohBus], NodeT]) -> NodeT:
        """`make(bus)` on a new session; its `run` on a daemon thread named
        ``<service>-under-test``."""
        node = make(self.session())
        th = threading.Thread(target=node.run,  # type: ignore[attr-defined]
                              name=f"{node.cfg.service}-under-test",  # type: ignore[attr-defined]
                              daemon=True)
        th.start()
        self._nodes.append((node, th))
        return node

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            for node, _ in self._nodes:
                node.stop()
            for _, th in self._nodes:
                th.join(self.join_s)
            alive = [th.name for _, th in self._nodes if th.is_alive()]
            assert not alive, f"node threads still running after {self.join_s} s: {alive}"
        finally:
            for bus in reversed(self._sessions):
                bus.close()
            self.router.close()


@pytest.fixture
def zenoh_rig() -> Iterator[ZenohRig]:
    """A `ZenohRig`, closed at the end of the test."""
    rig = ZenohRig()
    try:
        yield rig
    finally:
        rig.close()
