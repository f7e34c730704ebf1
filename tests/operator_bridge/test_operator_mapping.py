"""Clutch mapping core: oracles from scipy rotations and hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.operator_bridge.mapping import (
    Anchor,
    ClutchMapper,
    MappingConfig,
    MappingError,
    ModeRequest,
    device_pose_for_tcp,
    map_device_to_tcp,
)
from services.operator_bridge.protocol import Buttons, DeviceFrame


def pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def frame_of(T: np.ndarray, seq: int, t: float, **buttons: bool) -> DeviceFrame:
    q = Rotation.from_matrix(T[:3, :3]).as_quat()  # scipy: (x, y, z, w)
    p = T[:3, 3]
    return DeviceFrame(
        seq, t, (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]), Buttons(**buttons)
    )


RZ90 = Rotation.from_euler("z", 90, degrees=True).as_matrix()
T_TCP = pose(Rotation.from_euler("x", 180, degrees=True).as_matrix(), (0.5, 0.1, 0.4))


def test_position_rotated_into_base_and_scaled() -> None:
    cfg = MappingConfig(R_base_device=RZ90, position_scale=0.5)
    anchor = Anchor(pose(np.eye(3), (1.0, 2.0, 3.0)), T_TCP)
    T = map_device_to_tcp(pose(np.eye(3), (1.2, 2.0, 3.0)), anchor, cfg)
    # device +x 0.2 m -> base +y (Rz90 x = y), scaled by 0.5 -> +0.1 m; orientation kept
    np.testing.assert_allclose(T[:3, 3], T_TCP[:3, 3] + [0.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], T_TCP[:3, :3], atol=1e-15)


def test_rotation_about_device_axis_turns_tool_about_mapped_base_axis() -> None:
    rng = np.random.default_rng(5)
    R_bd = Rotation.random(random_state=rng).as_matrix()
    R_d0 = Rotation.random(random_state=rng).as_matrix()
    axis_dev = np.array([0.0, 0.0, 1.0])
    theta = 0.7
    R_d = Rotation.from_rotvec(theta * axis_dev).as_matrix() @ R_d0
    cfg = MappingConfig(R_base_device=R_bd)
    anchor = Anchor(pose(R_d0, (0, 0, 0)), T_TCP)
    T = map_device_to_tcp(pose(R_d, (0, 0, 0)), anchor, cfg)
    expected = Rotation.from_rotvec(theta * (R_bd @ axis_dev)).as_matrix() @ T_TCP[:3, :3]
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], T_TCP[:3, 3], atol=1e-15)  # rotates about the TCP


def test_rotation_about_controller_own_axis_uses_R_dev0T_R_dev() -> None:
    """The delta R_d0^T R_d (controller frame) is applied about R_bd R_d0 e_axis in base."""
    rng = np.random.default_rng(6)
    R_bd = Rotation.random(random_state=rng).as_matrix()
    R_d0 = Rotation.random(random_state=rng).as_matrix()
    body_delta = Rotation.from_rotvec([0.4, 0.0, 0.0]).as_matrix()  # about controller x
    R_d = R_d0 @ body_delta
    cfg = MappingConfig(R_base_device=R_bd)
    T = map_device_to_tcp(pose(R_d, (0, 0, 0)), Anchor(pose(R_d0, (0, 0, 0)), T_TCP), cfg)
    axis_base = R_bd @ R_d0 @ np.array([1.0, 0.0, 0.0])
    expected = Rotation.from_rotvec(0.4 * axis_base).as_matrix() @ T_TCP[:3, :3]
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)


def test_rotation_scale_scales_the_angle_not_the_axis() -> None:
    cfg = MappingConfig(rotation_scale=0.5)
    axis = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    R_d = Rotation.from_rotvec(1.2 * axis).as_matrix()
    T = map_device_to_tcp(pose(R_d, (0, 0, 0)), Anchor(np.eye(4), T_TCP), cfg)
    expected = Rotation.from_rotvec(0.6 * axis).as_matrix() @ T_TCP[:3, :3]
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-12)


@pytest.mark.parametrize("k", [1.0, 0.5, 2.0])
def test_device_pose_for_tcp_inverts_the_mapping(k: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        cfg = MappingConfig(
            R_base_device=Rotation.random(random_state=rng).as_matrix(),
            position_scale=float(rng.uniform(0.2, 3.0)),
            rotation_scale=k,
        )
        anchor = Anchor(
            pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)),
            pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)),
        )
        small = Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix()
        T_dev = pose(small @ anchor.T_device_ctrl0[:3, :3], rng.normal(size=3))
        T_cmd = map_device_to_tcp(T_dev, anchor, cfg)
        np.testing.assert_allclose(device_pose_for_tcp(T_cmd, anchor, cfg), T_dev, atol=1e-10)


def test_config_rejects_bad_values() -> None:
    with pytest.raises(MappingError, match="R_base_device"):
        MappingConfig(R_base_device=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(MappingError, match="position_scale"):
        MappingConfig(position_scale=0.0)
    with pytest.raises(MappingError, match="stale_after"):
        MappingConfig(stale_after=float("nan"))


def shifted(T: np.ndarray, dp) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += dp
    return out


def test_dead_man_freezes_and_re_press_re_anchors_without_jump() -> None:
    m = ClutchMapper(MappingConfig())
    m.update_tcp_pose(T_TCP, 0.0)
    dev0 = pose(np.eye(3), (0.0, 0.0, 1.0))
    c = m.on_frame(frame_of(dev0, 0, 0.0, enable=True), 0.0)
    assert c is not None and c.engaged and not c.stale
    np.testing.assert_allclose(c.T_base_tcp, T_TCP)
    c = m.on_frame(frame_of(shifted(dev0, (0.1, 0, 0)), 1, 0.02, enable=True), 0.02)
    assert c is not None
    np.testing.assert_allclose(c.T_base_tcp[:3, 3], T_TCP[:3, 3] + (0.1, 0, 0))
    frozen = c.T_base_tcp
    # release: frozen while the hand wanders
    for i, dx in enumerate((0.2, 0.5, -0.3)):
        c = m.on_frame(frame_of(shifted(dev0, (dx, 0, 0)), 2 + i, 0.04 + 0.02 * i), 0.04)
        assert c is not None and not c.engaged
        np.testing.assert_array_equal(c.T_base_tcp, frozen)
    # the robot meanwhile sits a bit off the command; re-press anchors on the robot's pose
    T_robot = shifted(frozen, (0.0, 0.01, 0.0))
    m.update_tcp_pose(T_robot, 0.1)
    hand = shifted(dev0, (-0.3, 0, 0))
    c = m.on_frame(frame_of(hand, 10, 0.1, enable=True), 0.1)
    assert c is not None and c.engaged
    np.testing.assert_allclose(c.T_base_tcp, T_robot, atol=1e-12)
    c = m.on_frame(frame_of(shifted(hand, (0, 0, 0.05)), 11, 0.12, enable=True), 0.12)
    assert c is not None
    np.testing.assert_allclose(c.T_base_tcp[:3, 3], T_robot[:3, 3] + (0, 0, 0.05), atol=1e-12)
    assert m.clutch_ins == 2


def test_clutch_decouples_and_re_anchors() -> None:
    m = ClutchMapper(MappingConfig(position_scale=2.0))
    m.update_tcp_pose(T_TCP, 0.0)
    dev0 = np.eye(4)
    m.on_frame(frame_of(dev0, 0, 0.0, enable=True), 0.0)
    c = m.on_frame(frame_of(shifted(dev0, (0, 0.1, 0)), 1, 0.02, enable=True), 0.02)
    assert c is not None
    held = c.T_base_tcp
    m.update_tcp_pose(held, 0.03)  # robot followed exactly
    c = m.on_frame(frame_of(shifted(dev0, (0, -0.4, 0)), 2, 0.04, enable=True, clutch=True), 0.04)
    assert c is not None and not c.engaged
    np.testing.assert_array_equal(c.T_base_tcp, held)
    c = m.on_frame(frame_of(shifted(dev0, (0, -0.4, 0)), 3, 0.06, enable=True), 0.06)
    assert c is not None and c.engaged
    np.testing.assert_allclose(c.T_base_tcp, held, atol=1e-12)
    c = m.on_frame(frame_of(shifted(dev0, (0, -0.3, 0)), 4, 0.08, enable=True), 0.08)
    assert c is not None
    np.testing.assert_allclose(c.T_base_tcp[:3, 3], held[:3, 3] + (0, 0.2, 0), atol=1e-12)


def test_stale_after_silence_then_fresh_frames_re_anchor() -> None:
    m = ClutchMapper(MappingConfig(stale_after=0.2))
    m.update_tcp_pose(T_TCP, 0.0)
    dev0 = np.eye(4)
    assert m.poll(0.0) is None  # nothing ever received: nothing to say
    m.on_frame(frame_of(dev0, 0, 0.0, enable=True), 0.0)
    c = m.on_frame(frame_of(shifted(dev0, (0.05, 0, 0)), 1, 0.02, enable=True), 0.02)
    assert c is not None
    last = c.T_base_tcp
    assert m.poll(0.22) is None  # exactly stale_after: still fresh
    s = m.poll(0.2201)
    assert s is not None and s.stale and not s.engaged and s.device_seq == 1
    np.testing.assert_array_equal(s.T_base_tcp, last)
    s2 = m.poll(0.5)
    assert s2 is not None and s2.stale and s2.seq > s.seq
    # frames resume with the hand elsewhere: re-anchored on the measured TCP pose, no jump
    m.update_tcp_pose(last, 0.55)
    c = m.on_frame(frame_of(shifted(dev0, (0.3, 0, 0)), 2, 0.6, enable=True), 0.6)
    assert c is not None and c.engaged and not c.stale
    np.testing.assert_allclose(c.T_base_tcp, last, atol=1e-12)


def test_no_command_without_tcp_pose_and_old_tcp_pose_refuses_anchor() -> None:
    m = ClutchMapper(MappingConfig(tcp_pose_max_age=0.5))
    assert m.on_frame(frame_of(np.eye(4), 0, 0.0, enable=True), 0.0) is None
    assert m.frames_without_tcp_pose == 1
    m.update_tcp_pose(T_TCP, 0.0)
    c = m.on_frame(frame_of(np.eye(4), 1, 1.0, enable=True), 1.0)  # TCP pose 1 s old
    assert c is not None and not c.engaged and m.anchors_refused == 2  # both frames
    np.testing.assert_array_equal(c.T_base_tcp, T_TCP)
    m.update_tcp_pose(T_TCP, 1.0)
    c = m.on_frame(frame_of(shifted(np.eye(4), (0.1, 0, 0)), 2, 1.02, enable=True), 1.02)
    assert c is not None and c.engaged


def test_mode_requests_on_rising_edges_only() -> None:
    m = ClutchMapper(MappingConfig())
    m.update_tcp_pose(T_TCP, 0.0)
    seq = iter(range(100))

    def step(**b: bool):
        i = next(seq)
        c = m.on_frame(frame_of(np.eye(4), i, 0.02 * i, **b), 0.02 * i)
        assert c is not None
        return c

    assert step(identify=True).mode_requests == ()  # held at connect: not a press
    assert step().mode_requests == ()
    c = step(identify=True)
    assert c.mode_requests == (ModeRequest.IDENTIFY_START,) and c.identifying
    assert step(identify=True).mode_requests == ()  # still held
    step()
    c = step(identify=True, constrain=True)
    assert c.mode_requests == (ModeRequest.IDENTIFY_STOP, ModeRequest.CONSTRAINED)
    assert not c.identifying and c.constrained
    step()
    assert step(constrain=True).mode_requests == (ModeRequest.UNCONSTRAINED,)


def test_disconnect_emits_stale_hold_with_buttons_released() -> None:
    m = ClutchMapper(MappingConfig())
    assert m.disconnect(0.0) is None
    m.update_tcp_pose(T_TCP, 0.0)
    m.on_frame(frame_of(np.eye(4), 0, 0.0, enable=True), 0.0)
    c = m.disconnect(0.1)
    assert c is not None and c.stale and not c.engaged and c.buttons == Buttons()
    again = m.poll(0.12)  # no client: stale holds continue (a heartbeat), buttons released
    assert again is not None and again.stale and again.buttons == Buttons()
    np.testing.assert_array_equal(again.T_base_tcp, c.T_base_tcp)
    c2 = m.on_frame(frame_of(np.eye(4), 0, 0.0, enable=True), 0.2)  # a new client, seq 0
    assert c2 is not None and c2.engaged and not c2.stale
    assert m.poll(0.21) is None


def test_a_trip_drops_the_clutch_until_re_enable_then_re_anchors_at_the_robot() -> None:
    """Enable held throughout: a trip disengages (frozen command, `tripped`), the hand moves
    on while the robot is stopped, and after `resume_after_trip` the next frame clutches in
    at the robot's measured pose: the command does not jump to where the hand went."""
    m = ClutchMapper(MappingConfig())
    m.update_tcp_pose(T_TCP, 0.0)
    dev0 = pose(np.eye(3), (0.0, 0.0, 1.0))
    m.on_frame(frame_of(dev0, 0, 0.0, enable=True), 0.0)
    c = m.on_frame(frame_of(shifted(dev0, (0.1, 0, 0)), 1, 0.02, enable=True), 0.02)
    assert c is not None and c.engaged and not c.tripped
    frozen = c.T_base_tcp
    m.drop_clutch()
    m.drop_clutch()  # the same trip reported twice counts once
    assert m.tripped and m.clutch_drops == 1
    for i in range(5):  # the hand keeps moving, enable held: nothing follows it
        c = m.on_frame(frame_of(shifted(dev0, (0.1 + 0.05 * i, 0, 0)), 2 + i, 0.04 + 0.02 * i,
                                enable=True), 0.04 + 0.02 * i)
        assert c is not None and c.tripped and not c.engaged and c.buttons.enable
        np.testing.assert_array_equal(c.T_base_tcp, frozen)
    T_robot = shifted(T_TCP, (0.0, 0.0, -0.01))  # where safe hold left the arm
    m.update_tcp_pose(T_robot, 0.2)
    m.resume_after_trip()
    hand = shifted(dev0, (0.4, 0, 0))
    c = m.on_frame(frame_of(hand, 20, 0.2, enable=True), 0.2)
    assert c is not None and c.engaged and not c.tripped
    np.testing.assert_allclose(c.T_base_tcp, T_robot, atol=1e-12)  # not frozen + 0.3 m
    c = m.on_frame(frame_of(shifted(hand, (0.02, 0, 0)), 21, 0.22, enable=True), 0.22)
    assert c is not None
    np.testing.assert_allclose(c.T_base_tcp[:3, 3], T_robot[:3, 3] + (0.02, 0, 0), atol=1e-12)
    assert m.clutch_ins == 2


def test_a_fresh_enable_press_after_a_trip_re_engages_at_the_robot() -> None:
    """The operator's way out of a trip (the press that asks for the re-enable): release,
    press -> clutch-in at the measured pose, even if no re_enabled event was seen."""
    m = ClutchMapper(MappingConfig())
    m.update_tcp_pose(T_TCP, 0.0)
    dev0 = np.eye(4)
    m.on_frame(frame_of(dev0, 0, 0.0, enable=True), 0.0)
    m.drop_clutch()
    c = m.on_frame(frame_of(shifted(dev0, (0, 0.2, 0)), 1, 0.02, enable=True), 0.02)
    assert c is not None and c.tripped and not c.engaged
    c = m.on_frame(frame_of(shifted(dev0, (0, 0.3, 0)), 2, 0.04), 0.04)  # released
    assert c is not None and c.tripped and not c.engaged
    T_robot = shifted(T_TCP, (0.005, 0.0, 0.0))
    m.update_tcp_pose(T_robot, 0.05)
    c = m.on_frame(frame_of(shifted(dev0, (0, 0.3, 0)), 3, 0.06, enable=True), 0.06)
    assert c is not None and c.engaged and not c.tripped
    np.testing.assert_allclose(c.T_base_tcp, T_robot, atol=1e-12)
