"""Ground-truth part labels of a hull's occupied voxels, computed from the geoms in 3D.

Independent of the renderer and of the carving: each occupied voxel's centre is tested
against the posed geoms (``bench.geom_voxels.geom_labels``). Occupied voxels inside no
person geom (the visual hull's excess over the body) get label -1.
"""

from __future__ import annotations


import numpy as np

from bench.geom_voxels import geom_labels
from tracker.body import PART_NAMES
from tracker.grid import VoxelGrid

__all__ = ["voxel_truth", "save_voxel_truth", "load_voxel_truth"]


def voxel_truth(grid: VoxelGrid, geoms, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Returns (M,) int8 PART_NAMES labels (-1: inside no person geom) of grid's occupied voxels,
    in ``grid.occupied_indices()`` order; xpos (G, 3), xmat (G, 3, 3) pose geoms."""
    return geom_labels(grid.occupied_points(), geoms, np.asarray(xpos), np.asarray(xmat).reshape(-1, 3, 3))


def save_voxel_truth(path, grid: VoxelGrid, labels: np.ndarray) -> None:
    """Writes .npz: indices (M, 3) int16 of the occupied voxels (C order), labels (M,) int8,
    part_names (10,) str."""
    np.savez_compressed(path, indices=grid.occupied_indices().astype(np.int16),
                        labels=np.asarray(labels, np.int8), part_names=np.array(PART_NAMES))


def load_voxel_truth(path) -> tuple[np.ndarray, np.ndarray]:
    """Returns (indices (M, 3) int, labels (M,) int8) written by save_voxel_truth."""
    with np.load(path) as f:
        return f["indices"].astype(np.int64), f["labels"].astype(np.int8)
