"""The controller's stage: pure (time passed in), the same answer whether a node feeds it
messages or a driver's loop calls it directly, and its real-time budgets counted."""

from __future__ import annotations

import numpy as np

from schemas import JointState, Setpoint, TorqueCommand, Wrench
from schemas.convert import floats, pose_msg
from services.controller.stage import ControllerStage, ControllerStageConfig, age_counters
from services.simulator.core import Simulator
from services.simulator.scenes import door_free_scene

STEPS = 1000


def _messages(k: int, t: float, q: np.ndarray, dq: np.ndarray, w: np.ndarray,
              status: str) -> tuple[Wrench, JointState]:
    wrench = Wrench(seq=k, stamp=t, force=floats(w[:3]), torque=floats(w[3:]), state_seq=k)
    state = JointState(seq=k, stamp=t, q=floats(q), dq=floats(dq), tau_measured=floats(q * 0),
                       status=status, sim_step=k)  # type: ignore[arg-type]
    return wrench, state


def _setpoint(T: np.ndarray, stamp: float) -> Setpoint:
    T_des = T.copy()
    T_des[:3, 3] += (0.02, 0.0, -0.01)
    return Setpoint(seq=0, stamp=stamp, pose_des=pose_msg(T_des), t0=pose_msg(T_des),
                    lambda_des=(0.0,) * 6, constrained=False, alpha=0.0, answers_command_seq=0)


def test_a_hosting_driver_gets_the_torque_a_node_would_publish_bit_for_bit() -> None:
    """Closed loop on MuJoCo: the driver calls `control` each period; a second stage fed the
    same states as wire messages (through the codec's float tuples) answers every state with
    the same torque, bit for bit, and the same TcpState."""
    sim = Simulator(door_free_scene())
    cfg = ControllerStageConfig(mode="N1")
    hosted, fed = ControllerStage(cfg, lockstep=False), ControllerStage(cfg, lockstep=False)
    st, wr = sim.joint_state(), sim.last_wrench()
    sp = None
    for k in range(STEPS):
        now = k * 1e-3
        if k == 50:
            T, _ = hosted.core.evaluator.tcp_state(st.q, st.dq)
            sp = _setpoint(T, now)
        if sp is not None and k % 20 == 10:  # 50 Hz, as the reshaper sends them
            hosted.on_setpoint(sp, now)
            fed.on_setpoint(sp, now)
        status = "ok" if k else "safe_hold"
        tau, out = hosted.control(st.seq, st.t, st.q, st.dq, wr.wrench, status, now)
        w_msg, s_msg = _messages(st.seq, st.t, st.q, st.dq, wr.wrench, status)
        assert fed.on_wrench(w_msg, now) == [] and fed.on_state(s_msg, now) == []
        out_fed = fed.step(now)
        assert tau is not None
        cmd = next(m for m in out_fed if isinstance(m, TorqueCommand))
        assert cmd.tau == floats(tau), f"state {k}: {cmd.tau} != {tau}"
        assert [type(m) for m in out] == [type(m) for m in out_fed]
        assert out[0] == out_fed[0]  # TcpState, same seq, pose and twist
        st, wr = sim.step(tau)
    assert sp is not None
    moved = np.linalg.norm(hosted.core.evaluator.tcp_state(st.q, st.dq)[0][:3, 3]
                           - np.array(sp.pose_des.position))
    assert moved < 0.6 * np.hypot(0.02, 0.01), f"did not move toward the setpoint ({moved} m)"
    assert hosted.all_counters()["commands"] == STEPS


def test_a_state_older_than_the_last_answered_gets_no_torque() -> None:
    sim = Simulator(door_free_scene())
    stage = ControllerStage(ControllerStageConfig(mode="N1"), lockstep=False)
    st, wr = sim.joint_state(), sim.last_wrench()
    tau, _ = stage.control(5, 0.005, st.q, st.dq, wr.wrench, "ok", 0.0)
    assert tau is not None
    again, out = stage.control(4, 0.004, st.q, st.dq, wr.wrench, "ok", 0.001)
    assert again is None and out == [] and stage.counters["old_states"] == 1


def test_a_stale_setpoint_latches_the_measured_pose_and_is_counted() -> None:
    """Real time: past the staleness budget (caller's clock) the stage holds where the arm
    is and counts ``setpoint_stale_holds``; the ages it used give p50/p99."""
    sim = Simulator(door_free_scene())
    stage = ControllerStage(ControllerStageConfig(mode="N1", setpoint_max_age_s=0.2),
                            lockstep=False)
    st, wr = sim.joint_state(), sim.last_wrench()
    T, _ = stage.core.evaluator.tcp_state(st.q, st.dq)
    stage.on_setpoint(_setpoint(T, 0.0), now=10.0)
    for k, now in enumerate((10.05, 10.1, 10.15, 10.3, 10.35)):
        tau, _ = stage.control(k, k * 1e-3, st.q, st.dq, wr.wrench, "ok", now)
        assert tau is not None
        st, wr = sim.step(tau)
    c = stage.all_counters()
    assert c["setpoint_stale_holds"] == 1, c
    ages = list(stage.setpoint_ages)
    assert np.allclose(ages, [0.05, 0.1, 0.15]), ages
    assert age_counters(ages) == {"setpoint_age_p50_us": 100000, "setpoint_age_p99_us": 149000}
