"""The head search's memory is bounded by chunking its candidates, and chunking changes no
result (issue 11: 5 mm voxels needed 69 GiB in one (n, K) array)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import head
from tracker.head import UP, find_head
from tracker.voxels import VoxelSet


def _unchunked_scores(vs, surf, cand, rin, rout, rcol):
    """The crust score as it was before chunking (the oracle), verbatim."""
    off, dist, dbin = head._stencil(vs.voxel_size, rcol)
    R = int(np.max(np.abs(off)))
    padded = vs.padded_lookup(R)
    strides = np.array([padded.shape[1] * padded.shape[2], padded.shape[2], 1])
    base = (vs.local[cand] + R) @ strides
    nb = padded.ravel()[base[:, None] + (off @ strides)[None, :]]
    occ = nb >= 0
    surf_ext = np.concatenate([surf, [False]])
    in_crust = surf_ext[nb] & occ & (dist > rin) & (dist <= rout)
    in_collar = occ & (dist > rout)
    n = len(cand)
    code = np.arange(n)[:, None] * 26 + dbin[None, :]
    s_b = np.bincount(code[in_crust], minlength=26 * n).reshape(n, 26)
    o_b = np.bincount(code[in_collar], minlength=26 * n).reshape(n, 26)
    crust = s_b.sum(axis=1)
    open_bins = ((s_b > 0) & (o_b == 0)).sum(axis=1)
    tie = crust / (crust.max() + 1.0)
    return open_bins + tie, crust


def _person(voxel_size: float) -> VoxelSet:
    """A blobby standing person: an ellipsoid torso, a ball head, two legs."""
    from tracker.grid import VoxelGrid
    g = VoxelGrid.empty_like((-0.6, -0.6, 0.0), (0.6, 0.6, 2.0), voxel_size)
    c = g.origin + (np.indices(g.shape).reshape(3, -1).T + 0.5) * g.voxel_size
    torso = ((c[:, 0] / 0.12) ** 2 + (c[:, 1] / 0.18) ** 2 + ((c[:, 2] - 1.25) / 0.32) ** 2) <= 1
    head_ = np.linalg.norm(c - [0.0, 0.0, 1.72], axis=1) <= 0.11
    legs = ((np.abs(np.abs(c[:, 1]) - 0.09) <= 0.06) & (np.abs(c[:, 0]) <= 0.06) & (c[:, 2] <= 0.95))
    rng = np.random.default_rng(11)
    noise = rng.random(len(c)) < 0.002              # a few stray voxels
    occ = (torso | head_ | legs | noise).reshape(g.shape)
    return VoxelSet(VoxelGrid(occ, g.origin, g.voxel_size))


@pytest.fixture(scope="module")
def person():
    """The blobby person on a 30 mm grid."""
    return _person(0.03)


@pytest.mark.parametrize("chunk", [1, 7 * 1000, 1 << 22])
def test_chunked_scores_equal_the_unchunked_ones_bit_for_bit(person, monkeypatch, chunk):
    vs = person
    s = vs.voxel_size
    r_in, r_out = 0.08, 0.125
    rin, rout = max(r_in - s, 0.0), r_out + 0.5 * s
    rcol = rout + max(1.5 * s, 0.3 * rout)
    cand = np.arange(vs.M)
    want = _unchunked_scores(vs, vs.surface(), cand, rin, rout, rcol)
    monkeypatch.setattr(head, "SCORE_CHUNK_ELEMENTS", chunk)
    got = head._scores(vs, *head._state_box(vs, rcol), cand, rin, rout, rcol)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


@pytest.mark.parametrize("voxel_size, r_in, r_out", [(0.03, 0.125, 0.125), (0.06, 0.08, 0.125), (0.12, 0.08, 0.125)])
def test_scores_equal_the_unchunked_ones_at_other_sizes(voxel_size, r_in, r_out):
    # coarse voxels and a crust of zero width: few lattice offsets per direction bin
    vs = _person(voxel_size)
    s = vs.voxel_size
    rin, rout = max(r_in - s, 0.0), r_out + 0.5 * s
    rcol = rout + max(1.5 * s, 0.3 * rout)
    cand = np.arange(vs.M)
    want = _unchunked_scores(vs, vs.surface(), cand, rin, rout, rcol)
    got = head._scores(vs, *head._state_box(vs, rcol), cand, rin, rout, rcol)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_find_head_is_unchanged_by_the_chunk_size(person, monkeypatch):
    ref = find_head(person, 0.08, 0.125, up=UP)
    assert np.linalg.norm(ref.centre - [0.0, 0.0, 1.72]) < 0.03      # it finds the ball head
    monkeypatch.setattr(head, "SCORE_CHUNK_ELEMENTS", 5000)
    got = find_head(person, 0.08, 0.125, up=UP)
    np.testing.assert_array_equal(got.centre, ref.centre)
    np.testing.assert_array_equal(got.mask, ref.mask)
    assert (got.score, got.open_bins) == (ref.score, ref.open_bins)


def test_the_score_holds_at_most_one_chunk_at_a_time(person, monkeypatch):
    # tracemalloc sees numpy's buffers: the peak of a small chunk stays far below one (n, K) array
    import tracemalloc
    vs = person
    s = vs.voxel_size
    rin, rout = 0.05, 0.125 + 0.5 * s
    rcol = rout + max(1.5 * s, 0.3 * rout)
    cand = np.arange(vs.M)
    K = len(head._stencil(s, rcol)[0])
    box, R = head._state_box(vs, rcol)              # built outside the measurement
    monkeypatch.setattr(head, "SCORE_CHUNK_ELEMENTS", 20 * K)
    tracemalloc.start()
    head._scores(vs, box, R, cand, rin, rout, rcol)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(cand) * K * 8 > 20 * peak           # one (n, K) int64 array alone would be 20x the peak
    assert peak < 40 * 20 * K + 200 * len(cand)     # ~30 bytes per pair of the chunk, plus per-candidate rows
