"""The bounds the labeling and the limb repair put on a limb, against the bench's geometry:
every voxel of a true limb lies within the limb's reach of its joint, a limb posed on its
voxels is supported by them and one posed in empty space is not; and the occupancy look-up
they use against a brute-force search."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sensing.geom_voxels import voxelize_geoms
from bench.scenario import MotionConfig, Scenario, SubjectConfig
from bench.world.sequence import generate_sequence
from tracker.body import PART_INDEX, POINT_INDEX, T
from tracker.grid import VoxelGrid
from tracker.labeling import LIMBS, _limb_reach
from tracker.tracker import _LIMB_INDEX, REPAIR_SUPPORT, _limb_support
from tracker.voxels import VoxelSet

VOXEL = 0.025


@pytest.fixture(scope="module")
def poses():
    """(grid, true part label per occupied voxel, true points, true state, true body) of a
    dancing subject 6 % off the table, every fourth of 16 frames (arms raised and bent)."""
    s = Scenario(frames=16, fps=10.0, motion=MotionConfig(kind="dance"),
                 subject=SubjectConfig(height_mm=1720.0, variation=0.06), seed=41)
    seq = generate_sequence(s)
    out = []
    for i in range(0, 16, 4):
        c = seq.states[i, :3]
        lo, hi = np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])
        grid, lab = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i], (lo, hi), VOXEL)
        out.append((grid, lab[tuple(grid.occupied_indices().T)], seq.points[i], seq.states[i], seq.subject.body))
    return out


def test_every_true_limb_voxel_lies_within_the_limbs_reach(poses):
    for grid, lab, pts_true, _x, body in poses:
        reach = _limb_reach(body, VOXEL)
        pts = grid.occupied_points()
        for k, (limb, (up, low, j0, _j1, _j2)) in enumerate(LIMBS.items()):
            mine = np.isin(lab, [PART_INDEX[up], PART_INDEX[low]])
            far = np.linalg.norm(pts[mine] - pts_true[POINT_INDEX[j0]], axis=1).max()
            assert far <= reach[k], (limb, far, reach[k])
            # and the bound is not loose: the limb's far end reaches most of the way to it
            assert far >= 0.7 * reach[k], (limb, far, reach[k])


def test_a_limb_on_its_voxels_is_supported_and_one_in_empty_space_is_not(poses):
    grid, _lab, _p, x, body = poses[1]
    vs = VoxelSet(grid)
    for limb, (pidx, aidx) in _LIMB_INDEX.items():
        assert _limb_support(body, x, pidx, vs) >= REPAIR_SUPPORT, limb
    # the same pose a metre in front: nothing occupied there (inside the grid)
    away = x.copy()
    away[T] += np.array([1.1, 0.0, 0.0])
    for limb, (pidx, aidx) in _LIMB_INDEX.items():
        assert _limb_support(body, away, pidx, vs) == 0.0, limb


def test_occupied_near_equals_a_brute_force_search():
    rng = np.random.default_rng(2)
    occ = rng.random((14, 11, 9)) < 0.06
    grid = VoxelGrid(occupancy=occ, origin=np.array([-0.3, 0.2, 0.0]), voxel_size=0.05)
    vs = VoxelSet(grid)
    pts = grid.origin + rng.uniform(-0.2, 0.9, size=(400, 3))
    for reach in (0, 1, 2):
        got = vs.occupied_near(pts, reach)
        ijk = np.floor((pts - grid.origin) / grid.voxel_size).astype(int)
        occ_idx = np.argwhere(occ)
        want = np.array([bool(np.any(np.all(np.abs(occ_idx - q) <= reach, axis=1))) for q in ijk])
        assert np.array_equal(got, want), reach
