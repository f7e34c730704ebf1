"""Every named scene's demonstration range is reachable and its twist matches MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robots import indy7
from services.simulator.core import Simulator
from services.simulator.mismatch import IDEAL
from services.simulator.scenes import get_scene, scene_names


@pytest.mark.parametrize("name", scene_names())
def test_demo_range_is_reachable_and_well_conditioned(name: str) -> None:
    scene = get_scene(name)
    robot = indy7.RobotModel()
    q = np.asarray(scene.start_q)
    lo, hi = scene.demo_range
    assert hi - lo > 0.1
    end = lo if abs(lo) > abs(hi) else hi
    for coord in np.linspace(0.0, end, 25)[1:]:
        q = robot.ik(scene.fixture.T_base_handle(coord), q)
        assert np.linalg.cond(robot.jacobian_local(q)) < 100.0, (name, coord)


@pytest.mark.parametrize("name", ["prismatic", "revolute_r25", "helical_r10p5_h15"])
def test_fixture_twist_predicts_the_simulated_handle(name: str) -> None:
    """Rotate/slide MuJoCo's fixture by hand: the grip follows exp(twist * coord) T0."""
    scene = get_scene(name)
    sim = Simulator(scene, IDEAL)
    sim.detach()
    coord = 0.12 if scene.fixture.kind == "prismatic" else -0.8
    adr = sim.index.fixture_qpos
    if "fx_hinge" in adr:
        sim.data.qpos[adr["fx_hinge"]] = coord
        if "fx_slide" in adr:
            sim.data.qpos[adr["fx_slide"]] = scene.fixture.pitch * coord
    else:
        sim.data.qpos[adr["fx_slide"]] = coord
    mujoco.mj_kinematics(sim.model, sim.data)
    gid = sim.index.grip_site
    T = np.eye(4)
    T[:3, :3] = sim.data.site_xmat[gid].reshape(3, 3)
    T[:3, 3] = sim.data.site_xpos[gid]
    assert np.abs(T - scene.fixture.T_base_handle(coord)).max() < 1e-9
