"""The measured neck at the head's end (switch ``neck_at_head_end``, ``labeling.neck_at_head_end``).

The head's border voxels lie on the head sphere, which is cut a voxel wider than the head, so
their mean lies up to a voxel beyond the head's end, and the torso hangs from it. Cross-checked
against the humanoid's own neck (MuJoCo) on a rendered walk, labeled from the true previous
state: measured when the switch was made, the neck's mean vertical error went -7.5 -> +0.5 mm
at 25 mm voxels and -19.4 -> +2.3 mm at 40 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import load_scenario
from bench.sensing.capture import Capture
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker.body import POINT_INDEX
from tracker.labeling import label_paper, neck_at_head_end
from tracker.voxels import VoxelSet

FIRST = 12                     # the acquisition pose is held until about frame 10


def test_a_far_border_mean_comes_to_the_head_end_and_a_near_one_stays():
    c = np.array([0.1, -0.2, 1.6])
    d = np.array([0.2, -0.1, -1.0]) / np.linalg.norm([0.2, -0.1, -1.0])
    far = neck_at_head_end(c, c + 0.14 * d, 0.11)
    assert np.allclose(far, c + 0.11 * d)
    near = c + 0.07 * d                      # a bowed head's chin on the chest: nearer the centre
    assert np.array_equal(neck_at_head_end(c, near, 0.11), near)


@pytest.mark.slow
@pytest.mark.parametrize("voxel_mm", [25, 40])
def test_the_neck_is_no_longer_hung_a_voxel_low(voxel_mm):
    s = load_scenario("scenarios/walking.toml", ["frames=30", "subject.height_mm=1680", "subject.variation=0.05", "seed=43",
                                                 "motion.radius_m=0.75", f"voxels.size_mm={voxel_mm}"])
    seq = generate_sequence(s)
    grids = [VoxelSet(fr.hull.grid) for fr in Capture(s, seq).frames()]
    err = {}
    for on in (False, True):
        cfg = TrackerConfig(neck_at_head_end=on).resolved()
        e = []
        for f in range(FIRST, len(grids)):
            fl = label_paper(grids[f], seq.subject.body, seq.states[f - 1], head_search_radius=cfg.head_search_radius_m,
                             limb_gate=cfg.limb_gate, switches=cfg)
            if fl.measured[POINT_INDEX["neck"]]:
                e.append(fl.points[POINT_INDEX["neck"]] - seq.points[f][POINT_INDEX["neck"]])
        assert len(e) >= 15
        err[on] = np.array(e)
    s_m = voxel_mm / 1000.0
    assert err[False][:, 2].mean() < -0.25 * s_m, "the premise: the border's mean lies below the neck"
    assert abs(err[True][:, 2].mean()) < 0.15 * s_m
    assert np.linalg.norm(err[True], axis=1).mean() < np.linalg.norm(err[False], axis=1).mean()
