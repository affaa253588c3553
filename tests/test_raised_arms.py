"""Arms raised beside the head (issue 13, the worst paper.toml run: a dance whose hands rose above
the head): the head's neck and the whole-volume head fallback.

With the upper arms against the sides of the head, the head sphere's border (its voxels touching
the rest of the body) is no longer the neck alone: the arms touch it at the level of its centre,
and the paper's neck, the whole border's mean, rises toward the centre; the torso, hung from the
neck, rises with it (on the dance 90 mm, the legs after it). The neck is then taken from the
border voxels seen from the centre within ``NECK_CONE_DEG`` of the predicted neck direction
(switch ``neck_cone``). The voxel bodies here are built from boxes, cylinders and balls, so the
true neck is known by construction. With the hands over the head no centre near the prediction
is head-like and a shoulder under a raised arm scores as well as the head: the head is then held
within its radius of the prediction (switch ``head_hold``), tested on a rendered dance.
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker.grid import VoxelGrid
from tracker.head import NECK_CONE_DEG, find_head
from tracker.voxels import VoxelSet

S = 0.025
HEAD_R = 0.1
#: how far a found neck may lie from the joint: the head sphere (label radius 0.135 m) cuts the
#: neck 0.025 m below the joint, and a voxel
NECK_TOL = 0.025 + S


def _body(arms: bool):
    """Returns (VoxelSet, neck (3,), head centre (3,)): a trunk (a box 0.24 x 0.36 x 0.6 m), a
    neck (a cylinder of radius 0.055 m) on it, the neck joint 0.06 m above the trunk, and a head
    (a ball of radius 0.1 m) centred 0.11 m above the joint, the cylinder running into it; with arms, two upright bars of radius 0.05 m from the trunk's
    top corners to 0.45 m above it, their inner sides touching the head's sides (arms raised,
    the elbows beside the head)."""
    g = VoxelGrid.empty_like((-0.6, -0.6, 0.4), (0.6, 0.6, 2.0), S)
    X = g.centers(np.argwhere(np.ones(g.shape, bool)))
    top = np.array([0.0, 0.0, 1.3])
    neck = top + [0.0, 0.0, 0.06]
    head = neck + [0.0, 0.0, 0.11]
    occ = (np.abs(X[:, 0]) <= 0.12) & (np.abs(X[:, 1]) <= 0.18) & (X[:, 2] >= 0.7) & (X[:, 2] <= top[2])
    occ |= (np.hypot(X[:, 0], X[:, 1]) <= 0.055) & (X[:, 2] >= top[2]) & (X[:, 2] <= head[2])
    occ |= np.linalg.norm(X - head, axis=1) <= HEAD_R
    if arms:
        for side in (-1.0, 1.0):
            occ |= ((np.hypot(X[:, 0], X[:, 1] - side * (HEAD_R + 0.05)) <= 0.05)
                    & (X[:, 2] >= top[2] - 0.1) & (X[:, 2] <= top[2] + 0.45))
    return VoxelSet(VoxelGrid(occ.reshape(g.shape), g.origin, S)), neck, head


def _find(vs, head, neck_dir=None):
    return find_head(vs, 0.08, 0.11, near=head, search_radius=0.15, label_radius=0.11 + S, neck_dir=neck_dir)


def test_the_cone_changes_nothing_where_only_the_neck_touches_the_head():
    # every border voxel of a head on its neck lies within the cone: the same voxels, the same mean
    vs, neck, head = _body(arms=False)
    whole, cone = _find(vs, head), _find(vs, head, neck_dir=np.array([0.0, 0.0, -1.0]))
    assert np.array_equal(whole.neck, cone.neck)
    assert np.linalg.norm(whole.neck - neck) <= NECK_TOL


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0])
def test_raised_arms_pull_the_whole_borders_neck_up_not_the_cones(tilt_deg):
    # the prediction's neck direction may be off (tilt_deg toward an arm): the cone still holds
    # the neck's border and none of the arms'
    vs, neck, head = _body(arms=True)
    a = np.radians(tilt_deg)
    whole = _find(vs, head)
    cone = _find(vs, head, neck_dir=np.array([0.0, np.sin(a), -np.cos(a)]))
    assert np.linalg.norm(cone.centre - head) <= S                 # the head itself is found
    assert whole.neck[2] - neck[2] >= 0.03                         # what the paper's neck does
    assert np.linalg.norm(cone.neck - neck) <= NECK_TOL
    # the arms' contacts lie outside the cone: wider than it, seen from the centre
    d = vs.pts[vs.touching(cone.mask, ~cone.mask)] - cone.centre
    ang = np.degrees(np.arccos(-d[:, 2] / np.linalg.norm(d, axis=1)))
    assert np.any(ang > NECK_CONE_DEG + tilt_deg)


# ----------------------------------------------------------------------------- rendered dance

@pytest.mark.slow
@pytest.mark.parametrize("height_mm, seed", [(1500.0, 12), (1750.0, 11)])
def test_the_head_is_held_while_the_arms_are_raised_above_it(height_mm, seed):
    # a dance (statures and seeds no shipped sweep uses) rendered and carved: while both true
    # hands are above the true head the hull's ghost volume and the arms wrap the head, no centre
    # near the prediction is head-like, and a shoulder under a raised arm scores as well as the
    # head. The head estimate must stay within the judge's head-found tolerance on every such
    # frame; without the neck cone and the held search (the full profile as it was) it did not
    # (measured when written: 81 and 152 mm at worst; with both 33 and 21 mm).
    import dataclasses

    from bench.judge.metrics import HEAD_FOUND_TOL_M
    from bench.scenario import load_scenario
    from bench.sensing.capture import Capture
    from bench.world.sequence import generate_sequence
    from tracker import Tracker
    from tracker.body import POINT_INDEX
    from tracker.kinematics import points

    s = load_scenario("scenarios/dancing.toml", ["frames=40", f"subject.height_mm={height_mm}",
                                                 "subject.variation=0.05", f"seed={seed}"])
    seq = generate_sequence(s)
    grids = [f.hull.grid for f in Capture(s, seq).frames()]
    p = seq.points
    head, hands = POINT_INDEX["head_c"], [POINT_INDEX["l_hand"], POINT_INDEX["r_hand"]]
    raised = np.flatnonzero(np.all(p[:, hands, 2] > p[:, [head], 2], axis=1))
    assert raised.size >= 5                                   # the dance raises them

    def worst(config):
        tr, err = Tracker(config), []
        for i, g in enumerate(grids):
            est = tr.step(g)
            err.append(np.linalg.norm(points(est.body, est.x)[head] - p[i, head]))
        return float(np.max(np.array(err)[raised]))

    assert worst(s.tracker) <= HEAD_FOUND_TOL_M
    assert worst(dataclasses.replace(s.tracker, neck_cone=False, head_hold=False)) > HEAD_FOUND_TOL_M
