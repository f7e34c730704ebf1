"""Batch identification of a constraint from one demonstration (eqs. 1-2, 7-13).

Pipeline: lam_i = log(T0^-1 T_i) (unwrapped beyond 90 degrees, see unwrap.py), wrench
weights (eq. 7), weighted mean (eq. 9), weighted SVD in rho-scaled coordinates (eq. 8),
MED (eq. 13); with a stated grasp stiffness the poses are first corrected for the grasp's
deflection under the measured wrench (compliance.py); without one, with wrenches, the
compliance is regressed from the deviations of the first fit and the line refitted; then
T0 is moved onto the fitted path (se3.ConstraintLine.reanchored) and the fit repeated
(`refine_iterations`), so that noise on the first sample does not tilt the line; then screw
parameters (eqs. 10-11) with their uncertainty and the type decision (classify.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3
from services.identifier.classify import (
    compliance_floor,
    motion_gate,
    pitch_critical,
    pitch_test,
    prior_pitch_floor,
    prior_rotation_floor,
    rotation_test,
)
from services.identifier.compliance import (
    ComplianceEstimate,
    corrected_poses,
    estimate_compliance,
    object_poses,
)
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import (
    ConstraintEstimate,
    ConstraintKind,
    ScrewParameters,
    TypeEvidence,
)
from services.identifier.fit import LineFit, fit_line, line_pitch
from services.identifier.noise import (
    OUTLIER_ITERATIONS,
    estimate_noise,
    line_distances2,
    outlier_mask,
)
from services.identifier.positions import best_arc
from services.identifier.screw_params import screw_with_uncertainty
from services.identifier.unwrap import AnchorPlan, plan_anchors, unwrapped_lambdas
from services.identifier.weights import wrench_weights

Array = NDArray[np.float64]


class IdentificationError(ValueError):
    """The samples cannot be identified at all (too few, wrong shape, not finite)."""


def _check_poses(poses: ArrayLike, min_samples: int) -> Array:
    P = np.asarray(poses, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (4, 4):
        raise IdentificationError(f"poses must have shape (n, 4, 4), got {P.shape}")
    if len(P) < min_samples:
        raise IdentificationError(f"need at least {min_samples} samples, got {len(P)}")
    finite = np.all(np.isfinite(P), axis=(1, 2))
    if not np.all(finite):
        raise IdentificationError(f"pose of sample {int(np.argmin(finite))} is not finite")
    return P


def fit_samples(
    T_start: Array,
    poses: Array,
    wrenches: Array | None,
    plan: AnchorPlan,
    indices: NDArray[np.int64],
    config: IdentifierConfig,
    T_ref: Array | None = None,
    iterations: int | None = None,
) -> tuple[Array, LineFit, Array]:
    """Fit the line to poses[indices] (time order): (reference T0, fit, lam (N, 6)).

    lam is taken relative to T_ref (default T_start), which is first moved onto the path
    fitted to at most `config.refine_samples` evenly spaced samples, `iterations` times
    (default config.refine_iterations); then the line is fitted to all samples.
    """
    T_ref = T_start if T_ref is None else T_ref
    n_iter = config.refine_iterations if iterations is None else iterations
    if n_iter > 0:
        pick = np.unique(np.round(np.linspace(0, len(indices) - 1, min(
            len(indices), config.refine_samples))).astype(np.int64))
        sub = indices[pick]
        w_sub = _weights(wrenches, sub, config)
        for _ in range(n_iter):
            rough = fit_line(unwrapped_lambdas(T_ref, poses, plan, sub), w_sub, config.rho,
                             with_covariance=False)
            path = se3.ConstraintLine(T_ref, rough.line, rough.lambda_bar, config.rho)
            T_ref = path.reanchored(0.0).T0
    lam = unwrapped_lambdas(T_ref, poses, plan, indices)
    fit = fit_line(lam, _weights(wrenches, indices, config), config.rho,
                   config.block_factor, config.min_blocks)
    return T_ref, fit, lam


def removed_pitch(
    T_ref: Array,
    raw_poses: Array,
    wrenches: Array | None,
    plan: AnchorPlan,
    indices: NDArray[np.int64],
    fit: LineFit,
    config: IdentifierConfig,
) -> float | None:
    """h(measured TCP poses) - h(compliance-corrected poses) [m/rad], same reference and
    weights: the pitch the grasp-compliance correction removed (None without a correction)."""
    if config.grasp_stiffness is None or wrenches is None:
        return None
    lam = unwrapped_lambdas(T_ref, raw_poses, plan, indices)
    h_raw = line_pitch(lam, _weights(wrenches, indices, config), config.rho)
    xi, eta = fit.line[3:], fit.line[:3]
    n2 = float(xi @ xi)
    if not (np.isfinite(h_raw) and n2 > 1e-300):
        return None
    return h_raw - float(xi @ eta) / n2


def _weights(wrenches: Array | None, indices: NDArray[np.int64], c: IdentifierConfig) -> Array:
    """Eq. 7 over the selected samples."""
    selected = None if wrenches is None else wrenches[indices]
    return wrench_weights(selected, len(indices), c.force_floor, c.moment_floor)


def _snap(line: Array, kind: ConstraintKind, rho: float) -> Array:
    """The line of the decided kind: prismatic xi = 0, revolute h = 0; unit in W."""
    eta, xi = line[:3].copy(), line[3:].copy()
    if kind is ConstraintKind.PRISMATIC:
        xi[:] = 0.0
    elif kind is ConstraintKind.REVOLUTE:
        eta -= (xi @ eta) / (xi @ xi) * xi
    snapped = np.concatenate([eta, xi])
    return snapped / np.sqrt(snapped @ (se3.metric(rho) * snapped))


def estimate_from_fit(
    T_start: Array,
    T_ref: Array,
    fit: LineFit,
    lam: Array,
    config: IdentifierConfig,
    t_last: float | None = None,
    pitch_removed: float | None = None,
    compliance: ComplianceEstimate | None = None,
) -> ConstraintEstimate:
    """Screw parameters, uncertainty and type of a fitted line (classify.py's rule).

    pitch_removed: `removed_pitch` (grasp-compliance correction), for the pitch floor.
    compliance: the compliance estimated from the data (no stated stiffness); its
    undetermined pitch is the floor instead.
    """
    # Travel along the fitted line (projections, so bursts pushed off the path do not count).
    span = float(np.ptp(fit.alpha))
    extent_t = span * float(np.linalg.norm(fit.line[:3]))
    extent_r = span * float(np.linalg.norm(fit.line[3:]))
    gate = motion_gate(fit, extent_t, extent_r, config)
    rot = rotation_test(fit, config, extent_t)
    # Screw of the prismatic hypothesis unless rotating (or, degenerate, no translation at all).
    prismatic_screw = not rot.present and float(np.linalg.norm(fit.line[:3])) > 1e-12
    screw = screw_with_uncertainty(fit, T_ref, prismatic_screw, config.confidence)
    pt = None
    if gate.reason is not None:
        kind, reason = ConstraintKind.UNKNOWN, gate.reason
    elif prismatic_screw:
        kind = ConstraintKind.PRISMATIC
        rot_floor = prior_rotation_floor(extent_t, config)
        reason = (
            f"prismatic: rotation not significant (chi2 = {rot.chi2:.1f} "
            f"{'<=' if rot.chi2 <= rot.critical else '>'} {rot.critical:.1f}; "
            f"{np.rad2deg(rot.line_rotation):.2f} deg along the line "
            f"{'<' if rot.line_rotation < rot_floor else '>='} floor "
            f"{np.rad2deg(rot_floor):.2f} deg)"
        )
    else:
        assert screw.pitch is not None and screw.pitch_sigma is not None
        floor = (compliance_floor(pitch_removed, config) if compliance is None
                 else compliance.pitch_floor)
        pt = pitch_test(screw.pitch, screw.pitch_sigma, fit.dof, config, floor)
        kind = pt.kind
        reason = (
            f"{kind.value}: rotation significant (chi2 = {rot.chi2:.0f}); pitch "
            f"{screw.pitch * 1e3:.3f} mm/rad (sigma {screw.pitch_sigma * 1e3:.3f}), "
            f"|h|/sigma = {pt.z:.1f} {'>' if pt.z > pt.critical else '<='} "
            f"{pt.critical:.2f} (t, {fit.dof} dof: {fit.blocks} blocks, residual "
            f"autocorrelation time {fit.correlation_time:.1f} samples); |h| "
            f"{'>' if abs(screw.pitch) > pt.floor else '<='} floor {pt.floor * 1e3:.3f} mm/rad"
        )
        if compliance is not None:
            reason += f" ({compliance.describe()})"
        elif pitch_removed is not None:
            reason += (
                f" (grasp compliance removed {pitch_removed * 1e3:.3f} mm/rad, stiffness known "
                f"to {config.grasp_stiffness_uncertainty:.0%})"
            )
    unc = screw.uncertainty
    noisy = None
    if unc.axis_deg > config.max_axis_uncertainty:
        noisy = f"axis known to {unc.axis_deg:.1f} deg (limit {config.max_axis_uncertainty:.0f})"
    elif unc.pitch_m_per_rad is not None and unc.pitch_m_per_rad > (
        pitch_limit := max(config.max_pitch_uncertainty, 2.0 * prior_pitch_floor(config))
    ):
        noisy = (
            f"pitch known to +-{unc.pitch_m_per_rad * 1e3:.0f} mm/rad "
            f"(limit {pitch_limit * 1e3:.0f})"
        )
    if kind is not ConstraintKind.UNKNOWN and noisy is not None:
        reason = f"too noisy: {noisy} [{reason}]"
        kind = ConstraintKind.UNKNOWN
    body, base = screw.body, screw.base
    if kind is ConstraintKind.REVOLUTE:
        body = ScrewParameters(body.axis, body.point, 0.0, body.radius)
        base = ScrewParameters(base.axis, base.point, 0.0, base.radius)
    evidence = TypeEvidence(
        reason=reason,
        extent_translation=extent_t,
        extent_rotation=extent_r,
        f_motion=float(fit.f_ratios[0]),
        f_second=float(fit.f_ratios[1]),
        singular_value_ratio=fit.singular_value_ratio,
        rotation_chi2=rot.chi2,
        rotation_chi2_critical=rot.critical,
        line_rotation=rot.line_rotation,
        pitch_fit=screw.pitch,
        pitch_z=None if pt is None else pt.z,
        pitch_z_critical=pitch_critical(fit.dof, config),
        pitch_floor=None if pt is None else pt.floor,
        pitch_removed_by_compliance=None if pt is None else pitch_removed,
        grasp_compliance=None if compliance is None else compliance.applied,
    )
    line = fit.line if kind is ConstraintKind.UNKNOWN else _snap(fit.line, kind, config.rho)
    return ConstraintEstimate(
        kind=kind,
        T0=T_ref,
        T_start=T_start,
        line=line,
        line_fit=fit.line,
        lambda_bar=fit.lambda_bar,
        rho=config.rho,
        body=body,
        base=base,
        uncertainty=screw.uncertainty,
        med=fit.med,
        samples_used=len(lam),
        singular_values=fit.singular_values,
        evidence=evidence,
        t_last=t_last,
    )


def _medoid(poses: Array, count: int) -> int:
    """Index of the first `count` poses nearest (summed rotation angle and distance / rho) all
    the others: a start reference that is not itself a flip."""
    k = min(count, len(poses))
    R, p = poses[:k, :3, :3], poses[:k, :3, 3]
    cos = 0.5 * (np.einsum("aij,bij->ab", R, R) - 1.0)
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    dist = np.linalg.norm(p[:, None] - p[None], axis=2)
    return int(np.argmin(np.sum(ang, axis=1) + np.sum(dist, axis=1) / se3.DEFAULT_RHO))


def _with_position_geometry(
    e: ConstraintEstimate, poses: Array, config: IdentifierConfig
) -> ConstraintEstimate:
    """A rotating estimate whose axis point, radius (and pitch) come from the positions
    (positions.py, `best_arc`: the circle of the positions or the positions regressed on the
    angles the orientations measure, whichever determines the radius better). T0
    keeps its orientation and moves to the fitted position at its angle; the line and
    lambda_bar are rebuilt from that geometry (lambda_bar: the mean angle of the samples)."""
    if e.kind not in (ConstraintKind.REVOLUTE, ConstraintKind.HELICAL):
        return e
    R0 = e.T0[:3, :3]
    axis = R0 @ e.line[3:]
    axis = axis / np.linalg.norm(axis)
    rv = se3.so3_log(np.einsum("nij,kj->nik", poses[:, :3, :3], R0))  # R_i R0^T, base frame
    angles = rv @ axis
    helical = e.kind is ConstraintKind.HELICAL
    arm, source, s_circle, s_lever = best_arc(poses[:, :3, 3], angles, axis, helical,
                                              e.T0[:3, 3])
    pitch = arm.pitch if helical else 0.0
    T0 = e.T0.copy()
    T0[:3, 3] = arm.origin
    s_b = R0.T @ axis
    q_b = R0.T @ (arm.foot - arm.origin)
    eta = -np.cross(s_b, q_b) + pitch * s_b
    line = np.concatenate([eta, s_b])
    k = 1.0 / np.sqrt(line @ (se3.metric(e.rho) * line))
    line = line * k
    lambda_bar = float(np.mean(angles)) / k * line
    body = ScrewParameters(s_b, q_b, pitch, arm.radius)
    base = ScrewParameters(axis, arm.foot, pitch, arm.radius)
    reason = e.evidence.reason + (
        f"; point, radius{' and pitch' if helical else ''} from the {source} (radius "
        f"sigma: circle of the positions {s_circle * 1e3:.1f} mm, positions on the measured "
        f"angles {s_lever * 1e3:.1f} mm; rms {arm.rms * 1e3:.1f} mm; the se(3) line gave "
        f"{float(e.base.radius or 0) * 1e3:.1f} mm)"
    )
    evidence = replace(e.evidence, reason=reason)
    return replace(e, T0=T0, line=line, lambda_bar=lambda_bar, body=body, base=base,
                   evidence=evidence)


def identify(
    poses: ArrayLike,
    wrenches: ArrayLike | None = None,
    config: IdentifierConfig | None = None,
    T0: ArrayLike | None = None,
    t_last: float | None = None,
    has_orientation: bool = True,
) -> ConstraintEstimate:
    """Identify the constraint from all samples of a demonstration (time order).

    poses: (n, 4, 4) T_base_tcp; wrenches: (n, 6) (f [N], n [Nm]) or None (uniform weights);
    T0: start pose (default: the first sample). With `config.grasp_stiffness` and wrenches,
    the fit uses the grasped object's poses T_tcp exp(C w) (compliance.py). For tracked data
    (config.tracked_config): rho from the estimated noise, outliers rejected, geometry of a
    rotating joint from the positions, the sensor prior in the type rule (noise.py).
    has_orientation=False: position-only samples (their rotations are ignored; positions.py).
    """
    cfg = config or IdentifierConfig()
    P = _check_poses(poses, cfg.min_samples)
    F = None if wrenches is None else np.asarray(wrenches, dtype=np.float64)
    if F is not None and F.shape != (len(P), 6):
        raise IdentificationError(f"wrenches must have shape ({len(P)}, 6), got {F.shape}")
    noise = estimate_noise(P, has_orientation)
    if not has_orientation:
        from services.identifier.position_only import identify_positions

        return identify_positions(P, F, cfg, noise, t_last)
    if cfg.noise_metric and noise.rho is not None:
        cfg = replace(cfg, rho=noise.rho)
    T_start = P[0] if T0 is None else np.asarray(T0, dtype=np.float64)
    corrected = F is not None and cfg.grasp_stiffness is not None
    Q = object_poses(P, F, cfg) if corrected and F is not None else P
    first = _medoid(Q, 10) if cfg.reject_outliers and T0 is None else 0
    T_ref0 = Q[first] if (corrected or first) and T0 is None else T_start  # object's start pose
    plan = plan_anchors(
        T_ref0, Q, F, cfg.anchor_angle, cfg.anchor_window, cfg.force_floor, cfg.moment_floor
    )
    idx = np.arange(len(P), dtype=np.int64)
    T_ref, fit, lam = fit_samples(T_start, Q, F, plan, idx, cfg, T_ref=T_ref0)
    rejected = 0
    if cfg.reject_outliers:
        keep = np.ones(len(P), dtype=bool)
        for _ in range(OUTLIER_ITERATIONS):
            lam_all = lam if len(idx) == len(P) else unwrapped_lambdas(T_ref, Q, plan, np.arange(
                len(P), dtype=np.int64))
            new_keep = ~outlier_mask(line_distances2(lam_all, fit.line, fit.lambda_bar, cfg.rho))
            if np.array_equal(new_keep, keep) or new_keep.sum() < cfg.min_samples:
                break
            keep = new_keep
            idx = np.flatnonzero(keep).astype(np.int64)
            T_ref, fit, lam = fit_samples(T_start, Q, F, plan, idx, cfg, T_ref=T_ref)
        rejected = len(P) - len(idx)
    removed = removed_pitch(T_ref, P, F, plan, idx, fit, cfg) if corrected else None
    ce = None
    if F is not None and not corrected and cfg.estimate_compliance:
        ce = estimate_compliance(T_ref, Q, F, plan, idx, _weights(F, idx, cfg), cfg)
        if ce is not None and max(ce.applied) > 0:
            h_raw = fit.line[3:] @ fit.line[:3] / max(float(fit.line[3:] @ fit.line[3:]), 1e-300)
            Q = corrected_poses(P, F, ce.applied, cfg.wrench_origin_in_tcp)
            T_ref, fit, lam = fit_samples(T_start, Q, F, plan, idx, cfg, T_ref=T_ref)
            h_new = fit.line[3:] @ fit.line[:3] / max(float(fit.line[3:] @ fit.line[3:]), 1e-300)
            removed = float(h_raw - h_new)
        elif ce is not None:
            removed = 0.0
        if ce is not None:
            ce = replace(ce, pitch_removed=removed if removed is not None else 0.0)
    e = estimate_from_fit(T_start, T_ref, fit, lam, cfg, t_last, removed, ce)
    e = replace(e, samples_rejected=rejected, noise_position=noise.position,
                noise_orientation=noise.orientation)
    if cfg.position_geometry:
        e = _with_position_geometry(e, Q[idx], cfg)
    return e
