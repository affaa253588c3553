"""Spread over seeds: the mean, standard deviation and bootstrap interval of a metric.

A single run is one draw: its subject, its noise and details of its scene come from its seed,
and a shift of a few millimetres can move a run's error by a factor of several. Sweeps repeat
every grid point with ``seeds`` seeds; these functions summarise the draws of one point, and
the gate compares such summaries.

The interval is scipy's bootstrap (``scipy.stats.bootstrap``, percentile method, a fixed
random state so that the same values give the same interval). With few seeds a percentile
bootstrap interval is too narrow (it cannot know the spread it has not seen): measured on
normal draws, it covers the true mean in about 74 % of cases with 3 seeds, 84 % with 5, 94 % with
30 (tests/test_scoring.py checks the last). The standard deviation and ``n`` are reported
beside it so that a reader can judge.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping

import numpy as np

__all__ = ["CONFIDENCE", "N_RESAMPLES", "SUMMARY_METRICS", "bootstrap_ci", "summarise", "summary_columns",
           "finite_or_none"]

CONFIDENCE = 0.95
N_RESAMPLES = 2000
#: the metrics summarised per grid point (the sweep's table, its report and the gate)
SUMMARY_METRICS = (
    "mpjpe_mm", "acquisition_mpjpe_mm", "joint_angle_mae_deg_observable", "joint_angle_mae_deg",
    "joint_rotation_error_deg_mean", "torso_position_error_mm", "torso_orientation_error_deg",
    "size_error_pct_max", "dimension_error_pct_max", "size_stable_frame", "size_accurate_frame",
    "head_found_rate_acquisition", "head_found_rate", "label_accuracy", "lost_frames", "reacquisitions",
    "unestimated_frames",
)


def _finite(values: Iterable) -> np.ndarray:
    v = np.array([np.nan if x is None else float(x) for x in values], float)
    return v[np.isfinite(v)]


def bootstrap_ci(values: Iterable, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                 seed: int = 0) -> tuple[float, float] | None:
    """Returns the (low, high) percentile-bootstrap interval of the mean of the finite values;
    None with fewer than two (one draw says nothing of the spread). Equal values give a
    zero-width interval at them."""
    v = _finite(values)
    if v.size < 2:
        return None
    if np.all(v == v[0]):
        return float(v[0]), float(v[0])
    from scipy.stats import bootstrap    # here: scipy.stats takes ~0.5 s to import, only sweep summaries need it
    res = bootstrap((v,), np.mean, confidence_level=confidence, n_resamples=n_resamples,
                    method="percentile", random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarise(values: Iterable) -> dict[str, float | int | None]:
    """Returns {"mean", "std" (sample, ddof 1), "n" (finite values), "ci_lo", "ci_hi"} of the
    finite values; None entries where they are undefined (no value; std and the interval
    with a single value)."""
    v = _finite(values)
    ci = bootstrap_ci(v)
    return {"mean": float(v.mean()) if v.size else None,
            "std": float(v.std(ddof=1)) if v.size >= 2 else None,
            "n": int(v.size),
            "ci_lo": ci[0] if ci else None, "ci_hi": ci[1] if ci else None}


def summary_columns(groups: Mapping[str, list[Mapping]], metrics=SUMMARY_METRICS) -> dict[str, dict[str, object]]:
    """Returns {group: {"<metric>_mean": …, "<metric>_std": …, "<metric>_n": …,
    "<metric>_ci_lo": …, "<metric>_ci_hi": …}} of lists of scalar-metric dicts per group."""
    out = {}
    for g, rows in groups.items():
        cols: dict[str, object] = {}
        for m in metrics:
            s = summarise(r.get(m) for r in rows)
            cols.update({f"{m}_{k}": v for k, v in s.items()})
        out[g] = cols
    return out


def finite_or_none(v) -> float | None:
    """Returns float(v), or None when v is None or not finite."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None
