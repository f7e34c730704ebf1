"""The paper's Algorithm 1 as printed: an identifier mode for comparison, not for control.

What it does, step by step (eqs. 1-2, 7-13 as the paper states them):

- T0 = the first pose; every pose i maps to lambda_i = log(T0^-1 T_i) = (eta_i, xi_i), the
  principal log (no unwrapping), the poses as measured (no grasp correction);
- the travelling distance of T_i from T0 (the translation |r~_i| in the prismatic case, the
  rotation angle |xi_i| otherwise) is followed; each time it passes the next multiple of the
  threshold (the paper's 10 cm / 10 deg), N = 100 samples are taken from the demonstration
  so far (evenly spaced by index: every sample since T0 at the paper's N), and:
  - weights w_i from the measured wrench (eq. 7), the weighted mean lambda_bar (eq. 9);
  - the SVD of Z = sqrt(w_i) (lambda_i - lambda_bar) in raw lambda coordinates (eq. 8; no
    scaling between metres and radians), l = the first right-singular vector;
  - MED = 1/N sum_i w_i |lambda_i - (P lambda_i + (I - P) lambda_bar)| with P = l l^T / l^T l
    (eqs. 13-14); the new line is kept only if its MED is below the kept one's;
- the type is given, not decided: S = eta/|eta| in the prismatic case, xi/|xi| otherwise
  (eq. 11); q = xi x eta / |xi|^2 (eq. 10), r = |q|; h as eq. 12 prints it,
  xi^T eta / (|xi|^2 |eta|), and the pitch xi^T eta / |xi|^2 [m/rad] beside it (the
  quantity ScrewParameters.pitch reports; eq. 12's extra 1/|eta| makes it no length).

The line's sign is chosen so that the demonstration moves along +l (S along the motion).
The paper leaves the sampling of the N samples and the distance measure open; the choices
above are stated, not tuned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3
from services.identifier.estimate import ConstraintKind
from services.identifier.weights import wrench_weights

Array = NDArray[np.float64]

PAPER_SAMPLES = 100  # N, "empirically set N = 100"
PAPER_THRESHOLD_PRISMATIC = 0.10  # [m] travelling distance between identifications
PAPER_THRESHOLD_ROTATION = float(np.deg2rad(10.0))  # [rad], revolute and helical
WEIGHT_FLOOR = 1e-12  # [N], [N m]: only against a division by an exactly zero wrench


@dataclass(frozen=True)
class PaperFit:
    """One identification of Algorithm 1 (lines 5-16)."""

    at_sample: int  # index of the sample whose distance passed the threshold
    distance: float  # [m] or [rad] travelled from T0 at that sample
    line: Array  # (6,) l = (eta, xi), unit, oriented along the motion
    point: Array  # (6,) lambda_bar
    med: float  # eq. 13
    accepted: bool  # MED below the kept line's (lines 17-20)


@dataclass(frozen=True)
class PaperEstimate:
    """The kept identification of Algorithm 1 and its screw parameters (eqs. 10-12)."""

    kind: ConstraintKind  # given, not decided
    T0: Array  # (4, 4)
    line: Array  # (6,) the kept l = (eta, xi)
    point: Array  # (6,) the kept lambda_bar
    med: float
    fits: tuple[PaperFit, ...]
    axis: Array  # (3,) S in T0's frame (eq. 11)
    axis_base: Array  # (3,) S in the base frame
    q: Array | None  # (3,) eq. 10 in T0's frame [m]; None in the prismatic case
    radius: float | None  # |q| [m]
    h_eq12: float | None  # xi^T eta / (|xi|^2 |eta|) as eq. 12 prints it [1/rad]
    pitch: float | None  # xi^T eta / |xi|^2 [m/rad]

    @property
    def accepted(self) -> int:
        return sum(f.accepted for f in self.fits)


def lambdas(poses: ArrayLike) -> tuple[Array, Array]:
    """(T0, lambda_i = log(T0^-1 T_i)) of the poses (n, 4, 4), principal log (lines 7-10)."""
    T = np.asarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 2:
        raise ValueError(f"poses must have shape (n >= 2, 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError("poses must be finite")
    T0 = T[0]
    rel = np.einsum("ij,njk->nik", se3.inverse(T0), T)
    return T0, np.asarray(se3.log(rel), dtype=np.float64)


def fit(lam: Array, wrenches: Array) -> tuple[Array, Array, float]:
    """One batch of lines 11-16: (l, lambda_bar, MED) of N samples (eqs. 7-9, 13-14)."""
    n = len(lam)
    w = wrench_weights(wrenches, n, WEIGHT_FLOOR, WEIGHT_FLOOR)
    bar = (w[:, None] * lam).sum(axis=0) / w.sum()
    Z = np.sqrt(w)[:, None] * (lam - bar)
    _, _, vt = np.linalg.svd(Z, full_matrices=False)
    line = vt[0]
    P = np.outer(line, line) / float(line @ line)
    resid = lam - (lam @ P.T + bar @ (np.eye(6) - P).T)
    med = float((w * np.linalg.norm(resid, axis=1)).sum() / n)
    return line, bar, med


def _distance(lam: Array, T0: Array, poses: Array, kind: ConstraintKind) -> Array:
    if kind is ConstraintKind.PRISMATIC:
        return np.asarray(np.linalg.norm(poses[:, :3, 3] - T0[:3, 3], axis=1))
    return np.asarray(np.linalg.norm(lam[:, 3:], axis=1))


def _oriented(line: Array, lam: Array) -> Array:
    """l with the sign that makes the demonstration's last sample lie ahead of its first."""
    return line if float(line @ (lam[-1] - lam[0])) >= 0.0 else -line


def algorithm1(
    poses: ArrayLike, wrenches: ArrayLike, kind: ConstraintKind | str,
    samples: int = PAPER_SAMPLES, threshold: float | None = None,
) -> PaperEstimate:
    """Run Algorithm 1 over one demonstration (poses (n, 4, 4), wrenches (n, 6) as measured),
    with the constraint's type given; raises ValueError when no identification happens (the
    distance never passes the threshold) or the data are malformed."""
    kind = ConstraintKind(kind)
    if kind is ConstraintKind.UNKNOWN:
        raise ValueError("Algorithm 1 needs the type given: prismatic, revolute or helical")
    if samples < 2:
        raise ValueError(f"samples must be >= 2, got {samples}")
    T = np.asarray(poses, dtype=np.float64)
    F = np.asarray(wrenches, dtype=np.float64)
    T0, lam = lambdas(T)
    if F.shape != (len(T), 6) or not np.all(np.isfinite(F)):
        raise ValueError(f"wrenches must be finite with shape ({len(T)}, 6), got {F.shape}")
    step = threshold if threshold is not None else (
        PAPER_THRESHOLD_PRISMATIC if kind is ConstraintKind.PRISMATIC
        else PAPER_THRESHOLD_ROTATION)
    if not step > 0:
        raise ValueError(f"threshold must be > 0, got {step}")
    dist = _distance(lam, T0, T, kind)
    fits: list[PaperFit] = []
    kept: tuple[Array, Array, float] | None = None
    passed = 0
    for i in range(1, len(T)):
        if dist[i] <= (passed + 1) * step:
            continue
        passed = int(dist[i] // step)
        idx = np.unique(np.linspace(0, i, samples).round().astype(np.int64))
        line, bar, med = fit(lam[idx], F[idx])
        line = _oriented(line, lam[idx])
        accepted = kept is None or med < kept[2]
        if accepted:
            kept = (line, bar, med)
        fits.append(PaperFit(i, float(dist[i]), line, bar, med, accepted))
    if kept is None:
        raise ValueError(f"the travelling distance never passed the threshold {step:g} "
                         f"(max {float(dist.max()):.4g})")
    line, bar, med = kept
    eta, xi = line[:3], line[3:]
    if kind is ConstraintKind.PRISMATIC:
        axis = eta / np.linalg.norm(eta)
        q = radius = h12 = pitch = None
    else:
        nxi = float(np.linalg.norm(xi))
        axis = xi / nxi
        q = np.cross(xi, eta) / nxi**2
        radius = float(np.linalg.norm(q))
        pitch = float(xi @ eta) / nxi**2
        h12 = pitch / float(np.linalg.norm(eta))
    return PaperEstimate(kind, T0, line, bar, med, tuple(fits), axis, T0[:3, :3] @ axis, q,
                         radius, h12, pitch)
