"""Fixtures of the driver contract suite: one Zenoh router process and one test-side Zenoh
client session for the session; one driver process per configuration (clock, attached, tag),
each on its own robot id so that instances never see each other. See contract_harness.py for
the environment variables that select the driver under test.

Every test runs against the driver the environment selects (default: our simulator node on
indy7, started exactly as before; ``[env]``) and against the stand-alone MuJoCo torque driver
(`drivers.mujoco_torque`, real-time clock only: the lock-step tests skip for it, saying why)
on every robot of the registry (``[mujoco_torque-indy7]``, ``[mujoco_torque-ur5]``,
``[mujoco_torque-panda]``: 6 and 7 joints on the wire), which shows that the contract, not the
simulator service or one arm, is what the stack relies on. A robot whose URDF package is not
installed is skipped, and fails under CI=true."""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from contract_harness import (  # noqa: E402
    DRIVERS,
    WAIT_S,
    Driver,
    DriverClient,
    DriverConfig,
    DriverFactory,
    DriverSettings,
    mujoco_driver,
    nominal_model,
    router_process,
    start,
    stop,
)

from screwrail.bus import ZenohBus  # noqa: E402

_ids = itertools.count()
STARTUP_S = 3 * WAIT_S
"""Bound on a driver's start-up (imports, model building) on a loaded machine."""


@pytest.fixture(scope="session", params=DRIVERS)
def settings(request: pytest.FixtureRequest) -> DriverSettings:
    """The driver under test: the environment's (default: the simulator on indy7), then the
    stand-alone MuJoCo torque driver on every registry robot."""
    if request.param == "env":
        return DriverSettings.from_env()
    robot_model = str(request.param).removeprefix("mujoco_torque-")
    nominal_model(robot_model)  # its URDF is here (else skipped, or failed under CI=true)
    return mujoco_driver(robot_model)


@pytest.fixture(scope="session")
def router(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with router_process(tmp_path_factory.mktemp("contract_router")) as endpoint:
        yield endpoint


@pytest.fixture(scope="session")
def bus(router: str) -> Iterator[ZenohBus]:
    with ZenohBus.connect(router) as b:
        yield b


@pytest.fixture(scope="session")
def _driver_pool(
    router: str, bus: ZenohBus, settings: DriverSettings,
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[_Pool]:
    """Start (once per configuration) a driver process; shared ones are stopped at session
    end, the others at the end of their test module (see `drivers`)."""
    running: dict[DriverConfig, Driver] = {}
    log_dir = tmp_path_factory.mktemp("contract_drivers")

    def get(cfg: DriverConfig) -> Driver:
        cfg = cfg.resolved(settings.capabilities)
        if cfg in running:
            return running[cfg]
        if cfg.clock not in settings.capabilities:
            pytest.skip(f"the driver under test declares no '{cfg.clock}' capability "
                        f"(SCREWRAIL_DRIVER_CAPS={sorted(settings.capabilities)})")
        if cfg.attached and "attach" not in settings.capabilities:
            pytest.skip("the driver under test declares no 'attach' capability (no fixture "
                        f"to push against; SCREWRAIL_DRIVER_CAPS={sorted(settings.capabilities)})")
        robot = f"contract{next(_ids)}_{cfg.tag}"
        client = DriverClient(bus, robot, settings.service, settings.robot_model)
        argv = settings.argv(
            connect=router, robot=robot, clock=cfg.clock, watchdog_steps=settings.watchdog_steps,
            fault_after_s=cfg.fault_after_s, attached="yes" if cfg.attached else "no",
            stats_period_s=cfg.stats_period_s, plant_clock=cfg.plant_clock,
        )
        log_path = log_dir / f"{robot}.log"
        proc = start(argv, log_path)
        driver = Driver(cfg, proc, client, log_path, settings)
        running[cfg] = driver
        deadline = time.monotonic() + STARTUP_S
        while client.latest() is None:
            if proc.poll() is not None:
                raise RuntimeError(f"driver {argv} exited with {proc.returncode} before "
                                   f"publishing a joint state; log:\n{driver.log_tail()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"driver {argv} published no joint state on robot {robot} "
                                   f"within {STARTUP_S} s; log:\n{driver.log_tail()}")
            time.sleep(0.05)
        return driver

    try:
        yield _Pool(get, running)
    finally:
        for d in running.values():
            stop(d.proc)


class _Pool:
    def __init__(self, get: DriverFactory, running: dict[DriverConfig, Driver]) -> None:
        self.get = get
        self.running = running

    def stop_unshared(self) -> None:
        for cfg in [c for c in self.running if not c.shared]:
            stop(self.running.pop(cfg).proc)


@pytest.fixture(scope="module")
def drivers(_driver_pool: _Pool) -> Iterator[DriverFactory]:
    """`drivers(cfg)` -> the running driver of that configuration (started on first use).
    A shared (idle lock-step) driver serves every module; the others are stopped when their
    module ends (a real-time or faulted driver spins at 1 kHz)."""
    try:
        yield _driver_pool.get
    finally:
        _driver_pool.stop_unshared()

