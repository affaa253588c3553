"""Small geometric helpers shared by the labeling stages: frames, quaternions, part shapes.

Part shape convention: in the zero configuration the arms lie along the torso's y axis and the
legs, torso and head along z (``tracker.body``). ``part_axes`` returns, for each part, the world
direction of its long axis (from its proximal joint to its distal one) given ``part_poses``.
"""

from __future__ import annotations

import numpy as np

from .body import PART_NAMES, BodyModel
from .kinematics import part_poses

__all__ = ["long_axis_local", "part_frames", "normalised_distances"]

#: the long axis of each part in the zero configuration (torso frame), proximal -> distal
_LONG = {"torso": (0, 0, 1), "head": (0, 0, 1),
         "l_upper_arm": (0, 1, 0), "l_lower_arm": (0, 1, 0),
         "r_upper_arm": (0, -1, 0), "r_lower_arm": (0, -1, 0),
         "l_thigh": (0, 0, -1), "r_thigh": (0, 0, -1), "l_calf": (0, 0, -1), "r_calf": (0, 0, -1)}


def long_axis_local(part: str) -> np.ndarray:
    """Returns the (3,) zero-configuration direction of part's long axis (proximal to distal)."""
    return np.array(_LONG[part], dtype=float)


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
        q = loc / (half + margin)
        # the squares added left to right: bit for bit np.sum(q ** 2, axis=1), 3-4x faster
        out[:, k] = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2])
    return out
