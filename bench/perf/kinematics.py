"""Benchmark: tracker.kinematics points + jacobian (target <= 100 µs per call)."""

from __future__ import annotations

import numpy as np

from bench.perf.timing import median_time
from bench.scenario import SubjectConfig
from bench.world.subject import make_subject
from tracker import kinematics as K
from tracker.body import angle_limits


def run(quick: bool) -> list[dict]:
    body = make_subject(SubjectConfig(height_mm=1750.0), seed=0).body
    rng = np.random.default_rng(0)
    lo, hi = angle_limits()
    xs = [np.concatenate([rng.uniform(-1, 1, 3), rng.normal(size=4), rng.uniform(lo, hi)]) for _ in range(64)]
    n = 300 if quick else 3000

    def both(i=[0]):
        x = xs[i[0] % len(xs)]
        i[0] += 1
        K.points(body, x)
        K.jacobian(body, x)

    def fused(i=[0]):
        K.points_and_jacobian(body, xs[i[0] % len(xs)])
        i[0] += 1

    def finite_diff(i=[0]):
        # the baseline: a central-difference Jacobian of the same points()
        x = xs[i[0] % len(xs)]
        i[0] += 1
        e = 1e-6
        for j in range(23):
            d = np.zeros(23)
            d[j] = e
            K.points(body, x + d)
            K.points(body, x - d)

    ours = median_time(both, n)
    ours_fused = median_time(fused, n)
    fd = median_time(finite_diff, max(30, n // 30))
    return [
        {"name": "kinematics: points + jacobian (separate calls)", "median_ms": ours, "target_ms": 0.100,
         "baseline": "central finite differences", "baseline_ms": fd, "ratio": fd / ours},
        {"name": "kinematics: points_and_jacobian (fused)", "median_ms": ours_fused, "target_ms": 0.100},
    ]


__all__ = ["run"]
