"""Exact inside-tests of the humanoid's geoms: ground-truth part labels and geom voxels.

A point's part is that of the geom it lies deepest inside, measured by the geom's own
normalised distance (1 on the surface, 0 at the centre or on the axis): for a sphere
|p|/r, a capsule dist(p, axis segment)/r, an ellipsoid |p / size|, a box max|p_i|/size_i.
Where flesh overlaps at a joint this picks the part whose centre is nearer in that sense.
"""

from __future__ import annotations

import numpy as np

from tracker.body import PART_NAMES
from tracker.grid import VoxelGrid

__all__ = ["normalised_distance", "geom_labels", "voxelize_geoms", "geom_aabb"]

_PART_INDEX = {p: i for i, p in enumerate(PART_NAMES)}


def normalised_distance(local: np.ndarray, gtype: str, size) -> np.ndarray:
    """Returns (M,) normalised distances of points (M, 3) given in the geom's frame (< 1 inside)."""
    s = np.asarray(size, dtype=float)
    if gtype == "sphere":
        return np.linalg.norm(local, axis=1) / s[0]
    if gtype == "capsule":
        z = np.clip(local[:, 2], -s[1], s[1])
        d = local - np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
        return np.linalg.norm(d, axis=1) / s[0]
    if gtype == "ellipsoid":
        return np.linalg.norm(local / s, axis=1)
    if gtype == "box":
        return np.max(np.abs(local) / s, axis=1)
    raise ValueError(f"unsupported geom type {gtype!r}")


def geom_aabb(gtype: str, size, xpos: np.ndarray, xmat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns the world axis-aligned bounding box (lo (3,), hi (3,)) of a posed geom."""
    s = np.asarray(size, dtype=float)
    if gtype == "sphere":
        ext = np.full(3, s[0])
    elif gtype == "capsule":
        ext = np.abs(xmat[:, 2]) * s[1] + s[0]
    else:
        half = s if gtype == "box" else s       # an ellipsoid lies inside its box
        ext = np.abs(xmat) @ half
    return xpos - ext, xpos + ext


def _person_geoms(geoms):
    return [(i, g) for i, g in enumerate(geoms) if g.part in _PART_INDEX]


def geom_labels(points: np.ndarray, geoms, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Returns (M,) int8: the PART_NAMES index of the person geom each point lies in, or -1.

    points (M, 3) world; geoms: bench.world.humanoid GeomInfo sequence; xpos (G, 3), xmat (G, 3, 3).
    The seat and any non-person geom are ignored.
    """
    points = np.asarray(points, dtype=float)
    best = np.full(len(points), np.inf)
    label = np.full(len(points), -1, dtype=np.int8)
    # points by x: each geom's box is then a slice in x, tested in y and z (a grid's occupied
    # centres in C order are sorted by x already)
    x = points[:, 0]
    order = None if np.all(x[1:] >= x[:-1]) else np.argsort(x, kind="stable")
    xs = x if order is None else x[order]
    for i, g in _person_geoms(geoms):
        lo, hi = geom_aabb(g.type, g.size, xpos[i], xmat[i])
        a, b = np.searchsorted(xs, lo[0], "left"), np.searchsorted(xs, hi[0], "right")
        yz = points[a:b, 1:] if order is None else points[order[a:b], 1:]
        sel = a + np.flatnonzero((yz[:, 0] >= lo[1]) & (yz[:, 0] <= hi[1]) & (yz[:, 1] >= lo[2]) & (yz[:, 1] <= hi[2]))
        if order is not None:
            sel = order[sel]
        if sel.size == 0:
            continue
        local = (points[sel] - xpos[i]) @ xmat[i]          # xmatᵀ (p - xpos), row-wise
        d = normalised_distance(local, g.type, g.size)
        take = (d < 1.0) & (d < best[sel])
        best[sel[take]] = d[take]
        label[sel[take]] = _PART_INDEX[g.part]
    return label


def voxelize_geoms(geoms, xpos: np.ndarray, xmat: np.ndarray, bounds, voxel_size: float
                   ) -> tuple[VoxelGrid, np.ndarray]:
    """Returns (grid, labels): voxels of ``bounds`` whose centres lie inside a person geom.

    labels is an int8 array of the grid's shape with the PART_NAMES index, -1 where empty.
    Only each geom's bounding box is tested, so the cost follows the body, not the volume.
    """
    grid = VoxelGrid.empty_like(bounds[0], bounds[1], voxel_size)
    shape = np.array(grid.shape)
    origin = np.asarray(grid.origin)
    labels = np.full(grid.shape, -1, dtype=np.int8)
    best = np.full(grid.shape, np.inf)
    for i, g in _person_geoms(geoms):
        lo, hi = geom_aabb(g.type, g.size, xpos[i], xmat[i])
        ilo = np.clip(np.floor((lo - origin) / voxel_size - 0.5).astype(int), 0, shape)
        ihi = np.clip(np.ceil((hi - origin) / voxel_size - 0.5).astype(int) + 1, 0, shape)
        if np.any(ihi <= ilo):
            continue
        idx = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(ilo, ihi)], indexing="ij"), -1).reshape(-1, 3)
        local = (grid.centers(idx) - xpos[i]) @ xmat[i]
        d = normalised_distance(local, g.type, g.size)
        ii, jj, kk = idx.T
        take = (d < 1.0) & (d < best[ii, jj, kk])
        best[ii[take], jj[take], kk[take]] = d[take]
        labels[ii[take], jj[take], kk[take]] = _PART_INDEX[g.part]
    occ = labels >= 0
    return VoxelGrid(occ, origin, float(voxel_size)), labels
