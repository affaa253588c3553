"""The baseline ``labeling = "mahalanobis"`` (the paper's earlier method) labels every voxel by
``tracker.labeling``'s step 4 (the nearest part in normalised distance, within ``limb_gate``)
against all ten *predicted* parts (no head search, no torso fit, no moved limbs, no
components) and measures the same 23 points from each part's blob of voxels (its centroid and
principal axes, the axis oriented like the prediction; a part with fewer than ``MIN_VOXELS``
voxels gives none of the points that depend on it):

* head_c: the head blob's centroid; neck: λH2 below it on the line to the torso blob's centroid.
* torso: the torso blob's long axis, its twist from the second axis when the cross-section is
  elongated (ratio of spreads >= 1.15, as step 2) and from the prediction otherwise, hung from
  the neck (λT2 along the axis, as the paper's torso template), or at the blob's centroid
  without a head; torso_c, the shoulders and the hips are that frame's points.
* upper arm / thigh: the blob's centroid; the elbow / knee λ2 along its axis.
* lower arm / calf: hung from that elbow / knee along the principal axis, through it, of the
  blob's voxels within the part's length of it; the centroid λ2 on, the hand / foot 2λ2 on. The
  lower blobs hold the hand and foot the model does not have (on rendered bodies their centroid
  is 5-10 cm from the part's), so their own centroid is not the part's.

The limb fits (shoulder / hip, the two axes, elbow / knee) and limb masks feed the length
network as the paper's do. The labels, the only thing the prediction decides, stay the earlier
method's: a part that moved by a good part of its width since the prediction loses voxels to its
neighbours or the gate, and its blob's centroid and axis follow the prediction rather than the
body (its limit at low frame rates: ``scenarios/sweeps/labeling.toml``).
"""

from __future__ import annotations

import numpy as np

from .body import PART_INDEX, PART_NAMES, POINT_INDEX, Q, T, BodyModel
from .geometry import normalised_distances, part_frames
from .kinematics import points as model_points
from .labeling import LIMBS, MIN_VOXELS, TWIST_MIN_ELONGATION, FrameLabels, _empty, _second_moments
from .rotations import frame_from_axes, matrix_to_quat
from .voxels import VoxelSet

__all__ = ["label_mahalanobis"]


def label_mahalanobis(vs: VoxelSet, body: BodyModel, x_pred: np.ndarray, *, limb_gate: float) -> FrameLabels:
    """Returns the baseline labeling: every voxel to the nearest predicted part, the 23 points
    from the parts' blobs (module docstring)."""
    out = _empty(vs.M)
    if vs.M == 0:
        return out
    pts = vs.pts
    d = normalised_distances(pts, body, x_pred, vs.voxel_size)
    best = np.argmin(d, axis=1)
    ok = d[np.arange(vs.M), best] <= limb_gate
    labels = out.labels
    labels[ok] = best[ok].astype(np.int8)
    z, meas = out.points, out.measured
    lam = body.lam_array
    R_pred, _, long_pred = part_frames(body, x_pred)
    blobs = {}                                  # part -> (centroid, axes V ascending, spreads w)
    for i, part in enumerate(PART_NAMES):
        m = labels == i
        if m.sum() >= MIN_VOXELS:
            c = pts[m].mean(axis=0)
            w, V = _second_moments(pts[m] - c)
            blobs[part] = (c, V, w)

    def put(name: str, p: np.ndarray) -> None:
        z[POINT_INDEX[name]], meas[POINT_INDEX[name]] = p, True

    if "head" in blobs:
        out.head_found = True
        put("head_c", blobs["head"][0])
    p_mod = model_points(body, x_pred)
    if "torso" in blobs:
        c, V, w = blobs["torso"]
        up = _oriented(V[:, 2], R_pred[0][:, 2])
        left = R_pred[0][:, 1]
        if w[1] >= TWIST_MIN_ELONGATION ** 2 * max(w[0], 1e-12):
            left = _oriented(V[:, 1], left)
        origin = c
        if "head" in blobs:
            # the neck below the head centre, toward the torso; the torso hangs from it
            h = blobs["head"][0]
            u = (h - c) / max(float(np.linalg.norm(h - c)), 1e-9)
            put("neck", h - lam[PART_INDEX["head"]][2] * u)
            origin = z[POINT_INDEX["neck"]] - lam[PART_INDEX["torso"]][2] * up
        x_mod = np.array(x_pred, dtype=float)
        x_mod[T] = origin
        x_mod[Q] = matrix_to_quat(frame_from_axes(up, left))
        p_mod = model_points(body, x_mod)
        for name in ("torso_c", "l_shoulder", "r_shoulder", "l_hip", "r_hip"):
            put(name, p_mod[POINT_INDEX[name]])
        if not meas[POINT_INDEX["neck"]]:
            put("neck", p_mod[POINT_INDEX["neck"]])
    for limb, (up_, low, j0, j1, j2) in LIMBS.items():
        mu, ml = labels == PART_INDEX[up_], labels == PART_INDEX[low]
        out.limb_masks[limb] = mu | ml
        if up_ not in blobs:
            continue
        c, V, _ = blobs[up_]
        a = _oriented(V[:, 2], long_pred[PART_INDEX[up_]])
        elbow = c + lam[PART_INDEX[up_]][2] * a
        put(f"{up_}_c", c)
        put(j1, elbow)
        out.limb_fit[limb] = (p_mod[POINT_INDEX[j0]], a, elbow, None)
        if low not in blobs:
            continue
        # the lower blob holds the hand / foot the model does not have: its centroid is not the
        # part's, so the part hangs from the elbow / knee along the blob's axis through it
        dl = pts[ml] - elbow
        near = np.linalg.norm(dl, axis=1) <= 2 * lam[PART_INDEX[low]][2]
        if near.sum() < MIN_VOXELS:
            continue
        b = _oriented(_second_moments(dl[near])[1][:, 2], long_pred[PART_INDEX[low]])
        put(f"{low}_c", elbow + lam[PART_INDEX[low]][2] * b)
        put(j2, elbow + 2 * lam[PART_INDEX[low]][2] * b)
        out.limb_fit[limb] = (p_mod[POINT_INDEX[j0]], a, elbow, b)
    return out


def _oriented(v: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """Returns ±v, the one that points like hint."""
    return v if float(v @ hint) >= 0 else -v
