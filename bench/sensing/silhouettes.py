"""The silhouettes handed to the tracker, made from what the renderer saw.

A silhouette model is an object with ``__call__(frame, view) -> (C, H, W) bool``, where
``view`` is a :class:`RenderedView` (today the rendered person masks and part maps; a later
background-subtraction mode will want colour images, which the renderer can then add to
RenderedView without changing this interface). Models may keep state across frames (a
background model learns over time): call them in frame order. Randomness comes from
``np.random.default_rng((seed, frame))``, so a frame's noise does not depend on which frames
were made before it.

Modes (``[silhouettes] mode``): ``exact`` (the masks as rendered), ``noisy`` and ``bgsub``
(OpenCV background subtraction of the colour studio's images, ``view.images``; the model is
primed on the empty studio, ``BackgroundSubtraction.prime``). ``silhouette_scores`` compares
any mode's silhouettes with the exact ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bench.errors import InputError
from tracker.body import PART_NAMES

__all__ = ["RenderedView", "ExactSilhouettes", "NoisySilhouettes", "BackgroundSubtraction", "make_silhouette_model",
           "SILHOUETTE_MODES", "silhouette_scores"]


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One frame as the cameras saw it: masks (C, H, W) bool (person pixels), part_ids
    (C, H, W) int8 (PART_NAMES index or -1)."""

    masks: np.ndarray
    part_ids: np.ndarray
    #: (C, H, W, 3) uint8 sRGB colour images of the studio (bench.sensing.studio), or None
    images: np.ndarray | None = None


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


class BackgroundSubtraction:
    """Silhouettes from the colour images by one OpenCV background subtractor per camera
    (``cv2.createBackgroundSubtractorMOG2`` with ``bgsub_mixtures`` Gaussians per pixel, or
    ``...KNN``, ``bgsub_method``), then an opening
    and a closing with discs of ``bgsub_open_px`` / ``bgsub_close_px``.

    ``prime(frames)`` trains it on the empty studio (each frame (C, H, W, 3) uint8, e.g. the
    background plate with fresh sensor noise) before the first call; each call then updates
    the model at ``bgsub_learning_rate``. With ``bgsub_shadows`` the subtractor marks shadow
    pixels (darker than the background with its chroma; OpenCV's 127) and they are background;
    without, a shadow is foreground wherever it differs enough. The models keep state: call in
    frame order.
    """

    def __init__(self, cfg, n_cameras: int):
        self.cfg, self.n_cameras = cfg, int(n_cameras)
        self.primed = False
        thr = float(cfg.bgsub_threshold)
        hist = max(1, int(cfg.bgsub_prime_frames))
        if cfg.bgsub_method == "mog2":
            def make():
                m = cv2.createBackgroundSubtractorMOG2(hist, thr or 16.0, bool(cfg.bgsub_shadows))
                m.setNMixtures(int(cfg.bgsub_mixtures))
                return m
        elif cfg.bgsub_method == "knn":
            make = lambda: cv2.createBackgroundSubtractorKNN(hist, thr or 400.0, bool(cfg.bgsub_shadows))
        else:
            raise InputError(f"silhouettes.bgsub_method must be mog2 or knn, got {cfg.bgsub_method!r}")
        self.models = [make() for _ in range(self.n_cameras)]
        for m in self.models:
            m.setShadowThreshold(float(cfg.bgsub_shadow_ratio))
        r_open, r_close = int(cfg.bgsub_open_px), int(cfg.bgsub_close_px)
        disc = lambda r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        self._open = disc(r_open) if r_open else None
        self._close = disc(r_close) if r_close else None

    def prime(self, frames) -> None:
        """Trains every camera's model on the empty studio's frames ((C, H, W, 3) uint8 each), in order."""
        n = 0
        for imgs in frames:
            n += 1
            for c, m in enumerate(self.models):
                m.apply(np.ascontiguousarray(imgs[c]), learningRate=1.0 / n)   # the running mean of the frames
        if n == 0:
            raise ValueError("background subtraction needs at least one empty-studio frame to be primed on")
        self.primed = True

    def segment(self, images: np.ndarray, learning_rate: float | None = None) -> np.ndarray:
        """Returns (C, H, W) bool foreground of the (C, H, W, 3) uint8 images, after morphology."""
        if not self.primed:
            raise RuntimeError("BackgroundSubtraction.prime must be called before the first frame")
        lr = float(self.cfg.bgsub_learning_rate if learning_rate is None else learning_rate)
        out = np.empty(images.shape[:3], bool)
        for c, m in enumerate(self.models):
            fg = m.apply(np.ascontiguousarray(images[c]), learningRate=lr)
            u8 = np.where(fg == 255, np.uint8(255), np.uint8(0))      # shadows (127) are background
            if self._open is not None:
                u8 = cv2.morphologyEx(u8, cv2.MORPH_OPEN, self._open)
            if self._close is not None:
                u8 = cv2.morphologyEx(u8, cv2.MORPH_CLOSE, self._close)
            out[c] = u8 > 0
        return out

    def __call__(self, frame: int, view: RenderedView) -> np.ndarray:
        if view.images is None:
            raise ValueError("silhouettes.mode = bgsub needs the studio's colour images (RenderedView.images)")
        return self.segment(view.images)


def silhouette_scores(exact: np.ndarray, sil: np.ndarray) -> dict[str, np.ndarray]:
    """Returns per camera (C,) arrays of one frame's silhouettes sil (C, H, W) bool against
    the exact ones: ``iou`` (intersection over union; NaN where both are empty), ``fp_rate``
    (silhouette pixels outside the exact one over the exact background's pixels) and
    ``fn_rate`` (exact pixels missed over the exact silhouette's pixels; NaN when it is empty)."""
    exact = np.asarray(exact, bool)
    sil = np.asarray(sil, bool)
    n = exact.shape[1] * exact.shape[2]
    # per camera: count_nonzero of a whole array counts bytes fast, with an axis it sums
    count = lambda m: np.array([np.count_nonzero(c) for c in m], float)
    pos, found = count(exact), count(sil)
    inter = count(exact & sil)
    union, neg = pos + found - inter, n - pos
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"iou": np.where(union > 0, inter / union, np.nan),
                "fp_rate": np.where(neg > 0, (found - inter) / neg, np.nan),
                "fn_rate": np.where(pos > 0, (pos - inter) / pos, np.nan)}


#: mode name -> factory(cfg, seed, n_cameras)
SILHOUETTE_MODES = {
    "exact": lambda cfg, seed, n: ExactSilhouettes(),
    "noisy": NoisySilhouettes,
    "bgsub": lambda cfg, seed, n: BackgroundSubtraction(cfg, n),
}


def make_silhouette_model(cfg, seed: int, n_cameras: int):
    """Returns the silhouette model of ``[silhouettes]`` cfg (bench.scenario.SilhouettesConfig);
    a bgsub model must be primed (``BackgroundSubtraction.prime``) before its first frame."""
    try:
        factory = SILHOUETTE_MODES[cfg.mode]
    except KeyError:
        raise InputError(f"silhouettes.mode must be one of {sorted(SILHOUETTE_MODES)}, got {cfg.mode!r}") from None
    return factory(cfg, seed, n_cameras)
