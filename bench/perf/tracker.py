"""Benchmark: the tracker at 25 mm voxels of a walk (targets: a tracking step, labeling +
EKF, <= 10 ms; acquisition <= 200 ms).

The tracking step is timed frame by frame along the walk (the tracker's own ``timings_ms``
label + ekf, medians over the frames); the baseline, measured in the same run, is the
paper's earlier Mahalanobis labeling (``[tracker] labeling = "mahalanobis"``) on the same
frames. Acquisition is timed on the first frame with a fresh tracker each call.
"""

from __future__ import annotations

import time

import numpy as np

from bench.perf.timing import median_time
from bench.scenario import MotionConfig, Scenario
from bench.sensing.geom_voxels import voxelize_geoms
from bench.world.sequence import generate_sequence
from tracker import Tracker, TrackerConfig

__all__ = ["run"]


def _walk_grids(n: int, voxel_size: float):
    seq = generate_sequence(Scenario(frames=n, fps=10.0, motion=MotionConfig(kind="walk")))
    grids = []
    for i in range(n):
        c = seq.states[i, :3]
        lo = np.array([c[0] - 1.2, c[1] - 1.2, -0.05])
        hi = np.array([c[0] + 1.2, c[1] + 1.2, 2.3])
        grids.append(voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i], (lo, hi),
                                    voxel_size)[0])
    return grids


def _step_times(grids, labeling: str) -> tuple[float, float]:
    """Returns the median (label + ekf, whole step) ms over the frames after the first."""
    tr = Tracker(TrackerConfig(labeling=labeling))
    tr.step(grids[0])
    le, whole = [], []
    for g in grids[1:]:
        t0 = time.perf_counter()
        est = tr.step(g)
        whole.append(1e3 * (time.perf_counter() - t0))
        if est.mode in ("tracking", "refining"):
            le.append(est.timings_ms["label"] + est.timings_ms["ekf"])
    return float(np.median(le)) if le else float("nan"), float(np.median(whole))


def run(quick: bool) -> list[dict]:
    n = 25 if quick else 100
    grids = _walk_grids(n, 0.025)
    ours, ours_whole = _step_times(grids, "paper")
    base, _ = _step_times(grids, "mahalanobis")
    acq = median_time(lambda: Tracker(TrackerConfig()).step(grids[0]), 5 if quick else 20, warmup=1)
    M = int(grids[0].occupancy.sum())
    return [
        {"name": "tracker: tracking step (labeling + EKF), walk, 25 mm", "median_ms": ours,
         "target_ms": 10.0, "baseline": "Mahalanobis labeling + EKF", "baseline_ms": base,
         "ratio": base / ours, "note": f"{M} voxels; whole step incl. lost test {ours_whole:.1f} ms"},
        {"name": "tracker: acquisition (first frame), 25 mm", "median_ms": acq, "target_ms": 200.0,
         "note": f"{M} voxels, includes the first labeling"},
    ]
