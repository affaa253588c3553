"""The widths learned over the first frames (switches ``width_refinement`` and, for the head's
radius and half-length, ``head_refinement``; ``Tracker._refine_widths``).

Acquisition measures the torso's width and the limb radii on one frame; a silhouette dilated in
that frame (segmentation noise: noise.toml's 2 px walks had limb radii +30 %) makes every width of
the run wrong, and so does the head measured on that frame. With the switches each of the first
``width_frames`` frames is measured the same way and the widths are their median. Checked on a
walking humanoid's exact voxels (``voxelize_geoms``, no visual hull): the first frame dilated by a voxel, the next ones clean, against the humanoid's
true widths and the clean first frame's acquisition.
"""

from __future__ import annotations

import pytest
from scipy import ndimage

from bench.scenario import MotionConfig, Scenario
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker.grid import VoxelGrid
from tracker.body_measures import widths_of as _widths_of, with_widths as _with_widths
from tracker.tracker import Tracker

from conftest import exact_grids

VOXEL = 0.025
FRAMES = TrackerConfig().width_frames
KEYS = ("upper_arm", "lower_arm", "thigh", "calf")
HEAD = ("head_radius", "head_half_length")


@pytest.fixture(scope="module")
def grids():
    seq = generate_sequence(Scenario(frames=FRAMES + 2, fps=10.0, motion=MotionConfig(kind="walk")))
    out = exact_grids(seq, VOXEL)
    g = out[0]
    fat = VoxelGrid(ndimage.binary_dilation(g.occupancy, ndimage.generate_binary_structure(3, 1)), g.origin,
                    g.voxel_size)
    return out, fat, seq.subject.body


def _run(frames, on: bool, head: bool | None = None) -> list[dict]:
    tr = Tracker(TrackerConfig(width_refinement=on, head_refinement=on if head is None else head))
    out = []
    for g in frames:
        tr.step(g)
        out.append(_widths_of(tr.body))
    return out


def _err(w: dict, true: dict) -> dict:
    return {k: abs(w[k] / true[k] - 1.0) for k in true}


def test_the_median_over_the_first_frames_undoes_a_dilated_first_frame(grids):
    clean, fat, body = grids
    true = _widths_of(body)
    frames = [fat, *clean[1:]]
    on, off = _run(frames, True), _run(frames, False)
    reference = _run(clean[:1], False)[0]           # the clean first frame's acquisition
    fat_acq = off[0]
    assert on[0] == fat_acq                          # acquisition itself is the same
    assert off[-1] == fat_acq                        # without the switch nothing changes
    for k in (*KEYS, "torso", *HEAD):
        # the dilation fattens every width; after width_frames frames each is nearer the truth
        # than the dilated frame's, and no farther from it than the clean frame's acquisition
        # plus a quarter voxel (measured: upper arm +5 %, forearm -15 %, thigh -1 %, calf +10 %,
        # torso width +8 %, head radius 0 %, half-length -3 %; the clean acquisition +16, -13,
        # -0, 0, +6, 0, -3 %)
        assert fat_acq[k] > reference[k] + 0.2 * VOXEL
        assert _err(on[-1], true)[k] < _err(fat_acq, true)[k]
        assert abs(on[-1][k] - true[k]) <= abs(reference[k] - true[k]) + 0.25 * VOXEL
    # the widths change once, when the last of the width_frames frames is measured
    assert all(w == fat_acq for w in on[:FRAMES - 1]) and on[FRAMES] == on[-1] != fat_acq


def test_each_switch_refines_only_its_own_widths(grids):
    clean, fat, _body = grids
    frames = [fat, *clean[1:]]
    fat_acq = _run(frames[:1], False)[0]
    head_only, widths_only = _run(frames, False, True)[-1], _run(frames, True, False)[-1]
    for k in (*KEYS, "torso"):
        assert head_only[k] == fat_acq[k] and widths_only[k] != fat_acq[k]
    for k in HEAD:
        assert widths_only[k] == fat_acq[k] and head_only[k] != fat_acq[k]


def test_widths_round_trip_through_the_body(grids):
    _clean, _fat, body = grids
    w = _widths_of(body)
    assert _widths_of(_with_widths(body, w)) == w
    w2 = {k: v * 1.1 for k, v in w.items()}
    b2 = _with_widths(body, w2)
    assert _widths_of(b2) == pytest.approx(w2)
    assert [b2.length(p) for p in ("torso", "l_thigh", "r_upper_arm")] == \
        [body.length(p) for p in ("torso", "l_thigh", "r_upper_arm")]
    assert b2.half("torso")[0] == body.half("torso")[0]          # the depth is left as acquired
    assert _widths_of(_with_widths(body, {})) == w                 # what is not given is kept
