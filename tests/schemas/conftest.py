"""Fixtures: valid sample messages of every type, built from a seeded generator."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import schemas as s

ROBOT = "indy7"


def _quat(rng: np.random.Generator) -> tuple[float, ...]:
    q = rng.normal(size=4)
    return tuple(float(c) for c in q / np.linalg.norm(q))


def _pose(rng: np.random.Generator) -> s.Pose:
    return s.Pose.from_pq(rng.uniform(-1, 1, 3), _quat(rng))


def _unit(rng: np.random.Generator, n: int) -> tuple[float, ...]:
    x = rng.normal(size=n)
    return tuple(float(c) for c in x / np.linalg.norm(x))


def _unit_line(rng: np.random.Generator, rho: float) -> tuple[float, ...]:
    """A random line direction (eta, xi) of unit norm in the metric W = diag(1/rho^2, 1)."""
    x = rng.normal(size=6)
    x /= np.linalg.norm(x)
    return tuple(float(c) for c in np.concatenate([rho * x[:3], x[3:]]))


def build_samples(seed: int = 7) -> dict[type[s.Message], s.Message]:
    """One valid message per type, with non-trivial (random, finite) values."""
    rng = np.random.default_rng(seed)

    def v(n: int) -> tuple[float, ...]:
        return tuple(float(x) for x in rng.normal(size=n))

    seq = int(rng.integers(0, 10**9))
    stamp = float(rng.uniform(0, 1e4))
    msgs: list[s.Message] = [
        s.JointState(seq=seq, stamp=stamp, q=v(6), dq=v(6), tau_measured=v(6),
                     status="safe_hold", sim_step=seq + 3),
        s.Wrench(seq=seq, stamp=stamp, force=v(3), torque=v(3), state_seq=seq),
        s.TcpState(seq=seq, stamp=stamp, pose=_pose(rng), twist=v(6), answers_state_seq=seq),
        s.TorqueCommand(seq=seq, stamp=stamp, tau=v(6), answers_state_seq=seq),
        s.OperatorCommand(
            seq=seq, stamp=stamp, pose=_pose(rng),
            buttons=s.Buttons(enable=True, clutch=False, identify=True, constrained=False),
            stale=False, device_seq=seq + 1,
        ),
        s.HapticFeedback(seq=seq, stamp=stamp, strength=0.75, duration_s=0.5,
                         reason="wrench_warning"),
        s.Setpoint(seq=seq, stamp=stamp, t0=_pose(rng), lambda_des=v(6), pose_des=_pose(rng),
                   constrained=True, alpha=float(rng.normal()), answers_command_seq=seq,
                   line=_unit_line(rng, 0.2), lambda_bar=v(6), rho=0.2),
        s.ConstraintEstimate(
            seq=seq, stamp=stamp, t0=_pose(rng), line=_unit_line(rng, 0.1), lambda_bar=v(6),
            rho=0.1, kind="helical", axis=_unit(rng, 3), point=v(3), pitch=0.03 / (2 * np.pi),
            radius=0.077,
            uncertainty=s.Uncertainty(axis_deg=1.5, radius_m=0.002, pitch_m_per_rad=0.0004),
            med=0.01, samples_used=100, singular_value_ratio=0.02,
        ),
        s.ControllerMode(seq=seq, stamp=stamp, mode="C4", enabled=True, requested_by="supervisor"),
        s.SafetyEvent(seq=seq, stamp=stamp, kind="protective_stop", source="controller",
                      detail="force above protective limit",
                      values={"force_norm_N": 51.5, "limit_N": 50.0}),
        s.SimGroundTruth(seq=seq, stamp=stamp, tcp_pose=_pose(rng),
                         fixture_q={"slide": 0.012, "hinge": -0.4}, realised_pitch=0.0046,
                         state_seq=seq),
        s.NodeStats(seq=seq, stamp=stamp, service="controller",
                    counters={"rejected.wrong_type": 2, "late_commands": 0}),
    ]
    return {type(m): m for m in msgs}


def key_of(msg: s.Message) -> str:
    """The key `msg` is published on (stats use the message's own service)."""
    service = getattr(msg, "service", None) if isinstance(msg, s.NodeStats) else None
    return s.key_for(type(msg), ROBOT, service)



@pytest.fixture(scope="session")
def samples() -> dict[type[s.Message], s.Message]:
    """One fixed valid message per type."""
    return build_samples()


@pytest.fixture(scope="session")
def make_samples() -> Callable[[int], dict[type[s.Message], s.Message]]:
    """`build_samples` itself, for tests that draw many seeds."""
    return build_samples


@pytest.fixture(scope="session")
def key_for_msg() -> Callable[[s.Message], str]:
    """`key_of`: the key a message is published on."""
    return key_of
