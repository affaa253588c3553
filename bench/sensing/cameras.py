"""The bench's camera rig: built from ``[cameras]``, written as OpenCV YAML, seeded calibration error.

The camera type, the projection and the YAML reader/writer are the tracker's own
(``tracker.cameras``): one implementation, which the bench reuses. This module adds what
only the bench knows: where the cameras stand and how wrong the calibration handed to the
tracker is.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np

from bench.errors import InputError
from tracker.cameras import Camera, read_rig, write_rig
from tracker.errors import TrackerInputError

__all__ = ["Camera", "look_at_camera", "make_rig", "perturb_rig", "volume_margin_px", "volume_corners", "rig_view", "rig_view_warning",
           "write_rig", "read_rig_files", "volume_center"]


def volume_center(bounds) -> np.ndarray:
    """Returns the centre (3,) of a capture volume [[xmin, ymin, zmin], [xmax, ymax, zmax]]."""
    b = np.asarray(bounds, float)
    return 0.5 * (b[0] + b[1])


def look_at_camera(center, target, focal_px: float, width: int, height: int) -> Camera:
    """Returns an undistorted pinhole camera at center (3,) looking at target (3,), image up = world +z.

    The principal point is the image centre ((W - 1) / 2, (H - 1) / 2) in OpenCV's
    pixel-centre coordinates. A camera looking straight up or down uses world +y as up.
    """
    c = np.asarray(center, float)
    z = np.asarray(target, float) - c
    n = np.linalg.norm(z)
    if n < 1e-9:
        raise InputError(f"a camera's target must differ from its position, got both {c.tolist()}")
    z /= n
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)                       # image right
    x /= np.linalg.norm(x)
    y = np.cross(z, x)                        # image down
    R = np.stack([x, y, z])                   # rows: camera axes in world coordinates
    K = np.array([[focal_px, 0.0, (width - 1) / 2], [0.0, focal_px, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera(K=K, dist=np.zeros(5), R_cam_world=R, t_cam_world=-R @ c, width=int(width), height=int(height))


def make_rig(cfg, bounds) -> list[Camera]:
    """Returns the true cameras of ``[cameras]`` cfg (bench.scenario.CamerasConfig).

    ring: camera i at azimuth 360° i / count (camera 0 on +x), radius_m from the target's
    vertical axis, at height_m, looking at cfg.target or else the centre of bounds.
    list: cfg.positions[i] looking at cfg.targets[i]. Every camera has the lens distortion
    cfg.distortion.
    """
    target = np.asarray(cfg.target, float) if cfg.target else volume_center(bounds)
    if cfg.layout == "ring":
        az = 2 * np.pi * np.arange(cfg.count) / cfg.count
        centres = np.stack([target[0] + cfg.radius_m * np.cos(az), target[1] + cfg.radius_m * np.sin(az),
                            np.full(cfg.count, cfg.height_m)], axis=1)
        targets = np.repeat(target[None], cfg.count, axis=0)
    else:
        centres = np.asarray(cfg.positions, float)
        targets = np.asarray(cfg.targets, float)
    dist = np.asarray(cfg.distortion, float)
    return [dataclasses.replace(look_at_camera(c, t, cfg.focal_px, cfg.width, cfg.height), dist=dist.copy())
            for c, t in zip(centres, targets)]


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    return cv2.Rodrigues(axis * angle)[0]


def perturb_rig(cameras, rotation_error_deg: float, translation_error_mm: float,
                rng: np.random.Generator) -> list[Camera]:
    """Returns the cameras with a calibration error, as handed to the tracker.

    Each camera is turned by exactly rotation_error_deg about a uniformly random axis
    (about its own centre) and its centre is moved by exactly translation_error_mm in a
    uniformly random direction; intrinsics are kept. Zero errors return equal cameras.
    """
    out = []
    for cam in cameras:
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        R = _axis_angle(ax, np.radians(rotation_error_deg)) @ cam.R_cam_world
        c = cam.center + d * translation_error_mm * 1e-3
        out.append(Camera(K=cam.K.copy(), dist=cam.dist.copy(), R_cam_world=R, t_cam_world=-R @ c,
                          width=cam.width, height=cam.height))
    return out


def volume_corners(bounds) -> np.ndarray:
    """Returns the 8 corners (8, 3) of a capture volume [[xmin, ymin, zmin], [xmax, ymax, zmax]]."""
    b = np.asarray(bounds, float)
    return np.array([[b[i][0], b[j][1], b[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


def volume_margin_px(cam: Camera, bounds) -> float:
    """Returns how far (px) the projected capture volume stays inside cam's image: the
    smallest distance of a projected corner of bounds to the image border (negative: some
    of the volume is out of view or behind the camera)."""
    uv, z = cam.project(volume_corners(bounds))
    if np.any(z <= 0):
        return -np.inf
    # pixel centres run from 0 to W - 1; the image edge is half a pixel beyond
    m = np.concatenate([uv[:, 0] + 0.5, cam.width - 0.5 - uv[:, 0], uv[:, 1] + 0.5, cam.height - 0.5 - uv[:, 1]])
    return float(m.min())


def read_rig_files(folder) -> list[Camera]:
    """Returns the cameras of folder/cam<i>.yml; bad or missing files raise InputError."""
    try:
        return read_rig(Path(folder))
    except TrackerInputError as e:
        raise InputError(str(e)) from None


def rig_view(cfg, bounds) -> dict:
    """Returns what the rig of ``[cameras]`` cfg sees of the capture volume, for checks.json:
    ``min_margin_px`` (``volume_margin_px`` over the cameras), ``partial_cameras`` (those
    whose image leaves part of the volume out: with every camera needed for a voxel, the hull
    there is carved away) and ``whole_volume_in_view``."""
    margins = [volume_margin_px(cam, bounds) for cam in make_rig(cfg, bounds)]
    partial = [i for i, m in enumerate(margins) if m < 0]
    return {"whole_volume_in_view": not partial, "partial_cameras": partial,
            "min_margin_px": float(min(margins)) if np.isfinite(min(margins)) else None}


def rig_view_warning(view: dict) -> str | None:
    """Returns one line warning that cameras see only part of the volume, or None."""
    if view["whole_volume_in_view"]:
        return None
    cams = ", ".join(str(i) for i in view["partial_cameras"])
    return (f"camera{'s' if len(view['partial_cameras']) > 1 else ''} {cams} see{'' if len(view['partial_cameras']) > 1 else 's'} "
            f"only part of the capture volume (by {-(view['min_margin_px'] or 0.0):.0f} px at worst): the visual hull is "
            f"carved away where a camera does not see")
