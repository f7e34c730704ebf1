"""Identification from positions alone (`x y z` rows: no orientation).

Models, all fitted to the positions p_i (positions.py):
- prismatic: a straight line (total least squares; residual 2 dof per sample);
- revolute: a circle (axis refined from the plane normal of the positions to the least
  residual; residual radial + axial about the mean);
- helical: the same circle with the axial coordinate linear in the angle (the pitch).

Rule (stated like classify.py's, level `significance`): rotating iff the circle explains
significantly more than the line, F = ((RSS_line - RSS_circle) / 2) / (RSS_circle / (2n - 6))
/ tau > F(2, (2n - 6) / tau) quantile (tau: the residuals' autocorrelation time, so correlated
tracker errors do not count as evidence), AND the arc exceeds the practical floor and the
sensor prior's floor (prior_margin x orientation drift x arc length: a curvature the
sensor's systematic error could fake). Helical iff |h| / sigma_h > t_{G-1} and |h| > the
pitch floors (min_pitch, prior_margin x axial drift). sigma_h and the reported
uncertainty: delete-one-block jackknife over G = 10 contiguous blocks. Unknown "too noisy"
when the 95 % axis interval exceeds max_axis_uncertainty, as for full poses.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, stats

import se3
from services.identifier.classify import prior_pitch_floor, prior_rotation_floor
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import (
    ConstraintEstimate,
    ConstraintKind,
    ScrewParameters,
    TypeEvidence,
    Uncertainty,
)
from services.identifier.fit import correlation_time
from services.identifier.noise import PoseNoise
from services.identifier.positions import Circle, circle_about_axis
from services.identifier.screw_params import t_quantile

Array = NDArray[np.float64]

JACKKNIFE_BLOCKS = 10
JACKKNIFE_NFEV = 9  # residual evaluations of a leave-one-block-out refit (from the full fit)


def _line(p: Array) -> tuple[Array, Array, Array]:
    """(centroid, unit direction towards the sample farthest from the first, residual (n, 3))."""
    m = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - m, full_matrices=False)
    d = vt[0]
    a = (p - m) @ d
    far = int(np.argmax(np.abs(a - a[0])))
    if a[far] < a[0]:
        d = -d
        a = -a
    return m, d, (p - m) - np.outer(a, d)


def _axis_from(x: Array) -> Array:
    return np.array([np.sin(x[0]) * np.cos(x[1]), np.sin(x[0]) * np.sin(x[1]), np.cos(x[0])])


def _circle(p: Array, helical: bool, start: Array | None = None, nfev: int = 40) -> Circle:
    """Circle (helical: with pitch) whose axis minimises the residual, from the plane normal
    (or from the axis `start`)."""
    if start is None:
        _, _, vt = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
        start = vt[2]
    n0 = np.asarray(start, dtype=np.float64)
    x0 = np.array([np.arccos(np.clip(n0[2], -1.0, 1.0)), np.arctan2(n0[1], n0[0])])

    def residual(x: Array) -> Array:
        c = circle_about_axis(p, _axis_from(x))
        r = c.residual.copy()
        if not helical:
            r[:, 1] += c.pitch * (c.angles - c.angles.mean())
        return r.ravel()

    sol = optimize.least_squares(residual, x0, x_scale=0.1, max_nfev=nfev, xtol=1e-6,
                                 ftol=1e-8)
    c = circle_about_axis(p, _axis_from(sol.x))
    if not helical:
        res = c.residual.copy()
        res[:, 1] += c.pitch * (c.angles - c.angles.mean())
        c = Circle(c.axis, c.centre, c.radius, 0.0, c.angles, res, c.arc)
    return c


def _jackknife(values: Array) -> Array:
    """Delete-one-block jackknife covariance of (G, k) leave-one-block-out estimates."""
    g = len(values)
    d = values - values.mean(axis=0)
    return np.asarray((g - 1.0) / g * d.T @ d, dtype=np.float64)


def identify_positions(
    poses: Array,
    wrenches: Array | None,
    config: IdentifierConfig,
    noise: PoseNoise,
    t_last: float | None,
) -> ConstraintEstimate:
    """Type, axis, point, radius and pitch from the positions of `poses` (module docstring)."""
    del wrenches  # a position-only fit weighs all samples alike
    p = np.asarray(poses, dtype=np.float64)[:, :3, 3]
    n = len(p)
    m, d, res_l = _line(p)
    rss_l = float(np.sum(res_l**2))
    alpha = (p - m) @ d
    extent_t = float(np.ptp(alpha))
    helix = _circle(p, helical=True)
    circle = _circle(p, helical=False, start=helix.axis)
    rss_c = float(np.sum(circle.residual**2))
    tau = correlation_time(circle.residual)
    dof2 = max((2.0 * n - 6.0) / tau, 1.0)
    f_stat = ((rss_l - rss_c) / 2.0) / max(rss_c / (2.0 * n - 6.0), 1e-300) / tau
    f_crit = float(stats.f.ppf(1.0 - config.significance, 2, dof2))
    arc = circle.arc
    arc_length = arc * circle.radius
    rot_floor = prior_rotation_floor(arc_length, config)
    rotating = f_stat > f_crit and arc >= rot_floor
    blocks = np.array_split(np.arange(n), JACKKNIFE_BLOCKS)
    confidence = config.confidence
    z = t_quantile(confidence, JACKKNIFE_BLOCKS - 1)
    too_short = extent_t < config.min_translation and (not rotating or arc < config.min_rotation)

    kind: ConstraintKind
    pitch_z = None
    pitch_floor = None
    if too_short:
        kind = ConstraintKind.UNKNOWN
        reason = (f"too short: moved {extent_t * 1e3:.1f} mm (need "
                  f"{config.min_translation * 1e3:.0f} mm)")
    elif not rotating:
        kind = ConstraintKind.PRISMATIC
        reason = (
            f"prismatic (positions only): the circle is no better than the line (F = "
            f"{f_stat:.1f} vs {f_crit:.1f}) or its arc {np.rad2deg(arc):.2f} deg < floor "
            f"{np.rad2deg(rot_floor):.2f} deg"
        )
    else:
        jk = []
        for b in blocks:
            keep = np.ones(n, dtype=bool)
            keep[b] = False
            jk.append(_circle(p[keep], True, helix.axis, JACKKNIFE_NFEV).pitch)
        sigma_h = float(np.sqrt(_jackknife(np.array(jk)[:, None])[0, 0]))
        pitch_z = abs(helix.pitch) / sigma_h if sigma_h > 0 else float("inf")
        crit = t_quantile(1.0 - config.significance, JACKKNIFE_BLOCKS - 1)
        pitch_floor = max(config.min_pitch, prior_pitch_floor(config))
        helical = pitch_z > crit and abs(helix.pitch) > pitch_floor
        kind = ConstraintKind.HELICAL if helical else ConstraintKind.REVOLUTE
        reason = (
            f"{kind.value} (positions only): circle better than the line (F = {f_stat:.0f} > "
            f"{f_crit:.1f}), arc {np.rad2deg(arc):.1f} deg; pitch {helix.pitch * 1e3:.2f} "
            f"mm/rad, |h|/sigma = {pitch_z:.1f} vs {crit:.2f}, floor {pitch_floor * 1e3:.2f} "
            f"mm/rad"
        )

    rho = config.rho
    if kind in (ConstraintKind.REVOLUTE, ConstraintKind.HELICAL):
        model = helix if kind is ConstraintKind.HELICAL else circle
        jk_rows = []
        for b in blocks:
            keep = np.ones(n, dtype=bool)
            keep[b] = False
            c = _circle(p[keep], kind is ConstraintKind.HELICAL, model.axis, JACKKNIFE_NFEV)
            ax = c.axis if float(c.axis @ model.axis) >= 0 else -c.axis
            jk_rows.append(np.concatenate([ax, [c.radius, c.pitch]]))
        cov = _jackknife(np.array(jk_rows))
        axis = model.axis
        # angle increasing along the motion: the sign of the axis follows the demonstration
        far = int(np.argmax(np.abs(model.angles - model.angles[0])))
        if model.angles[far] < model.angles[0]:
            axis = -axis
        angles = (model.angles - model.angles[0]) * (1.0 if axis @ model.axis > 0 else -1.0)
        pitch = model.pitch  # axial advance and angle change sign together with the axis
        rel = p[0] - model.centre
        radial = rel - (rel @ model.axis) * model.axis
        origin = model.centre + (rel @ model.axis) * model.axis + model.radius * radial / max(
            float(np.linalg.norm(radial)), 1e-300)
        foot = model.centre + (rel @ model.axis) * model.axis
        eta = -np.cross(axis, foot - origin) + pitch * axis
        line = np.concatenate([eta, axis])
        k = 1.0 / np.sqrt(line @ (se3.metric(rho) * line))
        line = line * k
        lambda_bar = float(np.mean(angles)) / k * line
        sd_axis = float(np.sqrt(max(np.trace(cov[:3, :3]), 0.0)))
        sd_r = float(np.sqrt(max(cov[3, 3], 0.0)))
        sd_h = float(np.sqrt(max(cov[4, 4], 0.0)))
        unc = Uncertainty(confidence, float(np.rad2deg(z * sd_axis)), z * sd_r, z * sd_h,
                          sd_r, sd_h)
        h_out = 0.0 if kind is ConstraintKind.REVOLUTE else pitch
        screw = ScrewParameters(axis, foot, h_out, model.radius)
        body = ScrewParameters(axis, foot - origin, h_out, model.radius)
        extent_r = float(np.ptp(angles))
        pitch_fit: float | None = pitch
        med = float(np.mean(np.linalg.norm(model.residual, axis=1))) / rho
    else:
        jk_dirs = []
        for b in blocks:
            keep = np.ones(n, dtype=bool)
            keep[b] = False
            _, dd, _ = _line(p[keep])
            jk_dirs.append(dd if float(dd @ d) >= 0 else -dd)
        cov = _jackknife(np.array(jk_dirs))
        origin = m + alpha[0] * d
        line = np.concatenate([rho * d, np.zeros(3)])
        lambda_bar = float(np.mean(alpha - alpha[0])) / rho * line
        sd_axis = float(np.sqrt(max(np.trace(cov), 0.0)))
        unc = Uncertainty(confidence, float(np.rad2deg(z * sd_axis)), None, None, None, None)
        screw = ScrewParameters(d, None, None, None)
        body = screw
        extent_r = 0.0
        pitch_fit = None
        med = float(np.mean(np.linalg.norm(res_l, axis=1))) / rho
    if kind is not ConstraintKind.UNKNOWN and unc.axis_deg > config.max_axis_uncertainty:
        reason = (f"too noisy: axis known to {unc.axis_deg:.1f} deg (limit "
                  f"{config.max_axis_uncertainty:.0f}) [{reason}]")
        kind = ConstraintKind.UNKNOWN
    T0 = np.eye(4)
    T0[:3, 3] = origin
    sv = np.sqrt(np.linalg.eigvalsh(np.cov((p - m).T))[::-1])
    s6 = np.concatenate([sv, np.zeros(3)])
    evidence = TypeEvidence(
        reason=reason,
        extent_translation=extent_t,
        extent_rotation=extent_r,
        f_motion=float("nan"),
        f_second=float("nan"),
        singular_value_ratio=float(sv[1] / max(sv[0], 1e-300)),
        rotation_chi2=float(f_stat),
        rotation_chi2_critical=f_crit,
        line_rotation=float(arc if rotating else 0.0),
        pitch_fit=pitch_fit,
        pitch_z=pitch_z,
        pitch_z_critical=t_quantile(1.0 - config.significance, JACKKNIFE_BLOCKS - 1),
        pitch_floor=pitch_floor,
    )
    return ConstraintEstimate(
        kind=kind, T0=T0, T_start=np.asarray(poses[0], dtype=np.float64), line=line,
        line_fit=line, lambda_bar=lambda_bar, rho=rho, body=body, base=screw,
        uncertainty=unc, med=med, samples_used=n, singular_values=s6, evidence=evidence,
        t_last=t_last, samples_rejected=0, noise_position=noise.position, noise_orientation=None,
    )
