"""The driver node: the contract's network path around the plant and the safety core.

Every tick of its own 1 kHz clock: take the newest torque command (validated at the edge: a
command of another joint count than the robot's is refused by the bus, counted), decide
(``safety.DriverSafety``), apply the command clipped to the robot's torque limits or safe
hold g(q) - D dq (the robot's own model), step the plant, publish ``JointState`` (n joints;
seq = sim_step = the tick) and ``Wrench`` (state_seq = that seq), and events on
``events/safety``; ``NodeStats`` with the contract's counters every ``--stats-period``.
The robot is ``--robot-model`` (`robot.DriverRobot`; default indy7).
The arm's time is wall time: after a stall of the process (more than 5 periods behind) the
clock resynchronises, counting an overrun, and the periods the stall skipped are missed
cycles that the arm lived through: they are stepped with the held torque (at most
`MAX_CATCH_UP`) and count toward the watchdog, which then trips after N of them in a row.

Flags (the contract suite's template): --connect --robot --robot-model --zenoh-config
--watchdog-steps --stats-period --service (the identity's stats key, default simulator: the
driver takes the simulator's place and its credentials) --max-steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import threading
import time
from typing import Any

import numpy as np

from drivers.mujoco_torque.plant import Array, MujocoArm
from drivers.mujoco_torque.robot import DriverRobot, DriverRobotError, driver_robot
from drivers.mujoco_torque.safety import DriverSafety, SafetyLimits
from robots.registry import ROBOTS, UnknownRobotError
from robots.urdf_robot import MissingRobotDataError
from schemas import (
    ControllerMode,
    JointState,
    NodeStats,
    SafetyEvent,
    TorqueCommand,
    Wrench,
    key_for,
)
from screwrail.bus import Bus
from screwrail.runtime.config import add_common_arguments, node_config
from screwrail.runtime.environment import env, env_int
from screwrail.runtime.node import stop_on_signals

log = logging.getLogger(__name__)

SERVICE = "simulator"
PERIOD_S = 1e-3
COMMAND_ABS_MAX = 1e4  # [N m] a command beyond this on any joint is not a torque: rejected
RESYNC_S = 5 * PERIOD_S
"""Later than this behind its schedule, the clock resynchronises (an overrun)."""
MAX_CATCH_UP = 50
"""The most skipped periods stepped after one stall (the arm is in safe hold long before)."""


class Inbox:
    """The newest valid command and a pending re-enable request (written on Zenoh threads)."""

    def __init__(self, n_joints: int) -> None:
        self.n_joints = n_joints
        self._lock = threading.Lock()
        self._newest: TorqueCommand | None = None
        self._taken_seq = -1
        self._enable = False
        self.counters = {"commands_received": 0, "rejected_commands": 0,
                         "commands_out_of_order": 0}

    def on_command(self, key: str, msg: Any) -> None:
        if not isinstance(msg, TorqueCommand):  # the bus delivers only the key's type
            return
        tau = np.asarray(msg.tau, dtype=float)
        with self._lock:
            self.counters["commands_received"] += 1
            if tau.shape != (self.n_joints,) or not np.all(np.isfinite(tau)) or \
                    np.max(np.abs(tau)) > COMMAND_ABS_MAX:
                self.counters["rejected_commands"] += 1
                return
            if self._newest is not None and msg.seq <= self._newest.seq:
                self.counters["commands_out_of_order"] += 1
                return
            self._newest = msg

    def on_mode(self, key: str, msg: Any) -> None:
        if isinstance(msg, ControllerMode) and msg.enabled:
            with self._lock:
                self._enable = True

    def take(self) -> tuple[TorqueCommand | None, bool, bool]:
        """(the newest command, whether it is new since the last take, a re-enable request)."""
        with self._lock:
            cmd = self._newest
            fresh = cmd is not None and cmd.seq != self._taken_seq
            if cmd is not None:
                self._taken_seq = cmd.seq
            enable, self._enable = self._enable, False
        return cmd, fresh, enable


class Driver:
    """One driver instance on a bus (`run` until `stop`)."""

    def __init__(self, bus: Bus, robot: str, limits: SafetyLimits, service: str = SERVICE,
                 stats_period_s: float = 1.0, max_steps: int = 0,
                 robot_model: DriverRobot | None = None) -> None:
        self.bus = bus
        self.robot = robot
        self.service = service
        self.stats_period_s = stats_period_s
        self.max_steps = max_steps
        self.arm = MujocoArm(robot_model)
        self.robot_model = self.arm.robot
        self.model = self.robot_model.model
        self.safety = DriverSafety(limits)
        self.inbox = Inbox(self.robot_model.n_joints)
        self.counters = {"steps": 0, "torque_clipped_steps": 0, "safe_hold_steps": 0,
                         "late_commands": 0, "overruns": 0, "missed_cycles": 0}
        self._held: TorqueCommand | None = None
        self._stop = threading.Event()
        self._k = {"joint": key_for(JointState, robot), "wrench": key_for(Wrench, robot),
                   "event": key_for(SafetyEvent, robot),
                   "stats": key_for(NodeStats, robot, service)}
        self._event_seq = 0
        self._stats_seq = 0
        bus.subscribe(key_for(TorqueCommand, robot), self.inbox.on_command)
        bus.subscribe(key_for(ControllerMode, robot), self.inbox.on_mode)

    def stop(self) -> None:
        self._stop.set()

    def all_counters(self) -> dict[str, int]:
        rejected_at_bus = sum(self.bus.stats.rejected().values())
        out = {**self.counters, **self.safety.counters, **self.inbox.counters}
        out["rejected_commands"] += rejected_at_bus
        return out

    def _torque(self, cmd: TorqueCommand | None, q: Array, dq: Array) -> Array:
        if self.safety.status == "ok" and cmd is not None:
            tau = np.asarray(cmd.tau, dtype=float)
            limits = self.robot_model.torque_limits
            clipped = np.clip(tau, -limits, limits)
            if np.any(clipped != tau):
                self.counters["torque_clipped_steps"] += 1
            return clipped
        self.counters["safe_hold_steps"] += 1
        return np.asarray(self.model.gravity(q), dtype=float) - self.robot_model.hold_damping * dq

    def tick(self, k: int, force_norm: float, moment_norm: float) -> tuple[float, float]:
        """Tick k: decide, step, publish. Returns the wrench norms of this step."""
        cmd, fresh, enable = self.inbox.take()
        if not fresh and self.safety.commanded:
            self.counters["missed_cycles"] += 1
        self._held = cmd
        if fresh and cmd is not None and cmd.answers_state_seq < k - 1 - \
                self.safety.limits.watchdog_steps:
            self.counters["late_commands"] += 1  # applied (newest held) but counted
        for ev in self.safety.tick(fresh, enable, force_norm, moment_norm):
            self._publish_event(ev.kind, ev.detail, ev.values)
        arm = self.arm
        tau = self._torque(cmd, arm.q, arm.dq)
        sample = arm.step(tau)
        now = time.time()
        self.bus.publish(self._k["joint"], JointState(
            seq=k, stamp=now, q=tuple(sample.q), dq=tuple(sample.dq),
            tau_measured=tuple(float(x) for x in tau), status=self.safety.status, sim_step=k))
        self.bus.publish(self._k["wrench"], Wrench(
            seq=k, stamp=now, force=tuple(sample.force), torque=tuple(sample.moment),
            state_seq=k))
        self.counters["steps"] += 1
        return float(np.linalg.norm(sample.force)), float(np.linalg.norm(sample.moment))

    def _skipped(self, k: int, n: int, force_norm: float,
                 moment_norm: float) -> tuple[float, float]:
        """The periods a stall skipped: missed cycles, stepped with the held torque (the
        watchdog counts them; nothing is published for them)."""
        self.counters["missed_cycles"] += n
        for _ in range(min(n, MAX_CATCH_UP)):
            for ev in self.safety.tick(False, False, force_norm, moment_norm):
                self._publish_event(ev.kind, ev.detail, ev.values)
            sample = self.arm.step(self._torque(self._held, self.arm.q, self.arm.dq))
            self.counters["steps"] += 1
            force_norm = float(np.linalg.norm(sample.force))
            moment_norm = float(np.linalg.norm(sample.moment))
        return force_norm, moment_norm

    def run(self) -> int:
        log.info("driver on %s: MuJoCo %s (%d joints), real-time 1 kHz, watchdog N = %d",
                 self.robot, self.robot_model.name, self.robot_model.n_joints,
                 self.safety.limits.watchdog_steps)
        force_norm = moment_norm = 0.0
        next_t = time.monotonic()
        next_stats = next_t
        k = 0
        while not self._stop.is_set() and not (self.max_steps > 0 and k >= self.max_steps):
            force_norm, moment_norm = self.tick(k, force_norm, moment_norm)
            k += 1
            next_t += PERIOD_S
            now = time.monotonic()
            if now >= next_stats:
                self._publish_stats()
                next_stats = now + self.stats_period_s
            if now - next_t > RESYNC_S:  # a stall: resynchronise, then the arm's skipped time
                self.counters["overruns"] += 1
                skipped = int((now - next_t) / PERIOD_S)
                force_norm, moment_norm = self._skipped(k, skipped, force_norm, moment_norm)
                k += min(skipped, MAX_CATCH_UP)
                next_t = time.monotonic()
            elif next_t > now:
                time.sleep(next_t - now)
        self._publish_stats()
        log.info("driver stopped at step %d; counters %s", k, self.all_counters())
        return 0

    def _publish_event(self, kind: Any, detail: str, values: dict[str, float]) -> None:
        log.warning("safety event %s: %s %s", kind, detail, values)
        self.bus.publish(self._k["event"], SafetyEvent(
            seq=self._event_seq, stamp=time.time(), kind=kind, source=self.service,
            detail=detail, values=values))
        self._event_seq += 1

    def _publish_stats(self) -> None:
        self.bus.publish(self._k["stats"], NodeStats(
            seq=self._stats_seq, stamp=time.time(), service=self.service,
            counters=self.all_counters()))
        self._stats_seq += 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--robot-model", choices=ROBOTS, default=env("ROBOT_MODEL"),
                        help="the robot model driven (`screwrail robot list`; env ROBOT_MODEL): "
                             "its plant, joint count, home, torque limits")
    parser.add_argument("--watchdog-steps", type=int,
                        default=env_int("SIM_WATCHDOG_STEPS"),
                        help="ticks without a fresh command before safe hold (default 20)")
    parser.add_argument("--force-limit", type=float, default=100.0,
                        help="protective stop above this |f| [N] (default 100)")
    parser.add_argument("--moment-limit", type=float, default=30.0,
                        help="protective stop above this |n| [N m] (default 30)")
    parser.add_argument("--service", default=SERVICE,
                        help="the identity whose stats/{service} key it publishes")
    parser.add_argument("--max-steps", type=int, default=env_int("SIM_MAX_STEPS"),
                        help="stop after this many ticks (0 or negative: run until stopped)")


def run(args: argparse.Namespace) -> int:
    if args.clock != "realtime":
        log.info("this driver has its own real-time clock only (a robot has no lock-step); "
                 "--clock %s is taken as realtime", args.clock)
    try:
        limits = SafetyLimits(args.watchdog_steps, args.force_limit, args.moment_limit)
        robot_model = driver_robot(args.robot_model)
    except (ValueError, UnknownRobotError, MissingRobotDataError, DriverRobotError) as exc:
        log.error("%s", exc)
        return 2
    cfg = dataclasses.replace(node_config(args.service, args), joints=robot_model.n_joints)
    with cfg.open_bus() as bus:
        driver = Driver(bus, cfg.robot, limits, args.service, cfg.stats_period_s,
                        args.max_steps, robot_model)
        with stop_on_signals(driver.stop):
            return driver.run()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drivers.mujoco_torque",
                                     description=__doc__.split("\n")[0])
    add_arguments(parser)
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    return run(parser.parse_args(argv))
