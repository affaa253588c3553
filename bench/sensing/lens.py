"""Lens distortion of rendered images: a pinhole render seen through OpenCV's distortion model.

Mitsuba renders pinhole images. A camera with distortion coefficients (k1, k2, p1, p2, k3)
sees, at its pixel (u, v), what the pinhole camera of the same K sees at
``K · undistort(K⁻¹ (u, v, 1))``. ``undistortion_rays`` finds that undistorted normalised
point of every pixel centre with ``cv2.undistortPoints`` (iterated until it projects back
within 1e-6 px); ``LensRenderer`` renders the pinhole image on a canvas wide enough to hold
every such point (barrel distortion looks beyond the pinhole image's border) and remaps it
through the camera (``cv2.remap``, nearest neighbour: masks and part ids are labels).
``LensStudio`` does the same for the colour studio (bilinear, on the linear render, before the
sensor noise, so that the noise stays per pixel).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

import cv2
import numpy as np

from bench.sensing.render import cached_renderer
from bench.sensing.studio import StudioRenderer
from tracker.cameras import Camera

__all__ = ["undistortion_rays", "is_distorted", "LensRenderer", "lens_renderer", "LensStudio", "studio_renderer"]

#: undistortPoints stops when a point projects back within this many px (or after 200 steps)
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-6)


def is_distorted(cam: Camera) -> bool:
    """Returns whether cam has a nonzero distortion coefficient."""
    return bool(np.any(np.asarray(cam.dist) != 0))


def _rays(K_bytes: bytes, dist_bytes: bytes, width: int, height: int, scale: int) -> np.ndarray:
    K = np.frombuffer(K_bytes).reshape(3, 3)
    dist = np.frombuffer(dist_bytes)
    s = int(scale)
    cols, rows = np.meshgrid(np.arange(width * s), np.arange(height * s))
    # the centre of sub-pixel (row, col) of a scale x scale split of each pixel
    uv = np.stack([(cols + 0.5) / s - 0.5, (rows + 0.5) / s - 0.5], -1).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(uv, K, dist, R=None, P=None, criteria=_UNDISTORT_CRITERIA)
    # float32: 1e-7 of a focal length, and what cv2.remap and cv2.perspectiveTransform take
    out = xy.reshape(height * s, width * s, 2).astype(np.float32)
    out.setflags(write=False)
    return out


_rays_cached = lru_cache(maxsize=4)(_rays)


def undistortion_rays(cam: Camera, scale: int = 1) -> np.ndarray:
    """Returns (H s, W s, 2) float32: the undistorted normalised image point (x, y) (z = 1 in
    camera coordinates) seen by each pixel centre of cam, or, with scale s > 1, by the centre of
    each of the s x s sub-pixels of every pixel (read-only, cached per intrinsics)."""
    d = np.asarray(cam.dist, np.float64)
    return _rays_cached(np.asarray(cam.K, np.float64).tobytes(), d.tobytes(), int(cam.width), int(cam.height),
                        int(scale))


def _pinhole_canvas(cameras: Sequence[Camera]) -> tuple[list[Camera], int, int, list[np.ndarray]]:
    """Returns (pinhole render cameras, canvas width, height, per camera the (H, W, 2) float32
    canvas pixel each of its pixels samples). Each render camera is the camera without
    distortion, its principal point moved so that a common canvas holds every point its
    pixels see (the pinhole image itself at least)."""
    pts = []
    for cam in cameras:
        xy = undistortion_rays(cam)
        K = cam.K
        u = K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2]
        v = K[1, 1] * xy[..., 1] + K[1, 2]
        pts.append((u, v))
    # the canvas: the pinhole image grown by whole pixels to hold every sample (+1 px for nearest)
    left = max(0, max(math.ceil(-u.min()) + 1 for u, _ in pts))
    top = max(0, max(math.ceil(-v.min()) + 1 for _, v in pts))
    right = max(0, max(math.ceil(u.max() - (c.width - 1)) + 1 for (u, _), c in zip(pts, cameras)))
    bottom = max(0, max(math.ceil(v.max() - (c.height - 1)) + 1 for (_, v), c in zip(pts, cameras)))
    W = cameras[0].width + left + right
    H = cameras[0].height + top + bottom
    render_cams, maps = [], []
    for cam, (u, v) in zip(cameras, pts):
        K = cam.K.copy()
        K[0, 2] += left
        K[1, 2] += top
        render_cams.append(Camera(K=K, dist=np.zeros(5), R_cam_world=cam.R_cam_world, t_cam_world=cam.t_cam_world,
                                  width=W, height=H))
        maps.append(np.stack([u + left, v + top], -1).astype(np.float32))
    return render_cams, W, H, maps


class LensRenderer:
    """A bench.sensing.render.Renderer of distorted cameras: the pinhole render on a wider
    canvas, remapped through each camera's distortion (nearest neighbour). Same interface:
    ``render`` returns (masks (C, H, W) bool, part_ids (C, H, W) int8), ``render_occluders``
    (C, H, W) bool, ``variant``."""

    def __init__(self, cameras: Sequence[Camera], width: int, height: int, geoms, variant: str = "llvm_ad_rgb",
                 visible=None):
        cameras = list(cameras)
        render_cams, W, H, maps = _pinhole_canvas(cameras)
        self.pinhole = cached_renderer(render_cams, W, H, geoms, variant, visible)
        self.variant = self.pinhole.variant
        self.width, self.height = int(width), int(height)
        self._maps = maps

    def _remap(self, images: np.ndarray) -> np.ndarray:
        return np.stack([cv2.remap(img, m, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                         for img, m in zip(images, self._maps)])

    def render(self, xpos, xmat, frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Returns (masks (C, H, W) bool, part_ids (C, H, W) int8) seen through the lenses."""
        _, part_ids = self.pinhole.render(xpos, xmat, frame)
        # int16: cv2.remap takes no int8; the background's -1 survives the round trip
        parts = self._remap(part_ids.astype(np.int16) + 1).astype(np.int8) - 1
        return parts >= 0, parts

    def render_occluders(self, xpos, xmat) -> np.ndarray:
        """Returns (C, H, W) bool: the occluder pixels seen through the lenses."""
        occ = self.pinhole.render_occluders(xpos, xmat)
        return self._remap(occ.view(np.uint8)) > 0


def lens_renderer(cameras: Sequence[Camera], width: int, height: int, geoms, variant: str = "llvm_ad_rgb",
                  visible=None):
    """Returns the renderer of these cameras: bench.sensing.render.cached_renderer when none
    is distorted, else a LensRenderer."""
    if not any(is_distorted(c) for c in cameras):
        return cached_renderer(cameras, width, height, geoms, variant, visible)
    return LensRenderer(cameras, width, height, geoms, variant, visible)


class LensStudio(StudioRenderer):
    """The colour studio (bench.sensing.studio.StudioRenderer) seen through the cameras'
    lenses: each camera's linear render on the pinhole canvas, remapped through its
    distortion (bilinear) before the sensor noise; same interface and arguments."""

    def __init__(self, cameras: Sequence[Camera], width: int, height: int, geoms, studio, centre, seed: int,
                 variant: str = "llvm_ad_rgb", visible=None, person: bool = True):
        render_cams, W, H, maps = _pinhole_canvas(list(cameras))
        super().__init__(render_cams, W, H, geoms, studio, centre, seed, variant, visible, person=person)
        self._maps = maps

    def render_linear(self, cam: int, frame: int) -> np.ndarray:
        """Returns camera cam's (H, W, 3) linear RGB render through its lens."""
        img = np.ascontiguousarray(super().render_linear(cam, frame), np.float32)
        return cv2.remap(img, self._maps[cam], None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def studio_renderer(cameras: Sequence[Camera], width: int, height: int, geoms, studio, centre, seed: int,
                    variant: str = "llvm_ad_rgb", visible=None, person: bool = True):
    """Returns the colour studio of these cameras: a StudioRenderer when none is distorted,
    else a LensStudio."""
    cls = LensStudio if any(is_distorted(c) for c in cameras) else StudioRenderer
    return cls(cameras, width, height, geoms, studio, centre, seed, variant, visible, person=person)
