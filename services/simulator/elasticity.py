"""Harmonic-drive joint elasticity: a two-mass joint (motor rotor, spring-damper, link) in the
MuJoCo plant.

Each arm joint becomes a rotor and a link coupled by the flex spline's torsional spring k and
damper d (the reduced elastic-joint model of robotics texts, Spong's assumption: the rotor's
kinetic energy is that of its own spin about its axis, its mass is part of the link before):

    J_m θ̈ + k (θ - q) + d (θ̇ - q̇) = τ - friction(θ̇)      (motor side, the torque acts here)
    M(q) q̈ + c(q, q̇) + g(q)        = k (θ - q) + d (θ̇ - q̇) + J(q)ᵀ w   (link side)

Realised in MuJoCo the direct way:

- a **rotor** body per axis (``rotor0..5``, a child of the world with no geometry, its hinge
  ``rotor_joint0..5``), whose inertia about the hinge is the reflected rotor inertia J_m,
  held as the joint's ``armature`` (MuJoCo's rotor-inertia term). The link joint keeps no
  armature: the rotor inertia is on the motor side now;
- a **fixed tendon** ``flexspline0..5`` of length L = θ - q with ``stiffness`` k, ``damping``
  d and spring length 0: MuJoCo's passive tendon force -k L - d L̇ acts on θ with coefficient
  +1 and on q with -1, the spring-damper between the two. Its damping is integrated
  implicitly by ``implicitfast`` like joint damping; the spring is explicit, so the plant
  checks ω·dt against :data:`MAX_OMEGA_DT` at the start configuration;
- the **motor actuators** ``motor0..5`` drive the rotor joints; the joint friction
  (viscous, Coulomb, Stribeck) sits on the rotor joints (the gear's friction is in front of
  the flex spline's compliance); the **encoders** (the joint state q, dq the controller
  sees) read the rotor joints, the link side is ``Simulator.link_state()``.

The nominal model of the controllers stays rigid, with the armature on the joint: the
rigid-joint approximation of this plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import mujoco
import numpy as np

from robots.description import ARMATURE, JOINT_NAMES

Vec6 = tuple[float, float, float, float, float, float]
ROTOR_INERTIA = cast(Vec6, tuple(ARMATURE))  # [kg m^2] the description's reflected inertia

ROTOR_BODY = "rotor{}"
ROTOR_JOINT = "rotor_joint{}"
FLEXSPLINE_TENDON = "flexspline{}"
ROTOR_BODY_INERTIA = 1e-6  # [kg m^2] of the rotor body itself (the armature carries J_m)
ROTOR_BODY_MASS = 1e-3  # [kg] (its COM on the hinge axis: no gravity torque)
# The spring is explicit: MuJoCo's semi-implicit Euler step is stable for ω·dt < 2 and
# realises the frequency (2/dt) asin(ω dt / 2), 4.3 % high at ω·dt = 1. The wrist's light
# link (J_l ~ 1e-3 kg m^2) puts its mode near 2.8e3 rad/s: ω·dt = 0.7 at 0.25 ms.
MAX_OMEGA_DT = 1.0

# Stated assumptions (not tuned to any result):
# - stiffness: harmonic drives of an arm of 7-10 kg payload (flex spline + bearing, the whole
#   joint's torsional stiffness): 1e4-1e5 N m/rad; the larger drives of the shoulder joints
#   (250 N m limit) at 4e4, the elbow (120 N m) at 2e4, the wrist (40 N m) at 1e4 N m/rad;
# - rotor inertia: the description's armature (reflected rotor inertia, 0.08-0.4 kg m^2);
# - damping: structural damping of the flex spline, damping ratio 0.05 of the joint's
#   locked-link mode, d = 2 ζ sqrt(k J_m).
HARMONIC_DRIVE_STIFFNESS: Vec6 = (4.0e4, 4.0e4, 2.0e4, 1.0e4, 1.0e4, 1.0e4)  # [N m/rad]
HARMONIC_DRIVE_ZETA = 0.05


@dataclass(frozen=True)
class JointElasticity:
    """Per joint: torsional stiffness k [N m/rad], damping d [N m s/rad] of the flex spline,
    and the reflected rotor inertia J_m [kg m^2] on the motor side."""

    stiffness: Vec6
    damping: Vec6
    rotor_inertia: Vec6 = ROTOR_INERTIA

    def __post_init__(self) -> None:
        for label, v, positive in (("stiffness", self.stiffness, True),
                                   ("damping", self.damping, False),
                                   ("rotor_inertia", self.rotor_inertia, True)):
            a = np.asarray(v, dtype=float)
            if a.shape != (6,) or not np.isfinite(a).all() or (a <= 0 if positive else a < 0).any():
                raise ValueError(f"joint elasticity {label} must be 6 "
                                 f"{'positive' if positive else 'non-negative'} values, got {v}")

    def description(self) -> str:
        return (f"harmonic-drive joint elasticity: stiffness {list(self.stiffness)} N m/rad, "
                f"damping {list(self.damping)} N m s/rad, rotor inertia "
                f"{list(self.rotor_inertia)} kg m^2 on the motor side (torque, friction and "
                f"encoders on the motor side)")


def harmonic_drive(stiffness: Vec6 = HARMONIC_DRIVE_STIFFNESS,
                   zeta: float = HARMONIC_DRIVE_ZETA,
                   rotor_inertia: Vec6 = ROTOR_INERTIA) -> JointElasticity:
    """The stated harmonic-drive joints: ``stiffness``, d = 2 ζ sqrt(k J_m)."""
    if zeta < 0:
        raise ValueError(f"zeta must be >= 0, got {zeta}")
    d = cast(Vec6, tuple(round(2.0 * zeta * float(np.sqrt(k * j)), 9)
                         for k, j in zip(stiffness, rotor_inertia, strict=True)))
    return JointElasticity(stiffness, d, rotor_inertia)


HARMONIC_DRIVE = harmonic_drive()


def two_mass_frequency(k: float, j_motor: float, j_link: float) -> float:
    """The undamped two-mass resonance ω = sqrt(k (1/J_m + 1/J_l)) [rad/s]."""
    return float(np.sqrt(k * (1.0 / j_motor + 1.0 / j_link)))


def add_joint_elasticity(
    spec: mujoco.MjSpec,
    elasticity: JointElasticity,
    joint_damping: Vec6,
    joint_coulomb: Vec6,
    joints: tuple[int, ...] = tuple(range(len(JOINT_NAMES))),
) -> None:
    """Rotors, flex-spline tendons and motor-side friction for the arm joints ``joints``
    (indices into ``JOINT_NAMES``) in ``spec``.

    Call after every other body was added to the world: the rotor joints then come last in
    qpos, after the arm's and the fixture's. The motor actuators targeting those joints
    (``motor<k>``) are moved onto the rotor joints.
    """
    names = {JOINT_NAMES[k]: k for k in joints}
    for name, k in names.items():
        link = spec.joint(name)
        if link is None:
            raise KeyError(f"joint {name!r} not in the spec")
        link.armature = 0.0
        link.damping = [0.0, 0.0, 0.0]
        link.frictionloss = 0.0
        rotor = spec.worldbody.add_body(name=ROTOR_BODY.format(k))
        rotor.mass = ROTOR_BODY_MASS
        rotor.ipos = [0.0, 0.0, 0.0]
        rotor.inertia = [ROTOR_BODY_INERTIA] * 3
        rotor.explicitinertial = True
        rotor.add_joint(
            name=ROTOR_JOINT.format(k),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            armature=float(elasticity.rotor_inertia[k]),
            damping=[float(joint_damping[k]), 0.0, 0.0],
            frictionloss=float(joint_coulomb[k]),
        )
        tendon = spec.add_tendon(name=FLEXSPLINE_TENDON.format(k))
        tendon.stiffness = [float(elasticity.stiffness[k]), 0.0, 0.0]
        tendon.damping = [float(elasticity.damping[k]), 0.0, 0.0]
        tendon.springlength = [0.0, 0.0]
        tendon.wrap_joint(ROTOR_JOINT.format(k), 1.0)
        tendon.wrap_joint(name, -1.0)
    for act in spec.actuators:
        target = str(act.target)
        if target in names:
            act.target = ROTOR_JOINT.format(names[target])


def rotor_addresses(model: mujoco.MjModel, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """(qpos addresses, dof addresses) of the rotor joints 0..n-1 of a compiled plant."""
    ids = []
    for k in range(n):
        j = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ROTOR_JOINT.format(k)))
        if j < 0:
            raise KeyError(f"rotor joint {ROTOR_JOINT.format(k)!r} not in the plant")
        ids.append(j)
    return (np.array([model.jnt_qposadr[j] for j in ids]),
            np.array([model.jnt_dofadr[j] for j in ids]))


def check_explicit_spring(model: mujoco.MjModel, data: mujoco.MjData, link_dof: np.ndarray,
                          rotor_dof: np.ndarray, elasticity: JointElasticity) -> None:
    """Raise if a joint's two-mass ω · dt exceeds :data:`MAX_OMEGA_DT` at ``data``'s
    configuration (J_l: the link dof's diagonal of the mass matrix)."""
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    dt = float(model.opt.timestep)
    for k, (lq, rq) in enumerate(zip(link_dof, rotor_dof, strict=True)):
        w = two_mass_frequency(float(elasticity.stiffness[k]), float(M[rq, rq]), float(M[lq, lq]))
        if w * dt > MAX_OMEGA_DT:
            raise ValueError(
                f"joint {k}: the flex spline's two-mass resonance {w:.0f} rad/s times the "
                f"physics step {dt * 1e3:g} ms = {w * dt:.2f} > {MAX_OMEGA_DT} (the spring is "
                f"explicit in MuJoCo): use more physics substeps")
