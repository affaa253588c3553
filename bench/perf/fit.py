"""Benchmark: the fitting tracker (``tracker.fit``, ``impl = "fit"``) at 25 mm voxels (target:
a tracking frame <= 50 ms, median).

Timed on the shipped walking scenario rendered and carved as a run does (the visual hull,
ghost volume included), 40 frames (15 with --quick): every frame after the first, the whole
``step`` (the hull's distance data, the warm-started fit, the lost test, the labels). The
baseline, measured in the same call on the same grids, is the project tracker's whole step
(``tracker.Tracker``, labeling + EKF + the lost test), so the ratio (project / fit) above 1
means the fit is faster. The first frame (the heading search and the stature reading) is
reported in the note.
"""

from __future__ import annotations

import time

import numpy as np

from bench.perf.tracker import _hull_grids
from tracker import Tracker, TrackerConfig
from tracker.fit import FitTracker

__all__ = ["run"]


def _frame_times(tracker, grids) -> tuple[float, list[float]]:
    """Returns (the first frame's ms, the later frames' ms) of tracker's whole step."""
    out = []
    for g in grids:
        t0 = time.perf_counter()
        tracker.step(g)
        out.append(1e3 * (time.perf_counter() - t0))
    return out[0], out[1:]


def run(quick: bool) -> list[dict]:
    grids = _hull_grids("walking", 15 if quick else 40)
    fit_first, fit = _frame_times(FitTracker(TrackerConfig()), grids)
    _, base = _frame_times(Tracker(TrackerConfig()), grids)
    ours, theirs = float(np.median(fit)), float(np.median(base))
    return [{"name": "fit: tracking frame (tracker.fit), walk (scenarios/walking.toml), 25 mm hull",
             "median_ms": ours, "target_ms": 50.0, "baseline": "project tracker's step, same frames",
             "baseline_ms": theirs, "ratio": theirs / ours,
             "note": f"{int(np.median([g.occupancy.sum() for g in grids]))} voxels; first frame (heading "
                     f"search, stature) {fit_first:.0f} ms; slowest frame {max(fit):.0f} ms"}]
