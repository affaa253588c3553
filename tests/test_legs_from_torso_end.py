"""The hips at acquisition when the visual hull fills the crotch (switch ``legs_from_torso_end``).

Standing with the legs apart, the gap between the inner thighs is seen by few views and the hull
fills it: the legs part only well below the hips. Acquisition extends the torso slab by slab
until they part (the paper: "the growing will stop at the place where legs part"), and the hips
were the legs' border with that extended torso: on paper.toml's first frames 200-230 mm below
the true hips, while the model kept the torso's grown length, so that the fit of the model to
its points moved the whole body down ~150 mm. With the switch the extension's voxels go back to
the legs, split midway between them, and the hips lie at the grown torso's end.

Checked on a voxel body built from boxes, cylinders and balls (its hips known by construction):
legs apart from the hips, the space between the thighs filled 0.2 m down.
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker import TrackerConfig
from tracker import acquisition as A
from tracker.grid import VoxelGrid
from tracker.voxels import VoxelSet

S = 0.025
NECK_Z, HIP_Z = 1.45, 0.93          # the torso runs from the neck joint down to the hip joints
HIP_Y = 0.09                         # the hip joints' half-spacing
SPLAY = np.radians(8.0)              # each leg's angle from the vertical, outward
CROTCH = 0.20                        # how far below the hips the hull fills between the thighs


def _body() -> VoxelSet:
    g = VoxelGrid.empty_like((-1.0, -1.0, 0.0), (1.0, 1.0, 1.9), S)
    X = g.centers(np.argwhere(np.ones(g.shape, bool)))
    x, y, z = X.T
    ell = lambda a, b: (x / a) ** 2 + (y / b) ** 2 <= 1.0
    occ = ell(0.12, 0.17) & (z <= NECK_Z) & (z > HIP_Z)                            # torso
    occ |= (np.hypot(x, y) <= 0.05) & (z > NECK_Z) & (z <= NECK_Z + 0.08)            # neck
    occ |= np.linalg.norm(X - [0.0, 0.0, NECK_Z + 0.17], axis=1) <= 0.10            # head
    for side in (-1.0, 1.0):
        # a leg from the hip joint, splayed outward, to the floor: points within its radius
        # of the segment
        d = np.array([0.0, side * np.sin(SPLAY), -np.cos(SPLAY)])
        hip = np.array([0.0, side * HIP_Y, HIP_Z])
        t = np.clip((X - hip) @ d, 0.0, (HIP_Z - 0.05) / np.cos(SPLAY))
        occ |= np.linalg.norm(X - hip - t[:, None] * d, axis=1) <= 0.065
        occ |= (np.hypot(x, z - 1.38) <= 0.045) & (side * y > 0.16) & (side * y < 0.85)    # arms
    # the hull's fill between the thighs, from the hips down CROTCH (front to back of the thighs)
    occ |= (np.abs(x) <= 0.05) & (np.abs(y) <= HIP_Y + np.tan(SPLAY) * (HIP_Z - z)) & (z <= HIP_Z) & (z > HIP_Z - CROTCH)
    return VoxelSet(VoxelGrid(occ.reshape(g.shape), g.origin, S))


@pytest.fixture(scope="module")
def fits():
    vs = _body()
    out = {}
    for on in (False, True):
        c = TrackerConfig(legs_from_torso_end=on).resolved()
        head = A.find_head_part(vs, c.head_min_diameter_m, c.head_max_diameter_m, c)
        torso = A.fit_torso(vs, head, c)
        limbs, _ = A.find_limbs(vs, head, torso, c)
        out[on] = (vs, head, torso, A.place_joints(vs, limbs, c))
    return out


def _hips(limbs) -> np.ndarray:
    return np.array([L.joint for L in limbs if L.kind == "leg"])


def test_the_legs_part_below_the_filled_crotch(fits):
    """Without the switch the hips are where the legs part, near the fill's bottom."""
    vs, head, torso, limbs = fits[False]
    hips = _hips(limbs)
    assert len(hips) == 2
    assert np.all(hips[:, 2] < HIP_Z - 0.6 * CROTCH)


def test_with_the_switch_the_hips_are_at_the_grown_torsos_end(fits):
    vs, head, torso, limbs = fits[True]
    hips = _hips(limbs)
    assert len(hips) == 2
    end_z = float((head.neck + torso.template.length * torso.template.axis)[2])
    assert np.all(np.abs(hips[:, 2] - end_z) <= 2 * S)
    assert np.all(np.abs(hips[:, 2] - HIP_Z) <= 2 * S)              # and at the body's own hips
    assert sorted(np.sign(hips[:, 1])) == [-1.0, 1.0]               # one each side of the midline
    assert np.all(np.abs(np.abs(hips[:, 1]) - HIP_Y) <= 2 * S)


def test_the_crotch_voxels_go_to_the_legs_and_nothing_else_moves(fits):
    """The switch gives the legs the extension's voxels (every voxel of a leg without it is in
    the same leg with it) and leaves the arms as they were."""
    vs, _h, _t, off = fits[False]
    _vs, _h2, _t2, on = fits[True]
    legs_off = sorted((L for L in off if L.kind == "leg"), key=lambda L: L.joint[1])
    legs_on = sorted((L for L in on if L.kind == "leg"), key=lambda L: L.joint[1])
    for a, b in zip(legs_off, legs_on):
        assert np.all(b.mask[a.mask])
        added = vs.pts[b.mask & ~a.mask]
        assert len(added) > 0 and np.all(added[:, 2] >= a.joint[2] - S)
    arms = lambda ls: sorted((tuple(np.flatnonzero(L.mask)) for L in ls if L.kind == "arm"))
    assert arms(off) == arms(on)
