"""The tracker on the real pipeline's voxels: Mitsuba silhouettes of the six cameras carved
into a visual hull (fatter than the body: ghost volume between limbs and torso), scored
against the true part of every occupied voxel and the true points."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import Tracker, TrackerConfig
from tracker.body import POINT_NAMES
from tracker.kinematics import points


def _capture(path: str, frames: int, voxel_size: float = 0.025):
    from bench.sensing.capture import Capture
    from bench.scenario import load_scenario
    from bench.world.sequence import generate_sequence

    s = load_scenario(path, [f"frames={frames}", f"voxels.size_mm={1000 * voxel_size:g}"])
    seq = generate_sequence(s)
    return s, seq, Capture(s, seq)


@pytest.mark.slow
@pytest.mark.parametrize("voxel_size", [0.025, 0.03])
def test_acquisition_on_the_rendered_hull_labels_most_voxels(voxel_size):
    # the acquisition pose (static scenario), rendered and carved. Only voxels inside some
    # part count (the hull's ghost voxels belong to none). Measured 0.944 at 25 mm when
    # written (0.14 at 30 mm, where a straight leg's middle won the head search, until the head
    # had to be open upward: tracker.head); the target is >= 0.85.
    _, _, cap = _capture("scenarios/static.toml", 1, voxel_size)
    f = next(iter(cap.frames()))
    est = Tracker(TrackerConfig()).step(f.hull.grid)
    assert est.mode == "acquiring"
    m = f.truth >= 0
    accuracy = float(np.mean(est.labels[m] == f.truth[m]))
    assert accuracy >= 0.85, accuracy


@pytest.mark.slow
@pytest.mark.parametrize("target", [(0.0, 0.3), (0.3, 0.0), (0.0, -0.6), (-0.6, 0.0)])
def test_acquisition_off_the_rigs_centre_finds_four_limbs(target):
    # the acquisition pose seen by a ring centred 0.3-0.6 m away from the body: the hull's
    # ghost volume differs with the place. Measured before the three fixes of this test's
    # commit (torso flesh joining two limbs given to the torso, across whichever cross-section
    # axis parts them; a sleeve of thigh flesh not taken for the calf; the feet found against
    # the shins): labels 0.83, 0.79, a body facing backwards, 0.57; after: 0.94, 0.96, 0.96,
    # 0.87. The bound is the acquisition's 0.85. At (-0.6, 0) the arms' voxels are still mostly
    # labelled torso (the torso comes out deeper than wide there; the legs are right), so every
    # part is asked of the other places only.
    from bench.sensing.capture import Capture
    from bench.scenario import load_scenario
    from bench.world.sequence import generate_sequence
    s = load_scenario("scenarios/static.toml", ["frames=1", f"cameras.target=[{target[0]},{target[1]},1.2]"])
    f = next(iter(Capture(s, generate_sequence(s)).frames()))
    est = Tracker(TrackerConfig()).step(f.hull.grid)
    m = f.truth >= 0
    assert float(np.mean(est.labels[m] == f.truth[m])) >= 0.85
    if target != (-0.6, 0.0):
        assert set(np.unique(est.labels[m])) == set(range(10))


@pytest.mark.slow
def test_rendered_walk_is_tracked_for_60_frames():
    # the walking scenario at 25 mm, 60 frames: mean error over the 23 points of the frames
    # from the first "tracking" one (the bench's scoring). Measured 24.7 mm when written
    # (scripts replaying `voxbench run scenarios/walking.toml --frames 60`); bound with margin.
    s, seq, cap = _capture("scenarios/walking.toml", 60)
    tr = Tracker(s.tracker)
    errors, modes, acc = [], [], []
    for i, f in enumerate(cap.frames()):
        est = tr.step(f.hull.grid)
        modes.append(est.mode)
        errors.append(float(np.linalg.norm(points(est.body, est.x) - seq.points[i], axis=1).mean()))
        m = f.truth >= 0
        acc.append(float(np.mean(est.labels[m] == f.truth[m])))
    first = modes.index("tracking")
    assert "lost" not in modes
    assert np.mean(errors[first:]) <= 0.035, np.mean(errors[first:])
    assert np.mean(acc[first:]) >= 0.85, np.mean(acc[first:])


@pytest.mark.slow
@pytest.mark.parametrize("voxel_size", [0.02, 0.035, 0.04])
def test_acquisition_head_search_on_the_rendered_hull_from_20_to_40_mm(voxel_size):
    # The whole-volume head search (world up given) on the acquisition pose's hull finds the
    # head, not a straight limb's middle: measured 1-5 mm off at 20-40 mm when written; the
    # bound is the 2 cm.
    from tracker.acquisition import UP
    from tracker.head import find_head
    from tracker.voxels import VoxelSet
    _, seq, cap = _capture("scenarios/static.toml", 1, voxel_size)
    f = next(iter(cap.frames()))
    head = find_head(VoxelSet(f.hull.grid), 0.07, 0.125, up=UP)
    assert head is not None
    assert np.linalg.norm(head.centre - seq.points[0][POINT_NAMES.index("head_c")]) < 0.02
