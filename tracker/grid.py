"""The voxel grid: the only thing the tracker sees of the world.

Index (i, j, k) has its centre at ``origin + (i + 0.5, j + 0.5, k + 0.5) * voxel_size``
(metres, world frame, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["VoxelGrid", "true_indices"]


def true_indices(mask: np.ndarray) -> np.ndarray:
    """Returns the (M, ndim) integer indices of mask's True entries in C order, as
    ``np.argwhere`` does, 10-20 times faster on a voxel grid (argwhere goes through
    ``nonzero``'s per-axis pass; one flat search and ``unravel_index`` do not)."""
    mask = np.asarray(mask)
    if mask.ndim < 2 or mask.size == 0:
        return np.stack(np.unravel_index(np.flatnonzero(mask), mask.shape), axis=1)
    # only the slabs (first index) that hold a True entry are searched: a person fills a
    # fraction of the capture volume's slabs; the order and the indices are unchanged
    rows = np.flatnonzero(mask.reshape(mask.shape[0], -1).any(axis=1))
    if rows.size == 0:
        return np.zeros((0, mask.ndim), np.int64)
    a, b = int(rows[0]), int(rows[-1]) + 1
    out = np.stack(np.unravel_index(np.flatnonzero(mask[a:b]), (b - a,) + mask.shape[1:]), axis=1)
    out[:, 0] += a
    return out


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """occupancy : (nx, ny, nz) bool; origin : (3,) m, the grid's minimum corner;
    voxel_size : edge length in m."""

    occupancy: np.ndarray
    origin: np.ndarray
    voxel_size: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.occupancy.shape)

    def occupied_indices(self) -> np.ndarray:
        """Returns the (M, 3) integer indices of occupied voxels (C order)."""
        return true_indices(self.occupancy)

    def centers(self, idx: np.ndarray) -> np.ndarray:
        """Returns the (M, 3) world centres of voxel indices idx (M, 3)."""
        return np.asarray(self.origin) + (np.asarray(idx) + 0.5) * self.voxel_size

    def occupied_points(self) -> np.ndarray:
        """Returns the (M, 3) world centres of occupied voxels, in occupied_indices order."""
        return self.centers(self.occupied_indices())

    @classmethod
    def empty_like(cls, bounds_min, bounds_max, voxel_size: float) -> "VoxelGrid":
        """Returns an empty grid covering [bounds_min, bounds_max] with cubes of voxel_size."""
        lo = np.asarray(bounds_min, float)
        n = np.maximum(1, np.ceil((np.asarray(bounds_max, float) - lo) / voxel_size - 1e-9).astype(int))
        return cls(np.zeros(tuple(n), bool), lo, float(voxel_size))

    def save(self, path) -> None:
        """Writes the grid as .npz: ``occupancy_bits`` (the occupancy in C order, packed 8 voxels
        a byte, ``numpy.packbits``), ``shape`` (3,), ``origin`` (3,) m, ``voxel_size`` m.
        Packed, a 25 mm grid compresses in about a millisecond against seven unpacked."""
        np.savez_compressed(path, occupancy_bits=np.packbits(self.occupancy, axis=None),
                            shape=np.asarray(self.shape, np.int64), origin=np.asarray(self.origin, float),
                            voxel_size=np.float64(self.voxel_size))

    @classmethod
    def load(cls, path) -> "VoxelGrid":
        """Returns the grid written by save (or by earlier versions, with an unpacked
        ``occupancy`` (nx, ny, nz) bool); a file that holds neither raises KeyError, one whose
        bits do not fill its shape ValueError."""
        with np.load(path) as f:
            origin, size = f["origin"].astype(float), float(f["voxel_size"])
            if "occupancy" in f.files:
                return cls(f["occupancy"].astype(bool), origin, size)
            shape = tuple(int(n) for n in f["shape"])
            bits = f["occupancy_bits"]
            n = int(np.prod(shape))
            if len(shape) != 3 or bits.size * 8 < n or bits.size * 8 - n >= 8:
                raise ValueError(f"occupancy_bits holds {bits.size * 8} bits, shape {shape} needs {n}")
            return cls(np.unpackbits(bits, count=n).astype(bool).reshape(shape), origin, size)
