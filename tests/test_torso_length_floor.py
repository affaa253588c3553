"""The torso's length at acquisition (switch ``torso_length_floor``, ``anthropometry.LENGTH_FLOOR``).

The torso template grows a voxel at a time in length and across; a length step needs its slab
filled to ``templates.GROW_FILL`` of the cross-section grown so far. The cross-section grows to
the chest (on a visual hull wider and deeper than the body), and the waist below it is narrower:
on a walk's first frame the growth stopped at 0.28 m of a 0.62 m torso, the lower torso and both
legs came out as one limb and the arm was taken for a leg. With the floor the length grows to at
least 1 - 3 LENGTH_CV of the stature's average torso whatever the fill, then by the fill as
before. Checked on a voxel body built from boxes, cylinders and balls (its torso length known by
construction): a chest as wide as the hull makes it, a waist half as full, hips and two legs.
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker import TrackerConfig
from tracker import acquisition as A
from tracker import anthropometry as anth
from tracker.grid import VoxelGrid
from tracker.voxels import VoxelSet

S = 0.025
NECK_Z, HIP_Z = 1.45, 0.93          # the torso runs from the neck joint down to the hips' bottom


def _body() -> VoxelSet:
    g = VoxelGrid.empty_like((-1.0, -1.0, 0.0), (1.0, 1.0, 1.9), S)
    X = g.centers(np.argwhere(np.ones(g.shape, bool)))
    x, y, z = X.T
    ell = lambda a, b: (x / a) ** 2 + (y / b) ** 2 <= 1.0
    occ = ell(0.15, 0.20) & (z <= NECK_Z) & (z > 1.15)                  # chest (hull-wide)
    occ |= ell(0.10, 0.15) & (z <= 1.15) & (z > 1.05)                   # waist: half the chest's area
    occ |= ell(0.13, 0.18) & (z <= 1.05) & (z > HIP_Z)                  # hips
    occ |= (np.hypot(x, y) <= 0.05) & (z > NECK_Z) & (z <= NECK_Z + 0.08)            # neck
    occ |= np.linalg.norm(X - [0.0, 0.0, NECK_Z + 0.17], axis=1) <= 0.10            # head
    for side in (-1.0, 1.0):
        occ |= (np.hypot(x, y - side * 0.09) <= 0.065) & (z <= HIP_Z + 0.02) & (z > 0.05)   # legs
        occ |= (np.hypot(x, z - 1.38) <= 0.045) & (side * y > 0.18) & (side * y < 0.85)    # arms
    return VoxelSet(VoxelGrid(occ.reshape(g.shape), g.origin, S))


@pytest.fixture(scope="module")
def fits():
    vs = _body()
    out = {}
    for floor in (False, True):
        c = TrackerConfig(torso_length_floor=floor).resolved()
        head = A.find_head_part(vs, c.head_min_diameter_m, c.head_max_diameter_m, c)
        torso = A.fit_torso(vs, head, c)
        limbs, _ = A.find_limbs(vs, head, torso, c)
        out[floor] = (head, torso, limbs)
    return out


def _true_length(head) -> float:
    return float(np.linalg.norm(head.neck - [0.0, 0.0, HIP_Z]))


def test_without_the_floor_the_waist_stops_the_growth(fits):
    head, torso, limbs = fits[False]
    assert torso.template.length < 0.75 * _true_length(head)
    assert len(limbs) < 4                          # the lower torso and the legs: one "limb"


def test_with_the_floor_the_torso_reaches_the_hips_and_four_limbs_are_found(fits):
    head, torso, limbs = fits[True]
    true_length = _true_length(head)
    floor = anth.LENGTH_FLOOR * anth.average_body(torso.stature).length("torso")
    assert torso.template.length >= floor - S
    assert abs(torso.template.length - true_length) <= 2 * S      # the fill then stops it at the legs
    assert sorted(L.kind for L in limbs) == ["arm", "arm", "leg", "leg"]
