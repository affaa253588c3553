"""Small geometric helpers shared by the labeling stages: frames, quaternions, part shapes.

Part shape convention: in the zero configuration the arms lie along the torso's y axis and the
legs, torso and head along z (``tracker.body``). ``part_axes`` returns, for each part, the world
direction of its long axis (from its proximal joint to its distal one) given ``part_poses``.
"""

from __future__ import annotations

import numpy as np

from .body import PART_NAMES, BodyModel
from .kinematics import part_poses

__all__ = ["long_axis_local", "part_frames", "normalised_distances", "near_some_part"]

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
                         parts: tuple[int, ...] | None = None, frames: tuple | None = None) -> np.ndarray:
    """Returns (N, P) Mahalanobis-like distances of points to the model's parts.

    Each part is an ellipsoid at its centroid with half-axes λ + margin in its own frame (the
    long axis λ2, the others λ0, λ1); the distance is sqrt(Σ (u_k / (λ_k + margin))²), 1 on
    the inflated surface. ``parts``: PART_NAMES indices (all when None). ``frames``:
    ``part_frames(body, x)`` when the caller has it already.
    """
    R, c, _ = part_frames(body, x) if frames is None else frames
    parts = list(range(len(PART_NAMES))) if parts is None else list(parts)
    half = _half_axes(body) + margin                                            # (10, 3)
    out = np.empty((len(parts), len(pts)))
    for k, i in enumerate(parts):
        out[k] = _part_distances(pts, R[i], c[i], half[i])
    return out.T


def near_some_part(pts: np.ndarray, body: BodyModel, x: np.ndarray, margin: float, gate: float) -> np.ndarray:
    """Returns (N,) bool: whether a point's normalised distance (``normalised_distances``) to
    some part is at most ``gate``; each part's distances are computed only for the points no
    earlier part took (the same per-point arithmetic: the same answer as the minimum over all)."""
    R, c, _ = part_frames(body, x)
    half = _half_axes(body) + margin
    out = np.zeros(len(pts), bool)
    rest = np.arange(len(pts))
    for i in range(len(PART_NAMES)):
        near = _part_distances(pts[rest], R[i], c[i], half[i]) <= gate
        out[rest[near]] = True
        rest = rest[~near]
        if rest.size == 0:
            break
    return out


def _part_distances(pts: np.ndarray, R: np.ndarray, c: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Returns (N,) the normalised distances of points to one part (frame R (3, 3), centroid c,
    half-axes + margin half (3,))."""
    # coordinates along the part's zero-config torso axes, scaled by its half-axes
    q = (((pts - c) @ R) / half).T
    # the squares added left to right: bit for bit np.sum(q ** 2, axis=1), 3-4x faster
    return np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])


def _half_axes(body: BodyModel) -> np.ndarray:
    """Returns (10, 3): each part's half-axes along its zero-config torso axes (the long axis
    λ2; across it λ0, the torso's λ0 and λ1)."""
    lam = body.lam_array
    out = np.empty((len(PART_NAMES), 3))
    for i, name in enumerate(PART_NAMES):
        ax = int(np.argmax(np.abs(long_axis_local(name))))
        out[i] = lam[i][0]
        out[i, ax] = lam[i][2]
        if name == "torso":
            out[i, :2] = lam[i][0], lam[i][1]
    return out
