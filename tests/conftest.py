"""Shared fixtures and helpers: subjects of the paper's Fig. 11, random states within the limits,
a sequence's exact voxels and the lengths a tracker learns from them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: the shared CMU clips (``../shared/mocap`` beside the repository); tests that need them skip
#: where that folder is absent
CLIPS_PRESENT = (REPO / ".." / "shared" / "mocap" / "cmu_131_01_walk.bvh").exists()
needs_clips = pytest.mark.skipif(not CLIPS_PRESENT, reason="shared CMU clips not present")


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """Returns (n, 23) states: any torso pose, angles uniform within their limits."""
    from tracker.body import angle_limits
    lo, hi = angle_limits()
    t = rng.uniform([-1.5, -1.5, 0.5], [1.5, 1.5, 1.5], size=(n, 3))
    q = rng.normal(size=(n, 4)) * rng.uniform(0.3, 3.0, size=(n, 1))   # not unit on purpose
    th = rng.uniform(lo, hi, size=(n, 16))
    return np.hstack([t, q, th])


@pytest.fixture(scope="session")
def fig11_subjects():
    """Returns subjects at the smallest, a middle and the largest stature of Fig. 11."""
    from bench.scenario import SubjectConfig
    from bench.world.subject import FIG11_STATURES_MM, make_subject
    return [make_subject(SubjectConfig(height_mm=h), seed=i)
            for i, h in enumerate((FIG11_STATURES_MM[0], FIG11_STATURES_MM[2], FIG11_STATURES_MM[-1]))]


def exact_grids(seq, voxel: float) -> list:
    """Returns the humanoid's exact voxels (``bench.sensing.geom_voxels.voxelize_geoms``, no
    visual hull) of every frame of seq (a ``bench.world.sequence`` sequence), in a 3 x 3 m box
    about the start's horizontal position, from 5 cm below the floor to 2.3 m."""
    from bench.sensing.geom_voxels import voxelize_geoms
    c = seq.states[0, :3]
    bounds = np.array([c[0] - 1.5, c[1] - 1.5, -0.05]), np.array([c[0] + 1.5, c[1] + 1.5, 2.3])
    return [voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[f], seq.geom_xmat[f], bounds, voxel)[0]
            for f in range(len(seq.times))]


def length_errors(grids, body, config, parts) -> np.ndarray:
    """Returns (frames, len(parts)): each part's relative length error, per frame, of a
    ``tracker.Tracker(config)`` stepped through grids, against the true body."""
    from tracker.tracker import Tracker
    tr = Tracker(config)
    out = []
    for g in grids:
        b = tr.step(g).body
        out.append([b.length(p) / body.length(p) - 1.0 for p in parts])
    return np.array(out)
