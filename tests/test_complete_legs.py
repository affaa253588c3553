"""Acquisition refuses a body whose lower legs the hull lost (switch ``complete_legs``).

A segmentation that erodes one view by a few pixels carves a calf away in every view: on
noise.toml's 4 px rows the first frame's hull ended at the knees in 6 of 9 runs. Acquired there,
the model's legs were half their length, the feet that tell the facing were missing, and two runs
were tracked turned round for all 100 frames (MPJPE 370-390 mm). With the switch such a frame is
lost and the next one acquired.

Checked on the humanoid's exact voxels (``voxelize_geoms``) of a walker's first frame, whole and
cut below the true knees (the subject's own, from the tracker's forward kinematics of the true
state), with the switch on and off.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import MotionConfig, Scenario, SubjectConfig
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker.body import POINT_INDEX
from tracker.grid import VoxelGrid
from tracker.kinematics import points as model_points
from tracker.tracker import Tracker

from conftest import exact_grids

VOXEL = 0.025


@pytest.fixture(scope="module")
def walker():
    scen = Scenario(frames=2, fps=10.0, motion=MotionConfig(kind="walk"), subject=SubjectConfig(height_mm=1700.0), seed=3)
    seq = generate_sequence(scen)
    grid = exact_grids(seq, VOXEL)[0]
    p = model_points(seq.subject.body, seq.states[0])
    knee_z = min(p[POINT_INDEX["l_knee"], 2], p[POINT_INDEX["r_knee"], 2])
    occ = grid.occupancy.copy()
    z = grid.origin[2] + (np.arange(occ.shape[2]) + 0.5) * grid.voxel_size
    occ[:, :, z < knee_z] = False
    return grid, VoxelGrid(occ, grid.origin, grid.voxel_size)


def _mode(config: TrackerConfig, *grids) -> list[str]:
    tr = Tracker(config)
    return [tr.step(g).mode for g in grids]


def test_a_body_without_its_lower_legs_is_not_acquired(walker):
    whole, cut = walker
    assert cut.occupancy.sum() < 0.9 * whole.occupancy.sum()       # the premise: the calves are gone
    assert _mode(TrackerConfig(), cut, whole) == ["lost", "acquiring"]


def test_a_whole_body_is_acquired_at_once(walker):
    whole, _cut = walker
    assert _mode(TrackerConfig(), whole) == ["acquiring"]


def test_the_paper_profile_acquires_what_it_is_given(walker):
    _whole, cut = walker
    assert _mode(TrackerConfig(profile="paper"), cut) == ["acquiring"]
    assert _mode(TrackerConfig(complete_legs=False), cut) == ["acquiring"]
