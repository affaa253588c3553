"""Calibrated pinhole cameras as a capture system has them: OpenCV FileStorage YAML files.

Convention (OpenCV): a world point X (m) has camera coordinates ``x_cam = R_cam_world X +
t_cam_world`` (x right, y down, z forward); its pixel is ``K · distort(x_cam / z_cam)``,
with integer pixel coordinates at pixel centres, so (u, v) falls in pixel
``(row, col) = (floor(v + 0.5), floor(u + 0.5))``.

File keys: ``camera_matrix`` (3x3), ``distortion_coefficients`` (1xN, N in 0, 4, 5, 8),
``rvec`` (3x1 Rodrigues vector of R_cam_world), ``tvec`` (3x1, m), ``image_width``,
``image_height``. ``cv2.FileStorage`` reads and writes them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from .errors import TrackerInputError

__all__ = ["Camera", "fold_radius2", "read_camera", "write_camera", "read_rig", "write_rig", "camera_file_name"]

_DIST_SIZES = (0, 4, 5, 8)


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera.

    K : (3, 3) intrinsics (px); dist : (N,) OpenCV distortion (k1, k2, p1, p2[, k3[, k4, k5, k6]]);
    R_cam_world : (3, 3) rotation; t_cam_world : (3,) m; width, height : image size (px).
    """

    K: np.ndarray
    dist: np.ndarray
    R_cam_world: np.ndarray
    t_cam_world: np.ndarray
    width: int
    height: int

    @property
    def rvec(self) -> np.ndarray:
        """Returns the (3,) Rodrigues vector of R_cam_world."""
        return cv2.Rodrigues(np.asarray(self.R_cam_world, float))[0].ravel()

    @property
    def center(self) -> np.ndarray:
        """Returns the camera centre (3,) in world coordinates (m)."""
        return -self.R_cam_world.T @ self.t_cam_world

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """Returns camera coordinates (N, 3) of world points X (N, 3)."""
        # (R Xᵀ)ᵀ: numpy's matmul is several times faster this way round for (N, 3) inputs
        return (self.R_cam_world @ np.asarray(X, float).T).T + self.t_cam_world

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns (uv (N, 2) pixel coordinates, z (N,) depth in m) of world points X (N, 3).

        The distortion model is OpenCV's (radial k1..k6, tangential p1, p2); points with
        z <= 0 are behind the camera and their uv is meaningless.
        """
        Xc = self.to_camera(X)
        z = Xc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = Xc[:, 0] / z
            y = Xc[:, 1] / z
        d = np.zeros(8)
        d[:len(self.dist)] = self.dist
        if np.any(d):
            k1, k2, p1, p2, k3, k4, k5, k6 = d
            r2 = x * x + y * y
            radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
            xy = x * y
            x, y = (x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x * x),
                    y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * xy)
        K = self.K
        uv = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=1)
        return uv, z

    def pixels(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns (rows (N,), cols (N,), inside (N,) bool) of the pixels world points X (N, 3)
        fall in; inside is False behind the camera, outside the image, or beyond the radius where
        the lens model folds over (``fold_radius2``: a direction far outside the field of view
        whose distorted image would land back inside it)."""
        uv, z = self.project(X)
        with np.errstate(invalid="ignore"):
            cols = np.floor(uv[:, 0] + 0.5)
            rows = np.floor(uv[:, 1] + 0.5)
            inside = (z > 0) & (cols >= 0) & (cols < self.width) & (rows >= 0) & (rows < self.height)
            r2_max = fold_radius2(tuple(float(v) for v in self.dist))
            if np.isfinite(r2_max):
                Xc = self.to_camera(X)
                inside &= (Xc[:, 0] ** 2 + Xc[:, 1] ** 2) < r2_max * Xc[:, 2] ** 2
        rows = np.where(inside, rows, 0).astype(np.int64)
        cols = np.where(inside, cols, 0).astype(np.int64)
        return rows, cols, inside


#: fold_radius2 looks for the fold out to this normalised radius (85 degrees off axis)
_FOLD_SEARCH_R = 11.5


@lru_cache(maxsize=64)
def fold_radius2(dist: tuple[float, ...]) -> float:
    """Returns the squared normalised radius r² (x² + y², z = 1) where OpenCV's radial model with
    coefficients dist stops growing with r (beyond it distorted images fold back), inf when it
    grows out to 85 degrees off axis; the tangential terms are small and left out."""
    d = np.zeros(8)
    d[:len(dist)] = dist
    k1, k2, _, _, k3, k4, k5, k6 = d
    if not np.any(d[[0, 1, 4, 5, 6, 7]]):
        return float("inf")
    r = np.linspace(0.0, _FOLD_SEARCH_R, 100_001)
    r2 = r * r
    rd = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    stop = np.flatnonzero(np.diff(rd) <= 0)
    return float(r2[stop[0]]) if stop.size else float("inf")


def camera_file_name(i: int) -> str:
    """Returns the file name of camera i in a rig folder: cam<i>.yml."""
    return f"cam{i}.yml"


def write_camera(cam: Camera, path) -> None:
    """Writes cam as an OpenCV FileStorage YAML file."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        fs.write("image_width", int(cam.width))
        fs.write("image_height", int(cam.height))
        fs.write("camera_matrix", np.asarray(cam.K, np.float64))
        fs.write("distortion_coefficients", np.asarray(cam.dist, np.float64).reshape(1, -1))
        fs.write("rvec", cam.rvec.reshape(3, 1))
        fs.write("tvec", np.asarray(cam.t_cam_world, np.float64).reshape(3, 1))
    finally:
        fs.release()


def _mat(fs, key: str, path, sizes: tuple[int, ...]) -> np.ndarray:
    node = fs.getNode(key)
    m = None if node.empty() else node.mat()
    if key == "distortion_coefficients" and node.empty():
        return np.zeros(0)
    if m is None or m.size not in sizes:
        want = " or ".join(str(s) for s in sizes)
        got = "nothing" if m is None else f"{m.size} values"
        raise TrackerInputError(f"{key} must be a matrix of {want} values, got {got} ({path})")
    m = np.asarray(m, np.float64)
    if not np.all(np.isfinite(m)):
        raise TrackerInputError(f"{key} must be finite, got {m.ravel().tolist()} ({path})")
    return m


def _int(fs, key: str, path) -> int:
    node = fs.getNode(key)
    if node.empty() or not node.isInt() or node.real() <= 0:
        got = "nothing" if node.empty() else repr(node.string() or node.real())
        raise TrackerInputError(f"{key} must be a positive integer, got {got} ({path})")
    return int(node.real())


def read_camera(path) -> Camera:
    """Returns the camera of an OpenCV FileStorage YAML file; TrackerInputError when the file is
    missing, not readable by cv2.FileStorage, or lacks a key."""
    path = Path(path)
    if not path.is_file():
        raise TrackerInputError(f"camera file not found: {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:       # OpenCV 5 raises SystemError wrapping cv2.error
        cause = e.__cause__ if isinstance(e, SystemError) and e.__cause__ is not None else e
        lines = str(cause).strip().splitlines()
        msg = lines[-1].strip() if lines else "parse error"
        raise TrackerInputError(f"expected an OpenCV FileStorage YAML camera file, got unreadable text "
                                f"({msg[:120]}) ({path})") from None
    try:
        if not fs.isOpened():
            raise TrackerInputError(f"expected an OpenCV FileStorage YAML camera file, could not open {path}")
        width, height = _int(fs, "image_width", path), _int(fs, "image_height", path)
        K = _mat(fs, "camera_matrix", path, (9,)).reshape(3, 3)
        dist = _mat(fs, "distortion_coefficients", path, _DIST_SIZES).ravel()
        rvec = _mat(fs, "rvec", path, (3,)).reshape(3)
        tvec = _mat(fs, "tvec", path, (3,)).reshape(3)
    finally:
        fs.release()
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[2] != (0, 0, 1)) or K[1, 0] != 0:
        raise TrackerInputError(f"camera_matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                                f"got {K.tolist()} ({path})")
    R = cv2.Rodrigues(rvec)[0]
    return Camera(K=K, dist=dist, R_cam_world=R, t_cam_world=tvec, width=width, height=height)


def write_rig(cameras, folder) -> list[Path]:
    """Writes cameras as folder/cam<i>.yml (the folder is created); returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, cam in enumerate(cameras):
        p = folder / camera_file_name(i)
        write_camera(cam, p)
        paths.append(p)
    return paths


def read_rig(folder) -> list[Camera]:
    """Returns the cameras folder/cam0.yml, cam1.yml, ... (numbered from 0 without gaps)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TrackerInputError(f"camera folder not found: {folder}")
    found = {}
    for p in folder.iterdir():
        m = re.fullmatch(r"cam(\d+)\.yml", p.name)
        if m and p.is_file():
            found[int(m.group(1))] = p
    if not found:
        raise TrackerInputError(f"expected camera files cam0.yml, cam1.yml, ... in {folder}, found none")
    missing = sorted(set(range(max(found) + 1)) - set(found))
    if missing:
        raise TrackerInputError(f"expected camera files numbered from 0 without gaps, "
                                f"{camera_file_name(missing[0])} is missing ({folder})")
    return [read_camera(found[i]) for i in range(len(found))]
