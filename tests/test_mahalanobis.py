"""The Mahalanobis baseline labeling (``labeling_mahalanobis.label_mahalanobis``) on voxel grids built from the
model's own part ellipsoids: with the prediction at the truth it measures the model's 23
points, a hand or foot the model does not have does not move the lower parts' points, and the
refinement gets its limb fits."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.body import POINT_INDEX, POINT_NAMES, Q, BodyModel, angle_index, zero_state
from tracker.geometry import normalised_distances
from tracker.grid import VoxelGrid
from tracker.kinematics import points
from tracker.rotations import quat_to_matrix
from tracker.labeling import LIMBS
from tracker.labeling_mahalanobis import label_mahalanobis
from tracker.voxels import VoxelSet

#: a 1.75 m subject's half-dimensions (m), as bench.world.subject makes them for seed 1
BODY = BodyModel(lam=((0.114, 0.161, 0.295), (0.087, 0.087, 0.111), (0.0425, 0.0425, 0.167),
                      (0.0425, 0.0425, 0.167), (0.0333, 0.0333, 0.126), (0.0333, 0.0333, 0.126),
                      (0.0686, 0.0686, 0.207), (0.0686, 0.0686, 0.207), (0.0494, 0.0494, 0.228),
                      (0.0494, 0.0494, 0.228)))
#: a walking pose: arms down and swinging, elbows and knees bent, the head a little forward (rad)
WALK = dict(neck_flex=0.1, l_shoulder_abd=-1.3, r_shoulder_abd=-1.3, l_shoulder_flex=0.3,
            r_shoulder_flex=-0.3, l_elbow_flex=0.6, r_elbow_flex=0.3, l_hip_flex=0.35,
            r_hip_flex=-0.15, l_hip_abd=0.05, r_hip_abd=0.05, l_knee_flex=0.9, r_knee_flex=0.2)


def _walk_state(rng: np.random.Generator) -> np.ndarray:
    x = zero_state((0.0, 0.0, 1.05))
    for k, v in WALK.items():
        x[angle_index(k)] = v
    yaw = rng.uniform(-np.pi, np.pi)
    x[Q] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    x[:3] += rng.uniform(0.0, 0.03, 3)                  # a random sub-voxel offset
    return x


def _grid(x: np.ndarray, s: float, hands_and_feet: bool = False) -> VoxelGrid:
    """Returns the voxels whose centres lie inside the model's part ellipsoids at x, plus a foot
    (a 5 cm-radius bar from 4 cm behind to 18 cm before the ankle) and a hand (a 5 cm ball 6 cm
    beyond the wrist) on each side when asked: what a real body has and the model does not."""
    lo = x[:3] - [0.6, 0.6, 1.15]                       # the walking pose's box, feet included
    n = np.ceil(np.array([1.2, 1.2, 1.85]) / s).astype(int)
    g = [(np.arange(k) + 0.5) * s for k in n]
    P = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3) + lo
    occ = normalised_distances(P, BODY, x, 0.0).min(axis=1) <= 1.0
    if hands_and_feet:
        p = points(BODY, x)
        fwd = quat_to_matrix(x[Q])[:, 0]
        for side in "lr":
            d = P - p[POINT_INDEX[f"{side}_foot"]]
            along = d @ fwd
            off = np.linalg.norm(d - np.outer(along, fwd), axis=1)
            occ |= (along > -0.04) & (along < 0.18) & (off < 0.05)
            wrist, elbow = p[POINT_INDEX[f"{side}_hand"]], p[POINT_INDEX[f"{side}_elbow"]]
            occ |= np.linalg.norm(P - wrist - 0.06 * (wrist - elbow) / np.linalg.norm(wrist - elbow), axis=1) <= 0.05
    return VoxelGrid(occ.reshape(tuple(n)), lo, s)


@pytest.mark.parametrize("voxel_size", [0.02, 0.03])
def test_the_model_s_own_parts_give_the_model_s_23_points(voxel_size):
    # prediction = truth on the model's own ellipsoids: every point is measured, each within a
    # voxel of the model's (measured when written: at most 0.63 voxel, a shoulder, from the
    # torso blob's frame; the neck on the torso-head line is 0.4 voxel off with the head bent).
    # The labeling before measured neither shoulders nor hips (19 points).
    rng = np.random.default_rng(5)
    for _ in range(2):
        x = _walk_state(rng)
        fl = label_mahalanobis(VoxelSet(_grid(x, voxel_size)), BODY, x, limb_gate=2.5)
        assert fl.measured.all(), [n for n, m in zip(POINT_NAMES, fl.measured) if not m]
        err = np.linalg.norm(fl.points - points(BODY, x), axis=1)
        assert err.max() <= voxel_size, dict(zip(POINT_NAMES, np.round(err / voxel_size, 2)))


@pytest.mark.parametrize("voxel_size", [0.02, 0.03])
def test_a_hand_or_foot_does_not_move_the_lower_parts(voxel_size):
    # The lower arm's and calf's blobs hold the hand and foot the model does not have: their
    # centroid is 2-4.6 voxels from the part's (the labeling before measured it there, and the
    # hand / foot point a further λ2 on). Hung from the elbow / knee along the blob's axis
    # through it, measured when written (seeds 6, 8, 9): lower arm centroid and hand within 0.3
    # voxel; calf centroid 0.6-1.3 voxels and foot 1.3-2.5 voxels off (the foot's voxels near
    # the ankle still tilt the calf's axis), at most half of the blob centroid's error.
    rng = np.random.default_rng(6)
    x = _walk_state(rng)
    vs = VoxelSet(_grid(x, voxel_size, hands_and_feet=True))
    fl = label_mahalanobis(vs, BODY, x, limb_gate=2.5)
    p = points(BODY, x)
    for side in "lr":
        for part, end in (("lower_arm", "hand"), ("calf", "foot")):
            i = POINT_INDEX[f"{side}_{part}_c"]                   # a part's index is its centroid's
            blob = np.linalg.norm(vs.pts[fl.labels == i].mean(axis=0) - p[i])
            err = np.linalg.norm(fl.points[i] - p[i])
            assert blob > 2 * voxel_size                                # the extra flesh matters
            assert err <= min(1.5 * voxel_size, blob / 2), (part, err / voxel_size, blob / voxel_size)
            assert np.linalg.norm(fl.points[POINT_INDEX[f"{side}_{end}"]] - p[POINT_INDEX[f"{side}_{end}"]]) <= 3 * voxel_size


def test_limb_fits_for_the_refinement_are_the_model_s_joints_and_axes():
    # The length network is fed from the labeling's limb fits (body_measures.measure_lengths): the
    # labeling before gave none, so with the baseline the refinement always ran to
    # refine_max_frames. Each fit: anchor at the shoulder / hip, the upper axis, the elbow / knee
    # and the lower axis, which on the model's own parts are the model's (within a voxel, 10°).
    s = 0.02
    x = _walk_state(np.random.default_rng(7))
    fl = label_mahalanobis(VoxelSet(_grid(x, s)), BODY, x, limb_gate=2.5)
    p = points(BODY, x)
    assert set(fl.limb_fit) == set(LIMBS)
    for limb, (up, low, j0, j1, j2) in LIMBS.items():
        anchor, a_up, elbow, a_low = fl.limb_fit[limb]
        assert np.linalg.norm(anchor - p[POINT_INDEX[j0]]) <= s and np.linalg.norm(elbow - p[POINT_INDEX[j1]]) <= s
        for a, (u, v) in ((a_up, (j0, j1)), (a_low, (j1, j2))):
            d = (p[POINT_INDEX[v]] - p[POINT_INDEX[u]]) / np.linalg.norm(p[POINT_INDEX[v]] - p[POINT_INDEX[u]])
            assert float(a @ d) >= np.cos(np.radians(10.0)), (limb, np.degrees(np.arccos(a @ d)))
        assert fl.limb_masks[limb].sum() > 0


@pytest.mark.parametrize("parts", [None, (2, 4, 6, 8)])
def test_normalised_distances_are_the_per_part_formula_bit_for_bit(parts):
    # the oracle: each part's ellipsoid in its own frame, one part at a time, as the docstring
    # says (u / (λ + margin), squared, summed, rooted)
    from tracker.body import PART_NAMES
    from tracker.geometry import long_axis_local, part_frames
    rng = np.random.default_rng(17)
    x = _walk_state(rng)
    pts = x[:3] + rng.uniform(-0.8, 0.8, (3000, 3))
    R, c, _ = part_frames(BODY, x)
    idx = range(len(PART_NAMES)) if parts is None else parts
    want = np.empty((len(pts), len(idx)))
    for k, i in enumerate(idx):
        lam = BODY.lam_array[i]
        ax = int(np.argmax(np.abs(long_axis_local(PART_NAMES[i]))))
        half = np.full(3, lam[0])
        half[ax] = lam[2]
        if PART_NAMES[i] == "torso":
            half[:2] = lam[0], lam[1]
        want[:, k] = np.sqrt(np.sum((((pts - c[i]) @ R[i]) / (half + 0.025)) ** 2, axis=1))
    np.testing.assert_array_equal(normalised_distances(pts, BODY, x, 0.025, parts), want)


def test_near_some_part_is_the_minimum_distance_within_the_gate():
    from tracker.geometry import near_some_part
    rng = np.random.default_rng(19)
    x = _walk_state(rng)
    pts = x[:3] + rng.uniform(-1.0, 1.0, (4000, 3))
    d = normalised_distances(pts, BODY, x, 0.03).min(axis=1)
    for gate in (0.5, 1.5, 3.0, float(np.median(d))):      # the median: a point right at the gate
        np.testing.assert_array_equal(near_some_part(pts, BODY, x, 0.03, gate), d <= gate)
