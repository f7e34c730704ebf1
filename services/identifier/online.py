"""Online identification (paper Algorithm 1), fed one sample at a time.

Each sample (t, T_base_tcp, wrench) is stored. A re-fit runs whenever the TCP has moved
`refit_translation` (10 cm) or turned `refit_rotation` (10 deg) since the pose of the last
fit (the first time: since T0), whichever comes first: the type is not known yet. Travel is
measured as the displacement between means of the last `travel_window` poses (at the last
fit and now), not as accumulated path length, so sensor noise (1-3 cm and 2-3 deg frame to
frame for vision tracking) cannot trigger re-fits while the tool stands still.

Each re-fit uses N = `samples_per_fit` samples evenly spaced by index over ALL samples since
T0 (deterministic), so a later fit always spans the whole demonstration so far. The first fit
is refined (T0 moved onto the fitted path, fit repeated); later fits take the previous fit's
path point nearest its T0 as their reference and are not repeated.

Keeping the better line: the paper keeps the fit with the smaller MED (eq. 13). MED is the
noise level of the residuals; it does not shrink with travel, so it cannot tell a 10-degree
fit (axis uncertain by degrees) from a 90-degree one, and a short fit with a lucky MED would
be kept. We keep the candidate with the smaller standard error of the line direction
(`LineFit.direction_sigma`, from the fit's block covariance), which falls as
noise / (travel sqrt(N)) and rises when new data disagree with a line (a second degree of
freedom, bursts off the path). Every candidate is reported in `last_candidate`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property, partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

import se3
from services.identifier.bins import BinMeans, pseudo_wrenches
from services.identifier.compliance import object_poses
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate
from services.identifier.identify import estimate_from_fit, fit_samples, removed_pitch
from services.identifier.unwrap import AnchorPlan, AnchorTracker, rotation_angles, window_anchor

Array = NDArray[np.float64]

_INITIAL_CAPACITY = 1024


class Candidate:
    """One re-fit of Algorithm 1 and whether it replaced the kept estimate.

    The decision needs only the fit's direction error; the screw parameters, their
    uncertainty and the type (`estimate`) of a rejected candidate are computed when first read.
    """

    def __init__(
        self, make: Callable[[], ConstraintEstimate], direction_sigma: float, accepted: bool
    ) -> None:
        self._make = make
        self.direction_sigma = direction_sigma  # standard error of the direction [rad, W]
        self.accepted = accepted

    @cached_property
    def estimate(self) -> ConstraintEstimate:
        return self._make()


class OnlineIdentifier:
    """Algorithm 1 as a pure core: `push` samples, read `estimate` (None until the first fit)."""

    def __init__(self, config: IdentifierConfig | None = None) -> None:
        self.config = config or IdentifierConfig()
        self.reset()

    def reset(self) -> None:
        """Forget everything; the next sample is the new T0."""
        self._t = np.zeros(_INITIAL_CAPACITY)
        self._poses = np.zeros((_INITIAL_CAPACITY, 4, 4))  # fitted: corrected if compliant
        self._raw: Array | None = None  # measured TCP poses when they differ from _poses
        self._wrenches = np.zeros((_INITIAL_CAPACITY, 6))
        self._n = 0
        self._has_wrench: bool | None = None
        self._tracker: AnchorTracker | None = None
        self._last_fit_pose: Array | None = None
        self._next_reference: Array | None = None
        self._best_sigma = np.inf
        c = self.config
        self._bins = BinMeans(c.samples_per_fit, c.force_floor, c.moment_floor)
        self.estimate: ConstraintEstimate | None = None
        self.last_candidate: Candidate | None = None
        self.fits = 0
        self.accepted = 0

    @property
    def samples(self) -> int:
        return self._n

    @property
    def T_start(self) -> Array | None:
        """The first sample's pose (the demonstration's start), None before it."""
        first = self._poses if self._raw is None else self._raw
        return None if self._n == 0 else first[0].copy()

    def _grow(self) -> None:
        cap = 2 * len(self._t)
        self._t = np.resize(self._t, cap)
        self._poses = np.concatenate([self._poses, np.zeros_like(self._poses)])
        if self._raw is not None:
            self._raw = np.concatenate([self._raw, np.zeros_like(self._raw)])
        self._wrenches = np.concatenate([self._wrenches, np.zeros_like(self._wrenches)])

    def push(
        self, t: float, T_base_tcp: ArrayLike, wrench: ArrayLike | None = None
    ) -> ConstraintEstimate | None:
        """Add one sample; returns the new estimate when this sample's re-fit was accepted.

        t [s] strictly increasing; T_base_tcp (4, 4) rigid; wrench (6,) (f [N], n [Nm]) or
        None for no F/T sensor (uniform weights) - the same choice for every sample.
        """
        T = np.asarray(T_base_tcp, dtype=np.float64)
        if not se3.is_rigid_transform(T):
            raise ValueError(f"sample {self._n}: T_base_tcp is not a finite rigid 4x4 transform")
        if not np.isfinite(t) or (self._n and t <= self._t[self._n - 1]):
            prev = self._t[self._n - 1] if self._n else None
            raise ValueError(f"sample {self._n}: time {t} is not after the previous {prev}")
        has_wrench = wrench is not None
        if self._has_wrench is None:
            self._has_wrench = has_wrench
        elif has_wrench != self._has_wrench:
            raise ValueError(
                f"sample {self._n}: wrench {'given' if has_wrench else 'missing'}, unlike sample 0"
            )
        if wrench is not None:
            F = np.asarray(wrench, dtype=np.float64)
            if F.shape != (6,) or not np.all(np.isfinite(F)):
                raise ValueError(f"sample {self._n}: wrench must be 6 finite numbers, got {F}")
        if self._n == len(self._t):
            self._grow()
        i = self._n
        self._t[i], self._poses[i] = t, T
        if wrench is not None:
            self._wrenches[i] = F
            if self.config.grasp_stiffness is not None:  # fit the grasped object's pose
                if self._raw is None:
                    self._raw = np.zeros_like(self._poses)
                self._raw[i] = T
                T = object_poses(T, F, self.config)
                self._poses[i] = T
        self._n += 1
        if self._tracker is None:
            c = self.config
            self._tracker = AnchorTracker(
                T, c.anchor_angle, c.anchor_window, c.force_floor, c.moment_floor
            )
            self._last_fit_pose = T
        self._tracker.push(self._poses, self._wrenches if self._has_wrench else None, i)
        if self.config.bin_means:
            self._bins.push(self._poses, self._raw, self._wrenches if self._has_wrench else None,
                            self._n)
        if self.fits == 0 and self._n == self.config.travel_window:
            self._last_fit_pose = self._recent_mean()  # smoothed start, like every later one
        if self._travelled(T) and self._travelled(self._recent_mean()):
            self._last_fit_pose = self._recent_mean()
            return self.refit()
        return None

    def _recent_mean(self) -> Array:
        lo = max(0, self._n - self.config.travel_window)
        return window_anchor(self._poses[lo : self._n], np.ones(self._n - lo))

    def _travelled(self, T: Array) -> bool:
        """Has pose T moved or turned past a re-fit threshold since the last fit?"""
        assert self._last_fit_pose is not None
        moved = float(np.linalg.norm(T[:3, 3] - self._last_fit_pose[:3, 3]))
        turned = float(rotation_angles(self._last_fit_pose[:3, :3], T[None, :3, :3])[0])
        return moved >= self.config.refit_translation or turned >= self.config.refit_rotation

    def _points(
        self,
    ) -> tuple[Array, Array | None, Array | None, AnchorPlan, NDArray[np.int64]]:
        """The fit's points (poses, raw poses, wrenches, anchor plan) and the N chosen."""
        assert self._tracker is not None
        plan = self._tracker.plan()
        wrenches = self._wrenches[: self._n] if self._has_wrench else None
        if not self.config.bin_means:
            raw = None if self._raw is None else self._raw[: self._n]
            return (self._poses[: self._n], raw, wrenches, plan,
                    evenly_spaced(self._n, self.config.samples_per_fit))
        P, R, inv, last = self._bins.points(self._poses, self._raw, wrenches, self._n)
        W = None if wrenches is None else pseudo_wrenches(inv)
        bin_plan = AnchorPlan(plan.anchors, plan.segment[last])
        return (P, None if self._raw is None else R, W, bin_plan,
                evenly_spaced(len(P), self.config.samples_per_fit))

    def refit(self) -> ConstraintEstimate | None:
        """Re-fit now on N samples of all data since T0; returns the estimate if accepted."""
        if self._n < self.config.min_samples or self._tracker is None:
            return None
        first = (self._poses if self._raw is None else self._raw)[0]
        poses, raw, wrenches, plan, idx = self._points()
        T_start = first
        # After the first fit, the previous fit's path point nearest its reference lies on
        # (nearly) the same path: use it as the reference and skip the refinement fit.
        previous = self._next_reference
        T_ref, fit, lam = fit_samples(
            T_start, poses, wrenches, plan, idx, self.config,
            T_ref=self._poses[0] if previous is None else previous,
            iterations=None if previous is None else 0,
        )
        path = se3.ConstraintLine(T_ref, fit.line, fit.lambda_bar, self.config.rho)
        self._next_reference = path.reanchored(0.0).T0
        removed = None
        if raw is not None:
            removed = removed_pitch(T_ref, raw, wrenches, plan, idx, fit, self.config)
        make = partial(estimate_from_fit, T_start, T_ref, fit, lam, self.config,
                       float(self._t[self._n - 1]), removed)
        sigma = fit.direction_sigma
        accepted = sigma <= self._best_sigma
        self.fits += 1
        self.last_candidate = Candidate(make, sigma, accepted)
        if not accepted:
            return None
        self._best_sigma = sigma
        self.accepted += 1
        self.estimate = self.last_candidate.estimate
        return self.estimate


def evenly_spaced(n: int, count: int) -> NDArray[np.int64]:
    """min(n, count) indices evenly spaced over 0..n-1, first and last included (rounded)."""
    m = min(n, count)
    if m <= 1:
        return np.zeros(m, dtype=np.int64)
    if m == n:
        return np.arange(n, dtype=np.int64)
    # spacing (n - 1) / (m - 1) >= 1: the rounded indices are strictly increasing (no unique)
    return np.round(np.linspace(0.0, n - 1.0, m)).astype(np.int64)
