"""Silhouette clean-up before carving, as a real segmentation pipeline has it.

Background subtraction leaves speckle: isolated pixels flipped inside and outside the person.
The visual hull is an intersection, so a single false-background pixel in one camera carves
away every voxel whose centre projects there, and a field of such holes cuts thin limbs apart;
a false-foreground speck keeps nothing (the other cameras disagree) but costs nothing either.

The clean-up removes specks and nothing else: foreground components (8-connected) smaller than
a voxel's footprint are cleared and background components (4-connected) of that size that the
foreground encloses are filled. A component is small when its area is under the footprint in
pixels of one voxel at the centre of the capture volume (focal length x voxel size / distance,
squared, at least 2 px): a speck that size cannot hold a voxel centre reliably, and what the
grid does resolve (a limb, the gap between arm and torso, which opens onto the background) is
left exactly as it is. Unlike a median or an opening, the clean-up does not round the outline's
corners or close narrow gaps (a median filter did, and cost the ci sweep's sitting runs 12 mm).
Specks that touch the outline (notches) stay: filling them too (a background pixel with three
foreground 4-neighbours) halved the error of 1 px boundary noise with 1 % speckle, but changed
clean silhouettes and, through them, the calf radius of the CMU walk at 30 mm by a voxel.
A boundary that is shifted as a whole (eroded or dilated by a pixel or two) is not speckle,
and no clean-up undoes it.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from .cameras import Camera

__all__ = ["speck_areas", "clean_silhouettes", "remove_specks"]


def speck_areas(cameras: Sequence[Camera], voxel_size: float, bounds) -> list[int]:
    """Returns each camera's speck area (px): components smaller than this are specks; one
    voxel's footprint at the centre of the capture volume bounds [[xmin, ymin, zmin], [xmax,
    ymax, zmax]] (m), squared and rounded up, at least 2."""
    b = np.asarray(bounds, float)
    centre = 0.5 * (b[0] + b[1])
    out = []
    for cam in cameras:
        distance = float(np.linalg.norm(centre - cam.center))
        footprint = float(cam.K[0, 0]) * float(voxel_size) / max(distance, 1e-6)
        out.append(max(2, int(np.ceil(footprint * footprint))))
    return out


def _small_components(mask: np.ndarray, area: int, connectivity: int) -> np.ndarray | None:
    """Returns the pixels (bool) of mask's (uint8 0/1) components smaller than area, None when
    there are none."""
    _, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=connectivity)
    small = stats[:, cv2.CC_STAT_AREA] < area
    small[0] = False                                     # label 0 is the complement
    return np.take(small, lab) if small.any() else None


def _box(mask: np.ndarray):
    """Returns (r0, r1, c0, c1): the bounding box mask[r0:r1, c0:c1] of its pixels, None when
    it has none."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))
    return rows[0], rows[-1] + 1, cols[0], cols[-1] + 1


def remove_specks(silhouette: np.ndarray, area: int) -> np.ndarray:
    """Returns one silhouette (H, W) bool without its specks: foreground components under area
    px cleared, enclosed background components under area px filled (background touching
    the image border is never filled)."""
    out = np.array(silhouette, bool)
    box = _box(out)
    if box is None:
        return out
    # every foreground component lies within the foreground's bounding box: only it is searched
    r0, r1, c0, c1 = box
    specks = _small_components(out[r0:r1, c0:c1].view(np.uint8), area, 8)
    if specks is not None:
        out[r0:r1, c0:c1] &= ~specks
        box = _box(out)
        if box is None:
            return out
    # an enclosed hole lies within the foreground's bounding box: only that box is searched,
    # padded by a pixel of background that joins everything outside it to the border
    r0, r1, c0, c1 = box
    bg = np.pad(~out[r0:r1, c0:c1], 1, constant_values=True)
    holes = _small_components(bg.view(np.uint8), area, 4)
    if holes is not None:
        out[r0:r1, c0:c1] |= holes[1:-1, 1:-1]
    return out


def clean_silhouettes(silhouettes, areas: Sequence[int]) -> np.ndarray:
    """Returns the silhouettes (C, H, W) bool, each without specks under its area (px)."""
    sil = np.asarray(silhouettes, bool)
    return np.stack([remove_specks(sil[c], int(a)) for c, a in enumerate(areas)])
