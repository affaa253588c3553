"""The part template's restart (``labeling._fit_part``, switch ``part_fit_restart``) against an
eroded part and against a lost one.

A segmentation that erodes one view carves a forearm down to a few voxels; the template fitted
from the prediction then holds less than half the part's flesh, as it does when the prediction
lost the limb. Before session 12 the restart from the limb voxels' centroid then won by any
number of voxels, and on held-out 2 px captures it swung 255 of 506 parts onto flesh and ghost
volume beside them (the forearm folded back along the upper arm, 105-150° off) against 162 it put
right. The restart must now find a part itself: at least ``RESTART_BELOW`` of its flesh.

Cross-check: the chosen template's axis against the axis the voxels were built along.
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker.labeling import RESTART_BELOW, _fit_part, _flesh_voxels

S = 0.025                      # voxel (m)
RADIUS = 0.03                  # a forearm's (m)
LENGTH = 0.25
LAM = np.array([RADIUS, RADIUS, LENGTH / 2])


def _cylinder(anchor, axis, length, radius, rng, keep=1.0):
    """Returns the lattice points (voxel centres) within radius of the segment from anchor along
    axis, a random fraction keep of them (an eroded part)."""
    span = length + radius
    g = np.arange(-span, span + S / 2, S)
    P = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + anchor
    d = P - anchor
    t = d @ axis
    perp = np.linalg.norm(d - t[:, None] * axis, axis=1)
    P = P[(t >= 0) & (t <= length) & (perp <= radius)]
    return P[rng.random(len(P)) < keep]


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_eroded_part_keeps_its_prediction_against_a_smaller_blob(seed):
    rng = np.random.default_rng(seed)
    flesh = _flesh_voxels(LAM, S)
    anchor = np.zeros(3)
    true_axis = np.array([0.0, 1.0, 0.0])
    part = _cylinder(anchor, true_axis, LENGTH, RADIUS, rng, keep=0.2)            # eroded: 20 %
    blob_axis = np.array([-1.0, -0.3, 0.0]) / np.hypot(1.0, 0.3)                  # folded back
    blob = _cylinder(anchor + 0.08 * blob_axis, blob_axis, 0.11, RADIUS, rng)     # flesh beside it
    pts = np.vstack([part, blob])
    for restart in (False, True):
        t, held = _fit_part(pts, anchor, true_axis, LENGTH, RADIUS + S, restart=restart, flesh=flesh)
        if restart:
            alt, alt_held = _fit_part(pts, anchor, blob_axis, LENGTH, RADIUS + S, restart=False, flesh=flesh)
            # the premise: the blob holds more than the eroded part, less than half a part's flesh
            assert held.sum() < alt_held.sum() < RESTART_BELOW * flesh
        assert _angle(t.axis, true_axis) < 15.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lost_part_is_found_where_a_whole_one_lies(seed):
    rng = np.random.default_rng(seed)
    flesh = _flesh_voxels(LAM, S)
    anchor = np.zeros(3)
    true_axis = np.array([0.6, 0.0, -0.8])
    pts = _cylinder(anchor, true_axis, LENGTH, RADIUS, rng, keep=0.9)
    pred = -true_axis                                                             # swung away
    t0, held0 = _fit_part(pts, anchor, pred, LENGTH, RADIUS + S, restart=False, flesh=flesh)
    assert held0.sum() == 0                                  # the premise: the prediction holds none of it
    t, held = _fit_part(pts, anchor, pred, LENGTH, RADIUS + S, restart=True, flesh=flesh)
    assert held.sum() >= RESTART_BELOW * flesh
    assert _angle(t.axis, true_axis) < 15.0
