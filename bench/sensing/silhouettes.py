"""The silhouettes handed to the tracker, made from what the renderer saw.

A silhouette model is an object with ``__call__(frame, view) -> (C, H, W) bool``, where
``view`` is a :class:`RenderedView` (today the rendered person masks and part maps; a later
background-subtraction mode will want colour images, which the renderer can then add to
RenderedView without changing this interface). Models may keep state across frames (a
background model learns over time): call them in frame order. Randomness comes from
``np.random.default_rng((seed, frame))``, so a frame's noise does not depend on which frames
were made before it.

Modes (``[silhouettes] mode``): ``exact`` (the masks as rendered) and ``noisy``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bench.errors import InputError
from tracker.body import PART_NAMES

__all__ = ["RenderedView", "ExactSilhouettes", "NoisySilhouettes", "make_silhouette_model", "SILHOUETTE_MODES"]


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One frame as the cameras saw it: masks (C, H, W) bool (person pixels), part_ids
    (C, H, W) int8 (PART_NAMES index or -1)."""

    masks: np.ndarray
    part_ids: np.ndarray


class ExactSilhouettes:
    """The rendered person masks, unchanged."""

    def __call__(self, frame: int, view: RenderedView) -> np.ndarray:
        return view.masks.copy()


class NoisySilhouettes:
    """Rendered masks with seeded segmentation errors, applied per camera in this order:

    1. drop_part: the pixels of part drop_part vanish in camera drop_camera;
    2. boundary: erosion or dilation by k px, k uniform in [-boundary_px, boundary_px];
    3. holes: ``holes`` discs of radius hole_radius_px centred on random person pixels;
    4. salt and pepper: a fraction salt_pepper_rate of all pixels flipped.
    """

    def __init__(self, cfg, seed: int, n_cameras: int):
        self.cfg, self.seed = cfg, int(seed)
        self.drop_index = None
        if cfg.drop_part:
            if cfg.drop_part not in PART_NAMES:
                raise InputError(f"silhouettes.drop_part must be one of {list(PART_NAMES)} or \"\", "
                                 f"got {cfg.drop_part!r}")
            if cfg.drop_camera >= n_cameras:
                raise InputError(f"silhouettes.drop_camera must be below cameras.count = {n_cameras}, "
                                 f"got {cfg.drop_camera}")
            self.drop_index = PART_NAMES.index(cfg.drop_part)

    def __call__(self, frame: int, view: RenderedView) -> np.ndarray:
        cfg = self.cfg
        rng = np.random.default_rng((self.seed, 0x5111, int(frame)))
        out = view.masks.copy()
        for c in range(out.shape[0]):
            m = out[c]
            if self.drop_index is not None and c == cfg.drop_camera:
                m &= view.part_ids[c] != self.drop_index
            if cfg.boundary_px:
                k = int(rng.integers(-cfg.boundary_px, cfg.boundary_px + 1))
                if k:
                    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(k) + 1, 2 * abs(k) + 1))
                    op = cv2.dilate if k > 0 else cv2.erode
                    m[:] = op(m.view(np.uint8), disc).astype(bool)
            if cfg.holes:
                rows, cols = np.nonzero(m)
                if rows.size:
                    pick = rng.integers(0, rows.size, cfg.holes)
                    u8 = m.view(np.uint8)
                    for r, q in zip(rows[pick], cols[pick]):
                        cv2.circle(u8, (int(q), int(r)), int(cfg.hole_radius_px), 0, thickness=-1)
            if cfg.salt_pepper_rate:
                flip = rng.random(m.shape) < cfg.salt_pepper_rate
                m ^= flip
        return out


#: mode name -> factory(cfg, seed, n_cameras)
SILHOUETTE_MODES = {
    "exact": lambda cfg, seed, n: ExactSilhouettes(),
    "noisy": NoisySilhouettes,
}


def make_silhouette_model(cfg, seed: int, n_cameras: int):
    """Returns the silhouette model of ``[silhouettes]`` cfg (bench.scenario.SilhouettesConfig)."""
    try:
        factory = SILHOUETTE_MODES[cfg.mode]
    except KeyError:
        raise InputError(f"silhouettes.mode must be one of {sorted(SILHOUETTE_MODES)}, got {cfg.mode!r}") from None
    return factory(cfg, seed, n_cameras)
