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

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

import se3
from robots.description import TCP_OFFSET_TOOL
from services.identifier.config import IdentifierConfig
from services.identifier.fit import block_count, correlation_time, fit_line
from services.identifier.screw_params import t_quantile
from services.identifier.unwrap import AnchorPlan, unwrapped_lambdas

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
    robot and fixture description (ModelMismatch.attachment_stiffness). None: no stated
    stiffness; the batch fit regresses the compliance from the data (`estimate_compliance`,
    unless `base` turns it off).
    """
    cfg = base or IdentifierConfig()
    o = tuple(-float(c) for c in TCP_OFFSET_TOOL)
    return replace(
        cfg,
        grasp_stiffness=None if stiffness is None else (float(stiffness[0]),
                                                        float(stiffness[1])),
        wrench_origin_in_tcp=(o[0], o[1], o[2]),
    )


# --- compliance estimated from the data (no stated stiffness) ------------------------------
#
# The grasp's deflection is -C w (module docstring). Fit the line to the poses as measured,
# then regress the deviation from the fitted motion on the wrench: the residuals
# r(c) of the line fitted to the poses corrected with a compliance c = (c_t [m/N],
# c_r [rad/(N m)]) are linear in c, r(c) = r(0) + J c, where J is the part of the deflection
# the line cannot absorb (the line is refitted for every c: the Frisch-Waugh-Lovell regression
# of the deviation on the wrench with the line's parameters free). A moment that grows
# linearly with a door's angle deflects the tool along a screw, which the line absorbs
# exactly (a pitch); what identifies c is the rest of the wrench: its variation that is not
# proportional to the travel (sensor noise, the operator's push changing, pauses). The
# estimate is c_hat = -(J^T W J)^-1 J^T W r(0), its covariance the block sandwich of fit.py
# (contiguous blocks of the residuals' correlation length, G - 1 dof). A component is applied
# only when it is significantly positive (one-sided t, `significance`); the pitch it leaves
# undetermined, t sigma_h with sigma_h^2 = g^T Cov(c) g (g = dh/dc), plus the pitch of an
# estimate not applied, is the floor the pitch test must clear (classify.py, check 5).


@dataclass(frozen=True)
class ComplianceEstimate:
    """Grasp compliance regressed from the deviation from the fitted motion on the wrench."""

    fitted: tuple[float, float]  # (c_t [m/N], c_r [rad/(N m)]) least-squares estimate
    sigma: tuple[float, float]  # their standard errors (block sandwich)
    applied: tuple[float, float]  # the compliance the poses are corrected with (0: not
    #   significantly positive)
    pitch_gradient: tuple[float, float]  # dh/dc [m/rad per (m/N), per (rad/(N m))]
    pitch_removed: float  # [m/rad] h(poses as measured) - h(corrected)
    pitch_floor: float  # [m/rad] the pitch the compliance leaves undetermined (floor_C)
    dof: int  # blocks - 1

    @property
    def stiffness(self) -> tuple[float | None, float | None]:
        """The applied compliance as stiffness [N/m, N m/rad] (None where not applied)."""
        return (None if self.applied[0] <= 0 else 1.0 / self.applied[0],
                None if self.applied[1] <= 0 else 1.0 / self.applied[1])

    def describe(self) -> str:
        """The estimate in words (for the estimate's reason)."""
        parts = []
        for c_hat, s, c, unit in ((self.fitted[0], self.sigma[0], self.applied[0], "N/m"),
                                  (self.fitted[1], self.sigma[1], self.applied[1], "N m/rad")):
            if c > 0:
                parts.append(f"{1.0 / c:.3g} {unit} (compliance {c_hat:.3g} +- {s:.2g})")
            else:
                parts.append(f"none in {unit} (compliance {c_hat:.3g} +- {s:.2g}, "
                             "not significant)")
        return (f"grasp compliance from the data: {'; '.join(parts)}; it removed "
                f"{self.pitch_removed * 1e3:.3f} mm/rad and leaves "
                f"{self.pitch_floor * 1e3:.3f} mm/rad undetermined")


def corrected_poses(poses: Array, wrenches: Array, compliance: tuple[float, float],
                    origin_in_tcp: tuple[float, float, float]) -> Array:
    """T_tcp exp(C w_tcp) for a compliance (c_t, c_r) (isotropic, at the TCP)."""
    w = wrench_at_tcp(wrenches, origin_in_tcp)
    twist = np.concatenate([w[..., :3] * compliance[0], w[..., 3:] * compliance[1]], axis=-1)
    return np.asarray(poses @ se3.exp(twist), dtype=np.float64)


PROBE_DEFLECTION = 1e-4  # [m, rad] rms deflection of the finite-difference probes of J


def _line_residual(lam: Array, w: Array, rho: float) -> tuple[Array, float]:
    """(rho-scaled residuals (n, 6) of the weighted line fit, fitted pitch [m/rad])."""
    fit = fit_line(lam, w, rho, with_covariance=False)
    scale = np.concatenate([np.full(3, 1.0 / rho), np.ones(3)])
    zc = (lam - fit.lambda_bar) * scale
    r = zc - np.outer(fit.alpha, fit.basis[0])
    xi, eta = fit.line[3:], fit.line[:3]
    n2 = float(xi @ xi)
    return r, (float(xi @ eta) / n2 if n2 > 1e-300 else 0.0)


def estimate_compliance(
    T_ref: Array,
    poses: Array,
    wrenches: Array,
    plan: AnchorPlan,
    indices: NDArray[np.int64],
    weights: Array,
    config: IdentifierConfig,
) -> ComplianceEstimate | None:
    """The grasp compliance regressed from poses[indices] and their wrenches (see above).

    weights: eq. 7's over the selected samples. None when the wrench does not vary (no F/T
    sensor: zeros) or the regression is degenerate.
    """
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    wt = wrench_at_tcp(wrenches[indices], config.wrench_origin_in_tcp)
    rms_f = float(np.sqrt(w @ np.sum(wt[:, :3] ** 2, axis=1)))
    rms_n = float(np.sqrt(w @ np.sum(wt[:, 3:] ** 2, axis=1)))
    if not (rms_f > 1e-9 and rms_n > 1e-9):
        return None
    steps = (PROBE_DEFLECTION / rms_f, PROBE_DEFLECTION / rms_n)
    sel = poses[indices]
    k = np.arange(len(indices), dtype=np.int64)
    sub_plan = AnchorPlan(plan.anchors, plan.segment[indices])

    def residual(c: tuple[float, float]) -> tuple[Array, float]:
        Q = corrected_poses(sel, wrenches[indices], c, config.wrench_origin_in_tcp)
        return _line_residual(unwrapped_lambdas(T_ref, Q, sub_plan, k), w, config.rho)

    r0, h0 = residual((0.0, 0.0))
    rt, ht = residual((steps[0], 0.0))
    rr, hr = residual((0.0, steps[1]))
    J = np.stack([(rt - r0) / steps[0], (rr - r0) / steps[1]], axis=2)  # (n, 6, 2)
    A = np.einsum("i,ijk,ijl->kl", w, J, J)
    if not np.all(np.isfinite(A)) or np.linalg.cond(A) > 1e12:
        return None
    A_inv = np.linalg.inv(A)
    c_hat = -A_inv @ np.einsum("i,ijk,ij->k", w, J, r0)
    r_hat = r0 + J @ c_hat
    scores = w[:, None] * np.einsum("ijk,ij->ik", J, r_hat)  # (n, 2), sum = 0
    g = block_count(len(k), correlation_time(r_hat), config.block_factor, config.min_blocks)
    edges = np.round(np.linspace(0, len(k), g + 1)).astype(np.int64)[:-1]
    sums = np.add.reduceat(scores, edges, axis=0)
    cov = A_inv @ (g / (g - 1.0) * sums.T @ sums) @ A_inv
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    crit = t_quantile(1.0 - 2.0 * config.significance, g - 1)  # one-sided at `significance`
    applied = np.where(c_hat > crit * sigma, c_hat, 0.0)
    grad = np.array([(ht - h0) / steps[0], (hr - h0) / steps[1]])
    removed = float(grad @ applied)
    t_crit = t_quantile(1.0 - config.significance, g - 1)
    floor = t_crit * float(np.sqrt(max(grad @ cov @ grad, 0.0))) + abs(
        float(grad @ (np.clip(c_hat, 0.0, None) - applied)))
    return ComplianceEstimate(
        fitted=(float(c_hat[0]), float(c_hat[1])),
        sigma=(float(sigma[0]), float(sigma[1])),
        applied=(float(applied[0]), float(applied[1])),
        pitch_gradient=(float(grad[0]), float(grad[1])),
        pitch_removed=removed,
        pitch_floor=floor,
        dof=g - 1,
    )
