"""Benchmark: carving the humanoid's silhouettes with 6 cameras over 3 x 3 x 2.4 m
(targets <= 5 ms at 25 mm, <= 40 ms at 10 mm, peak memory at 10 mm <= 1 GiB), against a
naive projection of every voxel centre (and Open3D's carve_silhouette when installed)."""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from bench.perf.render import walking_poses
from bench.perf.timing import median_times
from bench.scenario import CamerasConfig, VoxelsConfig
from bench.sensing.cameras import make_rig
from bench.sensing.render import Renderer
from tracker.visual_hull import VisualHull


def naive_carve(cameras, grid, silhouettes) -> np.ndarray:
    """Returns the occupancy by projecting every voxel centre in every camera (the baseline)."""
    idx = np.indices(grid.shape).reshape(3, -1).T
    votes = np.zeros(len(idx), np.int8)
    for c, cam in enumerate(cameras):
        for s in range(0, len(idx), 4_000_000):
            rows, cols, inside = cam.pixels(grid.centers(idx[s:s + 4_000_000]))
            votes[s:s + 4_000_000] += inside & silhouettes[c][rows, cols]
    return (votes >= len(cameras)).reshape(grid.shape)


def _open3d_ms(cameras, bounds, voxel_size, silhouettes, n):
    try:
        import open3d as o3d    # optional: the baseline is measured only where it is installed
    except ImportError:
        return None
    lo, hi = np.asarray(bounds, float)
    params = []
    for cam in cameras:
        p = o3d.camera.PinholeCameraParameters()
        p.intrinsic = o3d.camera.PinholeCameraIntrinsic(cam.width, cam.height, cam.K[0, 0], cam.K[1, 1],
                                                        cam.K[0, 2], cam.K[1, 2])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cam.R_cam_world, cam.t_cam_world
        p.extrinsic = T
        params.append(p)
    masks = [o3d.geometry.Image(s.astype(np.float32)) for s in silhouettes]

    def one():
        vg = o3d.geometry.VoxelGrid.create_dense(lo, [0.5, 0.5, 0.5], voxel_size, *(hi - lo))
        for m, p in zip(masks, params):
            vg.carve_silhouette(m, p, keep_voxels_outside_image=False)

    return float(np.median(median_times(one, n, warmup=1)))


def run(quick: bool) -> list[dict]:
    cfg, bounds = CamerasConfig(), VoxelsConfig().bounds
    rig = make_rig(cfg, bounds)
    hum, poses = walking_poses()
    r = Renderer(rig, cfg.width, cfg.height, hum.geoms)
    sils = [r.render(xpos, xmat)[0] for xpos, xmat in poses]
    rows = []
    for size_mm, target in ((25.0, 5.0), (10.0, 40.0)):
        tracemalloc.start()
        t0 = time.perf_counter()
        vh = VisualHull(rig, bounds, size_mm * 1e-3)
        build_s = time.perf_counter() - t0
        vh.carve(sils[0])
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        k = [0]

        def one():
            vh.carve(sils[k[0] % len(sils)])
            k[0] += 1

        med = float(np.median(median_times(one, 10 if quick else 40, warmup=2)))
        res = vh.carve(sils[0])
        t0 = time.perf_counter()
        naive = naive_carve(rig, res.grid, sils[0])
        naive_ms = 1e3 * (time.perf_counter() - t0)
        same = bool(np.array_equal(naive, res.grid.occupancy))
        nx, ny, nz = res.grid.shape
        row = {"name": f"carve {len(rig)} cams {size_mm:.0f} mm {nx}x{ny}x{nz}, peak {peak / 2**30:.2f} GiB",
               "median_ms": med, "target_ms": target, "baseline": "naive projection", "baseline_ms": naive_ms,
               "ratio": naive_ms / med,
               "peak_gib": peak / 2**30, "peak_target_gib": 1.0, "build_s": build_s,
               "note": f"peak memory {peak / 2**30:.2f} GiB incl. rig lookups ({build_s:.1f} s once per rig); "
                       f"equal to naive: {same}"}
        o3d_ms = _open3d_ms(rig, bounds, size_mm * 1e-3, sils[0], 3 if quick else 5)
        if o3d_ms is not None:
            row["note"] += f"; Open3D carve_silhouette {o3d_ms:.1f} ms ({o3d_ms / med:.1f}x)"
        else:
            row["note"] += "; Open3D not installed"
        rows.append(row)
        del vh, res, naive
    return rows
