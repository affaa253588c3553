"""Carving silhouettes whose boundary is offset per camera (issue 14: segmentation noise).

A segmentation whose outline wanders by a pixel or two (background subtraction's thresholds,
the bench's ``noisy`` model: each camera's silhouette eroded or dilated by up to a few px) hurts
the visual hull far more than speckle: the hull is an intersection, so the most eroded camera
decides every voxel it sees. Measured on a held-out walking capture (25 mm voxels, 2 px of
noise with 1 % speckle, specks removed): the hull loses 22 % of its clean voxels and 59 % of the
forearms', and MPJPE goes from 22 to 75 mm. Neither a vote (``min_views`` = n - 1: ghost voxels)
nor a fixed dilation (a fat hull, and an eroded camera still cuts) undoes it.

What does: a silhouette that is offset as a whole is *inconsistent* with the others, and the
inconsistency says by how much. ``carve_with_boundary_offsets`` estimates each camera's boundary
offset against the hull of all of them, undoes it, and carves:

1. Candidates: the carve of every silhouette dilated by ``1.5 bound + 1`` px (a superset
   of every corrected carve below), and per camera the signed distance (px) of each candidate's
   pixel to that camera's outline, positive inside (``signed_distance``). A camera's silhouette
   shifted outward by j px is then "signed distance + j >= 0", for any real j.
2. Iterated (``ITERATIONS`` times) from j = 0: carve with the shifted silhouettes; reproject the
   hull into each camera (voxel centres' pixels, closed by a 3x3 disc) and take the median signed
   distance along that reprojection's outline. Where other cameras bound the hull tightly (the
   opposite camera of a ring sees nearly the same outline), the reprojected outline lies on the
   body's outline, so this median is the camera's offset relative to the others (positive: its
   silhouette is wider than the hull says). Each camera's shift moves by minus its median, less
   the cameras' mean (a common offset of every camera is not observable: eroding every silhouette
   alike is still consistent; the bound keeps the shifts zero-mean), clipped to the bound.
3. The carve: a voxel is kept where, shifted, it lies inside the silhouette in at least
   ``min_views`` cameras. No tolerance is added for the estimate's residual error (about 0.5 px
   relative): until session 11 the carve kept voxels within half the largest estimated offset
   (1 px at 2 px offsets), and that tolerance made the hulls of 2 px noise 40 % larger than the
   clean hull while the carve without it misses 1-2 % of the clean voxels (walking, 25 mm,
   frames 0-11 of two noise.toml runs: 1.38-1.43x against 1.06-1.08x). On noise.toml's 3 seeds
   the 2 px rows went 1.44 / 1.58 / 1.59x -> 1.45 / 1.24 / 1.21x the clean MPJPE (1 px rows
   1.13-1.21 -> 1.02-1.09x); on a held-out capture (five motions, two statures, seeds 101 and
   207, 2 px without and with 1 % speckle: 20 runs a row) 34.5 / 30.4 -> 31.7 / 30.6 mm.

A common offset is what is left: the mean of six cameras' offsets drawn from -2..2 px each frame
has a standard deviation of 0.6 px (6 mm at 4.5 m), so each frame's hull breathes by that much,
and what acquisition measures on its one frame keeps that frame's share (noise.toml, seed 2, 2 px:
the acquisition frame's hull 1.10-1.20x the clean one, the torso depth 27 % and the head up to
20 % large for the whole run, while the limb radii, refined over ten frames, are 0-16 % off).

Measured (three held-out walking captures of 40 frames, 25 mm voxels; the bench's ``noisy``
model, offsets uniform in [-2, 2] px, 1 % speckle): the estimated offsets follow the true ones
to 0.45 px rms relative error (the offsets themselves: 1.3 px rms), and on clean silhouettes they
stay within 0.38 px rms of zero. A flat face against the voxel grid biases the estimate by up
to half a voxel's footprint (a rendered box: 1.6 px); a body's round limbs average it out.
The cost is about 0.15-0.2 s a frame (six 640x480 cameras).
Offsets beyond the bound are clipped: a 4 px offset erodes a forearm (6-7 px wide at 4.5 m)
away in that camera, and no shift brings it back.

Camera c's estimated boundary offset is minus its shift (``BoundaryOffsetCarve.offsets_px``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .grid import VoxelGrid
from .visual_hull import HullResult, VisualHull, surface_voxels

__all__ = ["ITERATIONS", "BoundaryOffsetCarve", "carve_with_boundary_offsets", "signed_distance"]

#: fixed-point iterations of the offset estimate (it settles in 3-5)
ITERATIONS = 6
_CROP_MARGIN = 6                 # px around the candidates' pixels kept for the distance fields


@dataclass(frozen=True, eq=False)
class BoundaryOffsetCarve:
    """hull : the carve (tracker.visual_hull.HullResult); offsets_px : (C,) each camera's
    estimated boundary offset (px; positive: its silhouette was wider than the others say)."""

    hull: HullResult
    offsets_px: np.ndarray


def _disc(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """Returns the signed distance (H, W) float32 in px of each pixel to mask's (H, W) bool
    outline, the outline half a pixel outside the outermost mask pixels: >= 0.5 inside, <= -0.5
    outside (OpenCV's 5x5 distance transform)."""
    u = np.ascontiguousarray(mask, np.uint8)
    inside = cv2.distanceTransform(u, cv2.DIST_L2, 5)
    outside = cv2.distanceTransform(1 - u, cv2.DIST_L2, 5)
    return np.where(mask, inside - 0.5, 0.5 - outside).astype(np.float32)


def carve_with_boundary_offsets(hull: VisualHull, silhouettes, bound_px: float,
                                iterations: int = ITERATIONS) -> BoundaryOffsetCarve:
    """Returns the carve of silhouettes (C, H, W) bool with each camera's boundary offset (within
    +-bound_px) estimated and undone (module docstring). With
    occluders, hull's occluder masks join the silhouettes and its occluder hull is removed, as in
    VisualHull.carve."""
    bound = float(bound_px)
    if not (np.isfinite(bound) and bound > 0):
        raise ValueError(f"bound_px must be a positive number of pixels, got {bound_px!r}")
    sil = hull.with_occluders(silhouettes)
    C, H, W = sil.shape
    pad = int(np.ceil(1.5 * bound)) + 1
    loose = hull.carve(np.stack([cv2.dilate(s.view(np.uint8), _disc(pad)).astype(bool) for s in sil])).grid
    idx = loose.occupied_indices()
    pix = hull.voxel_pixels(idx)                        # (C, M) flat pixels, -1 out of view
    # the distance fields only around the candidates' pixels (a crop per camera)
    S, P, shapes = [], [], []
    for c in range(C):
        p = pix[c][pix[c] >= 0]
        r, q = (p // W, p % W) if p.size else (np.array([0]), np.array([0]))
        r0, r1 = max(int(r.min()) - _CROP_MARGIN, 0), min(int(r.max()) + _CROP_MARGIN + 1, H)
        q0, q1 = max(int(q.min()) - _CROP_MARGIN, 0), min(int(q.max()) + _CROP_MARGIN + 1, W)
        S.append(signed_distance(sil[c, r0:r1, q0:q1]))
        shapes.append((r1 - r0, q1 - q0))
        P.append(np.where(pix[c] >= 0, (pix[c] // W - r0) * (q1 - q0) + (pix[c] % W - q0), -1))
    E = np.stack([np.where(P[c] >= 0, S[c].ravel()[np.maximum(P[c], 0)], -np.inf) for c in range(C)])
    m = hull.min_views
    shift = np.zeros(C)
    closing = _disc(1)
    for _ in range(int(iterations) if len(idx) else 0):
        keep = np.count_nonzero(E + shift[:, None] >= 0, axis=0) >= m
        median = np.zeros(C)
        for c in range(C):
            R = np.zeros(shapes[c][0] * shapes[c][1], np.uint8)
            p = P[c][keep]
            R[p[p >= 0]] = 1
            R = cv2.dilate(R.reshape(shapes[c]), closing)
            outline = R.astype(bool) & ~cv2.erode(R, closing).astype(bool)
            if outline.any():
                median[c] = float(np.median(S[c][outline])) + shift[c]
        shift = shift - (median - median.mean())
        shift = np.clip(shift - shift.mean(), -bound, bound)
    keep = np.count_nonzero(E + shift[:, None] >= 0, axis=0) >= m
    occ = np.zeros(loose.shape, bool)
    occ[tuple(idx[keep].T)] = True          # a subset of the candidates: no occluder-hull voxel
    grid = VoxelGrid(occ, loose.origin.copy(), loose.voxel_size)
    return BoundaryOffsetCarve(HullResult(grid, surface_voxels(occ)), -shift)
