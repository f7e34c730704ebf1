"""Wrench-based sample weights (paper eq. 7).

A sample measured while the tool pushes hard on the environment is likely off the
constrained path, so it gets a small weight:

    w_i = 1/2 ( (1/|f_i|) / sum_j (1/|f_j|) + (1/|n_i|) / sum_j (1/|n_j|) ),

which is eq. 7 with w_f_i = |f_i| / sum_j |f_j| substituted (the sums cancel). The norms
are floored at `force_floor` / `moment_floor` (about the sensor's noise level) so that a
zero or tiny wrench neither divides by zero nor dominates the fit by noise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def wrench_weights(
    wrenches: ArrayLike | None, n: int, force_floor: float, moment_floor: float
) -> Array:
    """Weights w_i (eq. 7), summing to 1; uniform 1/n when `wrenches` is None.

    wrenches: (n, 6) rows (f [N], n [Nm]), any frame (only norms are used).
    """
    if wrenches is None:
        return np.full(n, 1.0 / n)
    F = np.asarray(wrenches, dtype=np.float64)
    if F.shape != (n, 6):
        raise ValueError(f"wrenches must have shape ({n}, 6), got {F.shape}")
    if not np.all(np.isfinite(F)):
        bad = int(np.argwhere(~np.all(np.isfinite(F), axis=1))[0, 0])
        raise ValueError(f"wrench of sample {bad} is not finite: {F[bad]}")
    inv_f = 1.0 / np.maximum(np.linalg.norm(F[:, :3], axis=1), force_floor)
    inv_n = 1.0 / np.maximum(np.linalg.norm(F[:, 3:], axis=1), moment_floor)
    return 0.5 * (inv_f / inv_f.sum() + inv_n / inv_n.sum())
