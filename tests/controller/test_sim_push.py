"""End-to-end sign of the wrench path: push the SIMULATED tool; the F/T sensor reads the
push (environment on tool), the nominal robot yields along it and the real robot follows."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots import indy7
from services.controller import RobotSample, make_controller
from services.simulator.core import SimConfig, Simulator
from services.simulator.mismatch import DEFAULT, IDEAL


@pytest.mark.parametrize(("mode", "mismatch"), [("C3", IDEAL), ("C1", DEFAULT), ("C4", DEFAULT)])
def test_push_on_simulated_tool_makes_both_robots_yield(mode: str, mismatch: object) -> None:
    sim = Simulator("door_free", mismatch, SimConfig(attached=False))  # type: ignore[arg-type]
    tool = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "tool")
    ctl = make_controller(mode)
    rm = indy7.RobotModel()
    js, wr = sim.joint_state(), sim.last_wrench().wrench
    p_start = rm.fk(js.q)[:3, 3]
    push = np.array([0.0, 15.0, 0.0])  # [N] world frame, on the tool
    f_seen = []
    for k in range(600):
        sim.data.xfrc_applied[tool, :3] = push if 50 <= k < 450 else 0.0
        out = ctl.step(RobotSample(js.q, js.dq, wr), None, mode)
        if k == 400:
            p_nominal = rm.fk(out.q_nominal)[:3, 3]
            p_real = out.T_base_tcp[:3, 3]
            R_ft = sim.ground_truth().T_base_tcp[:3, :3]  # ft_sensor and tcp share axes
            f_seen.append(R_ft @ wr[:3])
        js, ws = sim.step(out.tau)
        wr = ws.wrench
    f_world = f_seen[0]
    assert f_world[1] > 10.0, f_world  # the sensor reports the push (env on tool)
    for p in (p_nominal, p_real):
        d = p - p_start
        assert d[1] > 5e-3 and d[1] > 0.5 * np.linalg.norm(d), d  # yielded along +y
