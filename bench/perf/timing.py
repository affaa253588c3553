"""Timing helpers for the benchmarks: medians of many calls, in milliseconds."""

from __future__ import annotations

import time
from typing import Callable

__all__ = ["median_time", "median_times"]


def median_times(fn: Callable[[], object], n: int, warmup: int = 3) -> list[float]:
    """Returns the n per-call wall times of fn in ms, after warmup calls."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def median_time(fn: Callable[[], object], n: int, warmup: int = 3) -> float:
    """Returns the median wall time of fn in ms over n calls, after warmup calls."""
    ts = sorted(median_times(fn, n, warmup))
    return ts[len(ts) // 2]
