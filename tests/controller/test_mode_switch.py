"""A mode switch changes no joint torque by more than 2 % of its limit per millisecond
(closed loop with the real simulator core)."""

from __future__ import annotations

import numpy as np
from ctl_closed_loop import ground_truth_line

import se3
from robots import indy7
from services.controller import ControlSetpoint, RobotSample, make_controller
from services.controller.safety import MODE_SWITCH_RATE
from services.simulator.core import SimConfig, Simulator
from services.simulator.mismatch import DEFAULT


def test_switches_are_rate_limited() -> None:
    sim = Simulator("door_free", DEFAULT, SimConfig(attached=False))
    line = ground_truth_line(sim.scene.fixture)
    T0 = sim.scene.fixture.T_base_handle0
    far = T0 @ se3.exp(np.array([0.12, -0.1, 0.08, 0.0, 0.5, 0.3]))  # off the path
    sp = ControlSetpoint(pose_des=far, constraint=line)
    schedule = {0: "hold", 200: "N1", 700: "N3", 1200: "N1", 1700: "C4", 2200: "hold",
                2500: "N2", 3000: "C1"}
    ctl = make_controller("hold")
    js, wr = sim.joint_state(), sim.last_wrench().wrench
    step_max = MODE_SWITCH_RATE * indy7.TORQUE_LIMITS
    prev = None
    engaged = 0
    mode = "hold"
    for k in range(3500):
        mode = schedule.get(k, mode)
        switching = k in schedule and k > 0
        out = ctl.step(RobotSample(js.q, js.dq, wr), sp, mode)
        if switching:
            assert out.status.mode_blending
        if prev is not None and out.status.mode_blending:
            delta = np.abs(out.tau - prev)
            assert np.all(delta <= step_max * (1 + 1e-9)), (k, mode, delta / indy7.TORQUE_LIMITS)
            engaged += int(np.any(delta > 0.5 * step_max))
        prev = out.tau
        js, ws = sim.step(out.tau)
        wr = ws.wrench
        assert np.all(np.isfinite(out.tau))
    assert engaged >= 5  # the switches did need limiting: the test can fail
