"""Shared timing harness for the bench/ scripts: median and p99 of repeated calls [µs]."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def time_call(fn: Callable[[], object], repeat: int = 2000, warmup: int = 50) -> dict[str, float]:
    """Per-call wall time of `fn` in microseconds: {'p50_us', 'p99_us', 'max_us'}."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - t0) / 1e3
    return {
        "p50_us": float(np.median(samples)),
        "p99_us": float(np.percentile(samples, 99)),
        "max_us": float(samples.max()),
    }
