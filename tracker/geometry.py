"""Small geometric helpers shared by the labeling stages: frames, quaternions, part shapes.

Part shape convention: in the zero configuration the arms lie along the torso's y axis and the
legs, torso and head along z (``tracker.body``). ``part_axes`` returns, for each part, the world
direction of its long axis (from its proximal joint to its distal one) given ``part_poses``.
"""

from __future__ import annotations

import numpy as np

from .body import PART_NAMES, BodyModel
from .kinematics import part_poses

__all__ = ["matrix_to_quat", "frame_from_axes", "long_axis_local", "part_frames",
           "normalised_distances"]

#: the long axis of each part in the zero configuration (torso frame), proximal -> distal
_LONG = {"torso": (0, 0, 1), "head": (0, 0, 1),
         "l_upper_arm": (0, 1, 0), "l_lower_arm": (0, 1, 0),
         "r_upper_arm": (0, -1, 0), "r_lower_arm": (0, -1, 0),
         "l_thigh": (0, 0, -1), "r_thigh": (0, 0, -1), "l_calf": (0, 0, -1), "r_calf": (0, 0, -1)}


def long_axis_local(part: str) -> np.ndarray:
    """Returns the (3,) zero-configuration direction of part's long axis (proximal to distal)."""
    return np.array(_LONG[part], dtype=float)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Returns unit quaternions (..., 4) (w, x, y, z), w >= 0, of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    # Shepperd's method: pick the largest of 4 candidates for numerical stability.
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], 1)
    k = np.argmax(cand, 1)
    for i in range(m.shape[0]):
        r = m[i]
        if k[i] == 0:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            q[i] = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
        elif k[i] == 1:
            s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q[i] = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
        elif k[i] == 2:
            s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
            q[i] = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
        else:
            s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
            q[i] = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    return q.reshape(R.shape[:-2] + (4,))


def frame_from_axes(up: np.ndarray, left_hint: np.ndarray) -> np.ndarray:
    """Returns R_world_torso (columns forward x, left y, up z) from up and a rough left vector."""
    z = up / np.linalg.norm(up)
    y = left_hint - (left_hint @ z) * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


def part_frames(body: BodyModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (R (10, 3, 3), c (10, 3), long (10, 3)): part poses and long-axis directions."""
    R, c = part_poses(body, x)
    long = np.array([R[i] @ long_axis_local(p) for i, p in enumerate(PART_NAMES)])
    return R, c, long


def normalised_distances(pts: np.ndarray, body: BodyModel, x: np.ndarray, margin: float,
                         parts: tuple[int, ...] | None = None) -> np.ndarray:
    """Returns (N, P) Mahalanobis-like distances of points to the model's parts.

    Each part is an ellipsoid at its centroid with half-axes λ + margin in its own frame (the
    long axis λ2, the others λ0, λ1); the distance is sqrt(Σ (u_k / (λ_k + margin))²), 1 on
    the inflated surface. ``parts``: PART_NAMES indices (all when None).
    """
    R, c, _ = part_frames(body, x)
    lam = body.lam_array
    parts = tuple(range(len(PART_NAMES))) if parts is None else parts
    out = np.empty((len(pts), len(parts)))
    for k, i in enumerate(parts):
        name = PART_NAMES[i]
        loc = (pts - c[i]) @ R[i]                 # coordinates along the zero-config torso axes
        half = np.empty(3)
        ax = int(np.argmax(np.abs(long_axis_local(name))))
        others = [a for a in range(3) if a != ax]
        half[ax] = lam[i][2]
        if name == "torso":
            half[0], half[1] = lam[i][0], lam[i][1]
        else:
            half[others] = lam[i][0]
        out[:, k] = np.sqrt(np.sum((loc / (half + margin)) ** 2, axis=1))
    return out
