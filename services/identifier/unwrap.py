"""Continuous exponential coordinates beyond 180 degrees of rotation (valves).

The principal log limits |rotation| to pi, so a helix turned further leaves the line in
se(3). We track the motion through a chain of anchor poses A_0 = T_ref, A_1, ..., A_K:
a new anchor is placed when the rotation from the current one passes `anchor_angle`
(90 degrees by default), at the mean of the last `anchor_window` poses (weighted by eq. 7;
noise / sqrt(m)).
Each sample is expressed relative to its segment's anchor and the segments are chained:

    Lam_0 = 0,  Lam_k = Lam_{k-1} + log(A_{k-1}^-1 A_k),  lam_i = Lam_k + log(A_k^-1 T_i).

For motion along a one-parameter subgroup T_ref exp(alpha l) (an exact screw motion from
a start pose on the path) every term is parallel to l, so lam_i = alpha_i l exactly, for
any number of turns; noise enters in the local frame (not amplified by dexp^-1, which is
singular at 2 pi k). For rotations below `anchor_angle` there is a single segment and
lam_i = log(T_ref^-1 T_i), the paper's eqs. 1-2.

`plan_anchors` (batch, vectorised) and `AnchorTracker` (online, one sample at a time)
place the same anchors for the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import se3
from services.identifier.weights import wrench_weights

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AnchorPlan:
    """Segments of a sample sequence: sample i is expressed relative to anchor segment[i]."""

    anchors: Array  # (K, 4, 4) anchor poses A_1..A_K, base frame (A_0 is the reference)
    segment: NDArray[np.int64]  # (n,) 0 = relative to the reference, k = relative to A_k


def rotation_angles(R_from: Array, R_to: Array) -> Array:
    """Angle of R_from^T R_to [rad], stacks of R_to; via the trace (no log needed)."""
    cos = 0.5 * (np.einsum("ij,...ij->...", R_from, R_to) - 1.0)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def window_anchor(window: Array, weights: Array) -> Array:
    """Weighted mean pose of a short window of poses (n, 4, 4), expressed at the last one.

    The weights are eq. 7's over the window: a burst pushed off the path (large wrench)
    must not displace the anchor, since every later sample of its segment inherits it.
    """
    last = window[-1]
    if len(window) == 1:
        return last.copy()
    mean_log = (weights / weights.sum()) @ se3.log(se3.inverse(last)[None] @ window)
    return last @ se3.exp(mean_log)


def plan_anchors(
    T0: Array, poses: Array, wrenches: Array | None, anchor_angle: float, window: int,
    force_floor: float, moment_floor: float,
) -> AnchorPlan:
    """Anchors for a whole sequence (n, 4, 4) starting at T0 (vectorised per segment)."""
    n = len(poses)
    segment = np.zeros(n, dtype=np.int64)
    anchors: list[Array] = []
    current, start = T0, 0
    while start < n:
        angles = rotation_angles(current[:3, :3], poses[start:, :3, :3])
        over = np.flatnonzero(angles > anchor_angle)
        if over.size == 0:
            segment[start:] = len(anchors)
            break
        j = start + int(over[0])
        segment[start:j] = len(anchors)
        lo = max(start, j - window + 1)
        window_wrenches = None if wrenches is None else wrenches[lo : j + 1]
        w = wrench_weights(window_wrenches, j + 1 - lo, force_floor, moment_floor)
        current = window_anchor(poses[lo : j + 1], w)
        anchors.append(current)
        start = j
    stack = np.array(anchors) if anchors else np.zeros((0, 4, 4))
    return AnchorPlan(stack, segment)


class AnchorTracker:
    """Online twin of `plan_anchors`: feed poses one at a time, read the plan."""

    def __init__(
        self, T0: Array, anchor_angle: float, window: int, force_floor: float, moment_floor: float
    ) -> None:
        self._current = np.asarray(T0, dtype=np.float64)
        self._angle = anchor_angle
        self._window = window
        self._floors = (force_floor, moment_floor)
        self._anchors: list[Array] = []
        self._segment_start = 0
        self._segments = np.zeros(1024, dtype=np.int64)
        self._n = 0

    def push(self, poses: Array, wrenches: Array | None, i: int) -> None:
        """Register sample i, given all poses (and wrenches) so far; poses[i] is the new one."""
        angle = float(rotation_angles(self._current[:3, :3], poses[i : i + 1, :3, :3])[0])
        if angle > self._angle:
            lo = max(self._segment_start, i - self._window + 1)
            w = wrench_weights(
                None if wrenches is None else wrenches[lo : i + 1], i + 1 - lo, *self._floors
            )
            self._current = window_anchor(poses[lo : i + 1], w)
            self._anchors.append(self._current)
            self._segment_start = i
        if self._n == len(self._segments):
            self._segments = np.concatenate([self._segments, np.zeros_like(self._segments)])
        self._segments[self._n] = len(self._anchors)
        self._n += 1

    def plan(self) -> AnchorPlan:
        stack = np.array(self._anchors) if self._anchors else np.zeros((0, 4, 4))
        return AnchorPlan(stack, self._segments[: self._n].copy())


def anchor_chain(T_ref: Array, plan: AnchorPlan) -> Array:
    """Unwrapped coordinates Lam_0 = 0, Lam_k of the anchors relative to T_ref (K+1, 6)."""
    if not len(plan.anchors):
        return np.zeros((1, 6))
    refs = np.concatenate([T_ref[None], plan.anchors], axis=0)
    # log(A_{k-1}^-1 A_k), one element at a time: few anchors, and se3.log of a single
    # pose is Pinocchio's (much cheaper than the stacked numpy path for small K).
    steps = [se3.log(se3.inverse(refs[k - 1]) @ refs[k]) for k in range(1, len(refs))]
    return np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)], axis=0)


def unwrapped_lambdas(
    T_ref: Array, poses: Array, plan: AnchorPlan, indices: NDArray[np.int64]
) -> Array:
    """lam_i for poses[indices] (increasing) relative to T_ref, chained through the anchors."""
    if not len(plan.anchors):  # below anchor_angle: the paper's lam = log(T0^-1 T) (eqs. 1-2)
        return se3.log(se3.inverse(T_ref)[None] @ poses[indices])
    refs_inv = se3.inverse(np.concatenate([T_ref[None], plan.anchors], axis=0))  # A_k^-1
    chain = anchor_chain(T_ref, plan)
    seg = plan.segment[indices]  # non-decreasing: indices are in time order
    selected = poses[indices]
    bounds = np.searchsorted(seg, np.arange(len(refs_inv) + 1))
    relative = np.empty_like(selected)
    for k in range(len(refs_inv)):
        lo, hi = bounds[k], bounds[k + 1]
        if hi > lo:
            np.matmul(refs_inv[k], selected[lo:hi], out=relative[lo:hi])
    return chain[seg] + se3.log(relative)

