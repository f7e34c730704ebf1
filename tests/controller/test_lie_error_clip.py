"""The Lie law's error clip (eq. 21, not in the paper): flagged in the controller's status on
every step it acts, counted by the stage (NodeStats ``lie_error_clipped_steps``) and by a
lock-step run (the per-run metric ``lie_error_clipped_steps``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import se3
from experiments.lockstep import RunSpec, run
from experiments.run_metrics import run_metrics
from experiments.scenes import task_for_scene
from experiments.sources import EmulatedSource
from robots import indy7
from schemas import Setpoint
from schemas.convert import pose_msg
from services.controller import ControlSetpoint, RobotSample, make_controller
from services.controller.lie_control import DEFAULT_MAX_ERROR, lie_reference
from services.controller.stage import ControllerStage, ControllerStageConfig
from services.operator_bridge.emulated_operator import CARELESS
from services.simulator.core import Simulator
from services.simulator.scenes import door_free_scene

Q0 = indy7.HOME_Q.copy()
ZERO = np.zeros(6)


def _offset(T: np.ndarray, dp: tuple[float, float, float]) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += dp
    return out


def _run_core(mode: str, dp: tuple[float, float, float], steps: int = 50) -> list[bool]:
    ctl = make_controller(mode)
    ctl.reset(Q0, ZERO)
    T, _ = ctl.evaluator.tcp_state(Q0, ZERO)
    sp = ControlSetpoint(pose_des=_offset(T, dp))
    flags = []
    for _ in range(steps):
        out = ctl.step(RobotSample(Q0, ZERO, ZERO), sp)
        flags.append(out.status.lie_error_clipped)
    return flags


def test_the_clip_is_flagged_on_a_far_setpoint_and_not_on_a_near_one() -> None:
    # 0.2 m is 2.0 in the ρ = 0.1 m metric, beyond the 0.5 maximum; 2 cm is 0.2, within
    far = _run_core("N3", (0.2, 0.0, 0.0))
    assert all(far), "the error stays beyond the maximum while the arm is held"
    assert not any(_run_core("N3", (0.02, 0.0, 0.0)))
    assert not any(_run_core("N1", (0.2, 0.0, 0.0))), "task PD has no Lie error to clip"


def test_lie_reference_scales_the_error_to_its_maximum_and_says_so() -> None:
    T0 = np.eye(4)
    Kp, Kv = np.full(6, 45.0), np.full(6, 45.0)
    lam_des = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])  # |.|_W = 3
    ref = lie_reference(T0, lam_des, np.eye(4), ZERO, Kp, Kv)
    assert ref.error_clipped
    w = se3.metric(se3.DEFAULT_RHO)
    err = ref.lambda_ddot_ref / Kp  # λ̇ = 0: λ̈_ref = K_p err
    assert np.sqrt(err @ (w * err)) == pytest.approx(DEFAULT_MAX_ERROR, rel=1e-12)
    np.testing.assert_allclose(err / np.linalg.norm(err), [1, 0, 0, 0, 0, 0], atol=1e-15)
    near = lie_reference(T0, 0.1 * lam_des, np.eye(4), ZERO, Kp, Kv)
    assert not near.error_clipped
    np.testing.assert_allclose(near.lambda_ddot_ref, Kp * 0.1 * lam_des, rtol=1e-12)


def _stage_counts(dp: tuple[float, float, float]) -> dict[str, int]:
    """A hosting driver's loop on MuJoCo, N3: a setpoint at the arm's pose (the return
    limiter releases at once), then one offset by ``dp``."""
    sim = Simulator(door_free_scene())
    stage = ControllerStage(ControllerStageConfig(mode="N3"), lockstep=False)
    st, wr = sim.joint_state(), sim.last_wrench()
    T, _ = stage.core.evaluator.tcp_state(st.q, st.dq)
    for k in range(300):
        now = k * 1e-3
        if k in (0, 100):
            T_des = T if k == 0 else _offset(T, dp)
            stage.on_setpoint(Setpoint(seq=k, stamp=now, pose_des=pose_msg(T_des),
                                       t0=pose_msg(T_des), lambda_des=(0.0,) * 6,
                                       constrained=False, alpha=0.0, answers_command_seq=k),
                              now)
        tau, _ = stage.control(st.seq, st.t, st.q, st.dq, wr.wrench, "ok", now)
        assert tau is not None
        st, wr = sim.step(tau)
    return stage.all_counters()


def test_the_stage_counts_the_clipped_steps() -> None:
    far = _stage_counts((0.2, 0.0, 0.0))
    assert far["lie_error_clipped_steps"] > 10
    near = _stage_counts((0.02, 0.0, 0.0))
    assert near["lie_error_clipped_steps"] == 0  # present (NodeStats names it) and zero


def test_a_lockstep_run_reports_the_clipped_steps_as_a_run_metric() -> None:
    """A careless operator through the reshaper: the setpoints stay within the clip (0);
    the metric is the run's counter (also when it is not 0)."""
    task = task_for_scene("door_free", duration=0.3, travel=0.05)
    tr = run(RunSpec("door_free", "N3", EmulatedSource(task, replace(CARELESS, lead_in=0.05), 1),
                     duration=0.4, tail=0.05))
    rm = run_metrics(tr)
    assert rm.lie_error_clipped_steps == tr.counters.lie_error_clipped_steps == 0
    clipped = replace(tr, counters=replace(tr.counters, lie_error_clipped_steps=7))
    assert run_metrics(clipped).lie_error_clipped_steps == 7
