"""Shared fixtures: subjects of the paper's Fig. 11 and random states within the limits."""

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
