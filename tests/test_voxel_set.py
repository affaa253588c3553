"""VoxelSet's fast look-ups give what the plain formulas over every voxel give, bit for bit (the
tracker's estimates must not move when a look-up is made faster)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.grid import VoxelGrid
from tracker.voxels import VoxelSet


def _random_set(rng: np.random.Generator, voxel_size: float, fill: float) -> VoxelSet:
    occ = rng.random((14, 11, 17)) < fill
    return VoxelSet(VoxelGrid(occ, np.array([-0.4, 0.3, 0.0]), voxel_size))


@pytest.mark.parametrize("fill", [0.05, 0.5, 0.95])
def test_surface_is_the_voxels_with_an_empty_six_neighbour(fill):
    vs = _random_set(np.random.default_rng(3), 0.025, fill)
    want = (vs.neighbours(6) < 0).any(axis=1)
    np.testing.assert_array_equal(vs.surface(), want)


def test_distances_equal_the_norm_of_the_rows():
    rng = np.random.default_rng(5)
    vs = _random_set(rng, 0.025, 0.3)
    for p in rng.uniform(-1.0, 1.0, (20, 3)):
        np.testing.assert_array_equal(vs.distances(p), np.linalg.norm(vs.pts - p, axis=1))
        np.testing.assert_array_equal(vs.squared_distances(p), np.sum((vs.pts - p) ** 2, axis=1))


@pytest.mark.parametrize("fill", [0.01, 0.05, 0.6])
def test_nearest_is_the_first_argmin_over_every_voxel(fill):
    rng = np.random.default_rng(7)
    # voxels of 0.25 m at the origin: centres and midpoints are exact in binary, so exact ties
    # between voxels (a point half-way between centres) occur and the first must win
    vs = VoxelSet(VoxelGrid(rng.random((9, 8, 10)) < fill, np.zeros(3), 0.25))
    assert vs.M > 0
    inside = rng.uniform(-0.5, 2.7, (300, 3))
    halfway = np.floor(rng.uniform(0, 8, (100, 3))) * 0.25 + rng.integers(0, 2, (100, 3)) * 0.125
    for p in np.concatenate([inside, halfway, vs.pts[:20] + 0.125]):
        assert vs.nearest(p) == int(np.argmin(np.sum((vs.pts - p) ** 2, axis=1)))


@pytest.mark.parametrize("fill", [0.05, 0.5, 0.95])
def test_touching_is_the_look_up_of_the_26_neighbours(fill):
    rng = np.random.default_rng(13)
    vs = _random_set(rng, 0.025, fill)
    # the oracle's neighbours from a second set (the first then has none cached, as in tracking)
    nb = np.concatenate([VoxelSet(vs.grid).neighbours(26), np.full((1, 26), -1)])   # row -1: none
    for fa, fb in ((0.02, 0.3), (0.6, 0.3), (0.9, 0.9), (1.0, 0.0)):
        a, b = rng.random(vs.M) < fa, rng.random(vs.M) < fb           # overlapping masks too
        bb = np.concatenate([b, [False]])
        want = a & bb[nb[:vs.M]].any(axis=1)
        np.testing.assert_array_equal(vs.touching(a, b), want)


@pytest.mark.parametrize("fill", [0.05, 0.5, 0.95])
def test_components_are_the_labels_of_the_whole_box(fill):
    from scipy import ndimage
    rng = np.random.default_rng(11)
    vs = _random_set(rng, 0.025, fill)
    for frac in (0.0, 0.002, 0.1, 0.5, 1.0):
        mask = rng.random(vs.M) < frac
        box = np.zeros(vs.lookup.shape, bool)
        box[tuple(vs.local[mask].T)] = True
        lab, n = ndimage.label(box, structure=np.ones((3, 3, 3), bool))
        want = lab[tuple(vs.local.T)]
        want[~mask] = 0
        got, n_got = vs.components(mask)
        assert n_got == n
        np.testing.assert_array_equal(got, want)            # the same numbering too
