"""Grasp-compliance correction: the pose of the grasped object from the TCP pose and the wrench.

A real grasp is not rigid. The handle is held through springs at the grasp point (the TCP):
translational stiffness k_t [N/m] and rotational k_r [N m/rad], isotropic (the simulator's
`GraspCompliance`, a gripper's data sheet). The measured wrench w (what the environment exerts
on the tool, docs/architecture.md) is the springs' reaction, so the tool sits displaced from the
handle by the body twist (v, omega) at the TCP

    delta = -C w_tcp,   C = diag(1/k_t x3, 1/k_r x3),   T_tcp = T_object exp(delta),

and the object's pose is  T_object = T_tcp exp(C w_tcp)  (first order in the deflection).
w_tcp is the wrench moved from the F/T sensor's origin to the TCP (n_tcp = n + o x f, o = the
sensor origin in the TCP frame, axes parallel).

Why it matters: while a door turns, the moment through the grasp changes with the angle, so
the tool tilts by an amount that grows with the angle (Table I door r = 30 cm: 0.73 N m over
52 deg on 300 N m/rad); over an arc that is almost exactly a screw pitch (fake h ~ r x tilt
rate, -0.44 mm/rad there) and no resampling of residuals can see it. In the simulated Table I
runs the TCP's deviation from the fixture's rigid path equals -C dw with slopes 0.96-1.01 and
correlation >= 0.98 per component (revolute_r30).

The correction is only as good as the stated stiffness; classify.py turns the pitch the
correction removed, times the stated relative uncertainty of the stiffness, into a floor on
the smallest pitch the data can call helical.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

import se3
from robots.description import TCP_OFFSET_TOOL
from services.identifier.config import IdentifierConfig

Array = NDArray[np.float64]


def wrench_at_tcp(wrenches: Array, origin_in_tcp: tuple[float, float, float]) -> Array:
    """(n, 6) wrenches (f, n) moved from the sensor origin `origin_in_tcp` to the TCP."""
    W = np.asarray(wrenches, dtype=np.float64)
    o = np.asarray(origin_in_tcp, dtype=np.float64)
    if not np.any(o):
        return W
    out = W.copy()
    out[..., 3:] += np.cross(o, W[..., :3])
    return out


def compliance_twists(wrenches: Array, config: IdentifierConfig) -> Array:
    """C w_tcp (n, 6): minus the grasp deflection, body frame of the TCP (v [m], omega [rad])."""
    assert config.grasp_stiffness is not None
    kt, kr = config.grasp_stiffness
    w = wrench_at_tcp(wrenches, config.wrench_origin_in_tcp)
    return np.concatenate([w[..., :3] / kt, w[..., 3:] / kr], axis=-1)


def object_poses(poses: Array, wrenches: Array, config: IdentifierConfig) -> Array:
    """T_object = T_tcp exp(C w_tcp) for stacks (n, 4, 4), (n, 6), or one pose and wrench."""
    return np.asarray(poses @ se3.exp(compliance_twists(wrenches, config)), dtype=np.float64)


def grasp_config(
    stiffness: tuple[float, float] | None, base: IdentifierConfig | None = None
) -> IdentifierConfig:
    """`base` (default IdentifierConfig()) with the stated grasp stiffness [N/m, N m/rad] and
    the Indy7-class wrist's F/T sensor origin (robots.description: 0.13 m behind the TCP).

    The one place the experiments and the demo build the identifier's grasp model from the
    robot and fixture description (ModelMismatch.attachment_stiffness). None: rigid grasp.
    """
    cfg = base or IdentifierConfig()
    if stiffness is None:
        return replace(cfg, grasp_stiffness=None)
    origin = tuple(-float(c) for c in TCP_OFFSET_TOOL)
    return replace(
        cfg,
        grasp_stiffness=(float(stiffness[0]), float(stiffness[1])),
        wrench_origin_in_tcp=(origin[0], origin[1], origin[2]),
    )
