"""Rotations: skew matrices, quaternions (w, x, y, z) and rotation matrices, Euler angles, slerp.

The one home of the rotation helpers, shared by the tracker (kinematics, labeling,
acquisition) and the bench (motions, BVH, metrics). A rotation matrix R maps a vector's
coordinates in the rotated frame to the reference frame (R_world_torso @ v_torso = v_world);
quaternions are (w, x, y, z), unit, and returned with w >= 0.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hat", "quadratic_rotation", "QUAT_TENSOR", "quat_to_matrix", "matrix_to_quat", "frame_from_axes",
           "yaw_pitch_roll_matrix", "quat_from_euler", "slerp"]


def hat(w: np.ndarray) -> np.ndarray:
    """Returns the skew matrices (..., 3, 3) of vectors w (..., 3): hat(w) @ v = w × v."""
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def quadratic_rotation(q: np.ndarray) -> np.ndarray:
    """Returns the homogeneous quadratic form R(q) (3, 3); a rotation when |q| = 1."""
    w, x, y, z = q
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])


def _quadratic_tensor() -> np.ndarray:
    """Returns M (3, 3, 4, 4), symmetric in its last two axes, with R(q)_ab = qᵀ M_ab q."""
    E = np.eye(4)
    M = np.empty((3, 3, 4, 4))
    for i in range(4):
        for j in range(4):
            M[:, :, i, j] = 0.5 * (quadratic_rotation(E[i] + E[j]) - quadratic_rotation(E[i])
                                   - quadratic_rotation(E[j]))
    return M


QUAT_TENSOR = _quadratic_tensor()


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Returns the 3x3 rotation matrix of quaternion q = (w, x, y, z), normalised first."""
    q = np.asarray(q, dtype=float)
    qn = q / np.sqrt(q @ q)
    return (QUAT_TENSOR @ qn) @ qn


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


def yaw_pitch_roll_matrix(yaw, pitch, roll) -> np.ndarray:
    """Returns R (..., 3, 3) = Rz(yaw) Ry(pitch) Rx(roll); pitch > 0 leans the torso forward,
    roll > 0 leans it toward its right (rotation about its forward axis)."""
    yaw, pitch, roll = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (yaw, pitch, roll)))
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    R = np.empty(yaw.shape + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def quat_from_euler(yaw, pitch, roll) -> np.ndarray:
    """Returns quaternions (..., 4) of ``yaw_pitch_roll_matrix(yaw, pitch, roll)``."""
    return matrix_to_quat(yaw_pitch_roll_matrix(yaw, pitch, roll))


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Returns unit quaternions (N, 4) along the shorter great arc from q0 (4,) to q1 (4,) at
    fractions s (N,) (0: q0, 1: q1); nearly equal ends are interpolated linearly."""
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0[None] + s[:, None] * (q1 - q0)[None]
    else:
        w = np.arccos(d)
        q = (np.sin((1 - s) * w)[:, None] * q0 + np.sin(s * w)[:, None] * q1) / np.sin(w)
    return q / np.linalg.norm(q, axis=1, keepdims=True)
