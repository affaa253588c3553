"""Ground-truth part labels of a hull's occupied voxels, computed from the geoms in 3D.

Independent of the renderer and of the carving: each occupied voxel's centre is tested
against the posed geoms (``bench.sensing.geom_voxels.geom_labels``). Occupied voxels inside no
person geom (the visual hull's excess over the body) get label -1. The run folder's
``voxel_truth/<frame>.npz`` files are written and read by ``bench.run_folder``.
"""

from __future__ import annotations


import numpy as np

from bench.sensing.geom_voxels import geom_labels
from tracker.grid import VoxelGrid

__all__ = ["voxel_truth"]


def voxel_truth(grid: VoxelGrid, geoms, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Returns (M,) int8 PART_NAMES labels (-1: inside no person geom) of grid's occupied voxels,
    in ``grid.occupied_indices()`` order; xpos (G, 3), xmat (G, 3, 3) pose geoms."""
    return geom_labels(grid.occupied_points(), geoms, np.asarray(xpos), np.asarray(xmat).reshape(-1, 3, 3))

