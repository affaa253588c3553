"""One frame's occupied voxels as a point set with grid adjacency: the labeling's raw material.

Symbols
-------
idx : (M, 3) int, occupied voxel indices in ``VoxelGrid.occupied_indices()`` order
pts : (M, 3) their world centres (m); xyz : (3, M) the same, coordinate by coordinate
lookup : the occupancy of the bounding box (plus one voxel of margin) as voxel numbers, -1 empty

The surface voxels (paper section 3: the head template counts *surface* voxels) are the
occupied voxels with at least one empty 6-neighbour. They are computed here from the
occupancy alone, by shifts of the cropped box (the voxels' bounding box, not the capture
volume).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .grid import VoxelGrid, true_indices

__all__ = ["VoxelSet"]

_N6 = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
_N26 = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                 if (i, j, k) != (0, 0, 0)])


class VoxelSet:
    """The occupied voxels of a grid with neighbour look-ups (see the module docstring)."""

    def __init__(self, grid: VoxelGrid):
        self.grid = grid
        self.voxel_size = float(grid.voxel_size)
        occ = np.asarray(grid.occupancy)
        self.idx = true_indices(occ)
        self.pts = grid.centers(self.idx)
        # one contiguous row per coordinate: per-voxel distances computed coordinate by
        # coordinate (``distances``) are several times faster than on the (M, 3) rows
        self.xyz = np.ascontiguousarray(self.pts.T)
        self.M = len(self.idx)
        if self.M:
            self.lo = self.idx.min(axis=0) - 1
            shape = self.idx.max(axis=0) - self.lo + 2
        else:
            self.lo = np.zeros(3, int)
            shape = np.ones(3, int)
        self.lookup = np.full(tuple(shape), -1, dtype=np.int64)
        self.local = self.idx - self.lo
        self.lookup[tuple(self.local.T)] = np.arange(self.M)
        # flat look-ups (one gather on lookup.ravel() instead of three index arrays)
        self._strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        self._flat_lookup = self.lookup.ravel()
        self.flat = self.local @ self._strides
        self._padded: dict[int, np.ndarray] = {}
        self._nbr26: np.ndarray | None = None
        self._surface: np.ndarray | None = None

    def squared_distances(self, p: np.ndarray) -> np.ndarray:
        """Returns (M,) |pts - p|², bit for bit ``np.sum((pts - p) ** 2, axis=1)`` (the same
        operations per voxel: the three squares added left to right)."""
        p = np.asarray(p, float)
        x, y, z = self.xyz[0] - p[0], self.xyz[1] - p[1], self.xyz[2] - p[2]
        return x * x + y * y + z * z

    def distances(self, p: np.ndarray) -> np.ndarray:
        """Returns (M,) |pts - p|, bit for bit ``np.linalg.norm(pts - p, axis=1)``."""
        return np.sqrt(self.squared_distances(p))

    def nearest(self, p: np.ndarray) -> int:
        """Returns the voxel number nearest to p (3,), the first of equals: bit for bit
        ``argmin(np.sum((pts - p) ** 2, axis=1))``, computed on the voxels of a block of the
        lookup box around p's cell grown until it holds every voxel as near as its nearest (the
        whole set when the box holds p far from every voxel)."""
        if self.M == 0:
            raise ValueError("nearest voxel of an empty voxel set")
        p = np.asarray(p, float)
        cell = np.floor((p - np.asarray(self.grid.origin)) / self.voxel_size).astype(np.int64) - self.lo
        w = 2
        while w <= 8:
            near = self._block(cell, w)
            if near.size:
                d2 = np.sum((self.pts[near] - p) ** 2, axis=1)
                # a voxel centre within d of p lies within ceil(d / s) + 1 cells of p's cell
                # (in each index; slack >= half a cell), so a block that wide holds them all
                need = int(np.ceil(np.sqrt(np.min(d2)) / self.voxel_size)) + 1
                if need <= w:
                    order = np.argsort(near, kind="stable")             # the first of equals
                    return int(near[order][np.argmin(d2[order])])
                w = need
            else:
                w *= 2
        return int(np.argmin(self.squared_distances(p)))

    def _block(self, cell: np.ndarray, w: int) -> np.ndarray:
        """Returns the voxel numbers within w cells (in each index) of box cell ``cell`` (3,)."""
        lo = np.clip(cell - w, 0, self.lookup.shape)
        hi = np.clip(cell + w + 1, 0, self.lookup.shape)
        block = self.lookup[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        return block[block >= 0]

    def occupied_near(self, points: np.ndarray, reach: int = 1) -> np.ndarray:
        """Returns (n,) bool: whether an occupied voxel lies within ``reach`` voxels (in each
        index, a (2·reach + 1)³ block) of the voxel holding each point (n, 3)."""
        g = self.grid
        ijk = np.floor((np.asarray(points, float) - np.asarray(g.origin)) / self.voxel_size).astype(np.int64)
        out = np.zeros(len(ijk), bool)
        if self.M == 0:
            return out
        R = int(reach)
        pad = self.padded_lookup(R)
        loc = ijk - self.lo + R
        hi = np.array(pad.shape)
        for o in np.stack(np.meshgrid(*(np.arange(-R, R + 1),) * 3, indexing="ij"), -1).reshape(-1, 3):
            q = loc + o
            inside = np.all((q >= 0) & (q < hi), axis=1)
            out[inside] |= pad[q[inside, 0], q[inside, 1], q[inside, 2]] >= 0
        return out

    def padded_lookup(self, R: int) -> np.ndarray:
        """Returns ``lookup`` padded by R voxels of -1 on every side (int32), cached."""
        if R not in self._padded:
            self._padded[R] = np.pad(self.lookup.astype(np.int32), R, constant_values=-1)
        return self._padded[R]

    def neighbours(self, connectivity: int = 6) -> np.ndarray:
        """Returns (M, 6) or (M, 26) neighbour voxel numbers, -1 where empty."""
        if connectivity == 6:
            return self._gather(_N6)
        if self._nbr26 is None:
            self._nbr26 = self._gather(_N26)
        return self._nbr26

    def neighbours_of(self, which: np.ndarray, connectivity: int = 26) -> np.ndarray:
        """Returns (len(which), 6 or 26) neighbour voxel numbers of voxels ``which``, -1 empty."""
        off = _N6 if connectivity == 6 else _N26
        return self._flat_lookup[self.flat[which][:, None] + (off @ self._strides)[None, :]]

    def _gather(self, offsets: np.ndarray) -> np.ndarray:
        if self.M == 0:
            return np.zeros((0, len(offsets)), dtype=np.int64)
        # inside the margin-padded box
        return self._flat_lookup[self.flat[:, None] + (offsets @ self._strides)[None, :]]

    def surface(self) -> np.ndarray:
        """Returns (M,) bool: voxels with an empty 6-neighbour (from the occupancy box's six
        shifts; the box's margin of one empty voxel holds every neighbour)."""
        if self._surface is None:
            occ = self.lookup >= 0
            inner = occ[1:-1, 1:-1, 1:-1].copy()
            for ax in range(3):
                for sl in (slice(2, None), slice(None, -2)):
                    cut = [slice(1, -1)] * 3
                    cut[ax] = sl
                    inner &= occ[tuple(cut)]
            interior = np.zeros_like(occ)
            interior[1:-1, 1:-1, 1:-1] = inner
            self._surface = ~interior.ravel()[self.flat]
            self._surface.flags.writeable = False        # shared by every caller of this frame
        return self._surface

    def touching(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Returns (M,) bool: voxels in mask a with a 26-neighbour in mask b.

        Few voxels in a: their 26 neighbours looked up. Many: b dilated by the 3³ block in the
        occupancy box, one axis at a time (the box's empty margin takes the shifts), read at a's
        voxels; a voxel of a that is in b itself is then looked up (the block holds it)."""
        ia = np.flatnonzero(a)
        out = np.zeros(self.M, bool)
        if ia.size == 0:
            return out
        bb = np.concatenate([b, [False]])                          # index -1 -> False
        if self._nbr26 is None and 26 * ia.size > self.lookup.size // 8:
            box = np.zeros(self.lookup.size, bool)
            box[self.flat[np.flatnonzero(b)]] = True
            box = box.reshape(self.lookup.shape)
            for ax in range(3):
                grown = box.copy()
                lo, hi = [slice(None)] * 3, [slice(None)] * 3
                lo[ax], hi[ax] = slice(None, -1), slice(1, None)
                grown[tuple(lo)] |= box[tuple(hi)]
                grown[tuple(hi)] |= box[tuple(lo)]
                box = grown
            out[ia] = box.ravel()[self.flat[ia]]
            own = ia[bb[ia]]
            if own.size:
                out[own] = bb[self._flat_lookup[self.flat[own][:, None] + (_N26 @ self._strides)[None, :]]].any(axis=1)
            return out
        if self._nbr26 is not None:
            nb = self._nbr26[ia]
        else:
            nb = self._flat_lookup[self.flat[ia][:, None] + (_N26 @ self._strides)[None, :]]
        out[ia] = bb[nb].any(axis=1)
        return out

    def components(self, mask: np.ndarray) -> tuple[np.ndarray, int]:
        """Returns (labels (M,) int, 0 outside mask, 1..n the 26-connected components, n),
        labelled in the mask's own bounding box (plus a margin): the same labels as in the
        whole box, on fewer cells."""
        loc = self.local[mask]
        if loc.size == 0:
            return np.zeros(self.M, np.int32), 0
        lo = loc.min(axis=0) - 1
        loc = tuple((loc - lo).T)
        sub = np.zeros(tuple(np.max(loc, axis=1) + 2), dtype=bool)
        sub[loc] = True
        lab, n = ndimage.label(sub, structure=np.ones((3, 3, 3), bool))
        out = np.zeros(self.M, lab.dtype)
        out[mask] = lab[loc]
        return out, n
