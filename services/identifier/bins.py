"""Bin means for the online fit: Algorithm 1's N points, each the mean of consecutive samples.

The paper's re-fit draws N = 100 samples from all data since T0 and discards the rest: with
600 samples the fit sees a sixth of the data and its error is sqrt(6) times the batch fit's
(bench/identify.py: online radius 0.65-0.74 mm against 0.14 mm batch). Here the N
points are the means of contiguous bins of 2^k samples, kept incrementally: each sample goes
into the open bin; a full bin is closed (its pose is the eq.-7-weighted mean of its samples,
`unwrap.window_anchor`); when 2N bins are closed, neighbours are merged pairwise and the bin
size doubles. So between N and 2N bins cover every sample, a re-fit takes N of them evenly
spaced (half to all of the data, noise / sqrt(bin size) per point) at the cost of an N-point
fit, and merging costs one stacked log/exp of N poses per doubling of the demonstration.
Below N samples the bins are the samples themselves (the paper's fit exactly).

Each bin carries the mean inverse force and moment norms of its samples (floored as in eq. 7),
so the fit's eq.-7 weights of the bins are those of their samples (`pseudo_wrenches`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

import se3
from services.identifier.unwrap import window_anchor
from services.identifier.weights import wrench_weights

Array = NDArray[np.float64]


class BinMeans:
    """Means of consecutive samples (poses, optionally a second pose stream) in 2^k bins."""

    def __init__(self, n_points: int, force_floor: float, moment_floor: float) -> None:
        self._n_points = n_points
        self._floors = (force_floor, moment_floor)
        cap = 2 * n_points + 1
        self._poses = np.zeros((cap, 4, 4))
        self._raw = np.zeros((cap, 4, 4))
        self._inv = np.zeros((cap, 2))  # mean 1/|f|, 1/|n| of the bin's samples
        self._last = np.zeros(cap, dtype=np.int64)  # index of the bin's last sample
        self._closed = 0
        self._size = 1  # samples per closed bin
        self._open_start = 0  # first sample of the open bin

    @property
    def bin_size(self) -> int:
        return self._size

    @property
    def closed(self) -> int:
        return self._closed

    def _mean(
        self, poses: Array, raw: Array | None, wrenches: Array | None, lo: int, hi: int
    ) -> tuple[Array, Array, Array]:
        """(mean pose, mean raw pose, mean inverse norms) of samples lo..hi-1."""
        m = hi - lo
        W = None if wrenches is None else wrenches[lo:hi]
        w = wrench_weights(W, m, *self._floors)
        mean = window_anchor(poses[lo:hi], w)
        mean_raw = mean if raw is None else window_anchor(raw[lo:hi], w)
        if W is None:
            inv = np.ones(2)
        else:
            f_floor, n_floor = self._floors
            inv = np.array([
                float(np.mean(1.0 / np.maximum(np.linalg.norm(W[:, :3], axis=1), f_floor))),
                float(np.mean(1.0 / np.maximum(np.linalg.norm(W[:, 3:], axis=1), n_floor))),
            ])
        return mean, mean_raw, inv

    def push(self, poses: Array, raw: Array | None, wrenches: Array | None, n: int) -> None:
        """Register that samples 0..n-1 exist (poses[n-1] is the new one); close/merge bins."""
        if n - self._open_start < self._size:
            return
        k = self._closed
        lo, hi = self._open_start, n
        if self._size == 1:
            self._poses[k] = poses[lo]
            self._raw[k] = poses[lo] if raw is None else raw[lo]
            self._inv[k] = self._mean(poses, raw, wrenches, lo, hi)[2]
        else:
            self._poses[k], self._raw[k], self._inv[k] = self._mean(poses, raw, wrenches, lo, hi)
        self._last[k] = n - 1
        self._closed += 1
        self._open_start = n
        if self._closed == 2 * self._n_points:
            self._merge(raw is not None)

    def _merge(self, with_raw: bool) -> None:
        """Merge neighbouring bins pairwise (weighted by their eq.-7 weights); size doubles."""
        m = self._closed
        a, b = slice(0, m, 2), slice(1, m, 2)
        inv_a, inv_b = self._inv[a], self._inv[b]
        share = 0.5 * (inv_a / (inv_a + inv_b)).sum(axis=1)  # a's part of the pair's weight
        for arr, use in ((self._poses, True), (self._raw, with_raw)):
            if not use:
                continue
            A, B = arr[a], arr[b]
            step = se3.log(se3.inverse(B) @ A)
            arr[: m // 2] = B @ se3.exp(share[:, None] * step)
        if not with_raw:
            self._raw[: m // 2] = self._poses[: m // 2]
        self._inv[: m // 2] = 0.5 * (inv_a + inv_b)
        self._last[: m // 2] = self._last[b]
        self._closed = m // 2
        self._size *= 2

    def points(
        self, poses: Array, raw: Array | None, wrenches: Array | None, n: int
    ) -> tuple[Array, Array, Array, NDArray[np.int64]]:
        """All bins including the open one: (poses, raw poses, inverse norms, last index)."""
        k = self._closed
        P, R, inv, last = self._poses[:k], self._raw[:k], self._inv[:k], self._last[:k]
        if n > self._open_start:
            mean, mean_raw, inv_open = self._mean(poses, raw, wrenches, self._open_start, n)
            inv_open = inv_open * ((n - self._open_start) / self._size)  # weight ~ its samples
            P = np.concatenate([P, mean[None]])
            R = np.concatenate([R, mean_raw[None]])
            inv = np.concatenate([inv, inv_open[None]])
            last = np.concatenate([last, [n - 1]])
        return P, R, inv, last


def pseudo_wrenches(inv: Array) -> Array:
    """Wrenches whose floored norms give eq. 7 the bins' mean inverse norms (m, 6)."""
    out = np.zeros((len(inv), 6))
    out[:, 0] = 1.0 / inv[:, 0]
    out[:, 3] = 1.0 / inv[:, 1]
    return out
