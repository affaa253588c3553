"""The acquisition segment: the subject stands with the four limbs apart from the body (what
the paper's model acquisition expects in its first frames), then blends into the motion.

Pose: arms straight, 35° below horizontal (shoulder_abd = -35°), legs apart (hip_abd =
12° each), head level. It is placed where the motion starts (its torso's horizontal
position and heading) with the feet on the floor. The blend takes ``BLEND_S`` seconds:
angles and the horizontal position follow a C2 ramp, the orientation a slerp, and the
torso height keeps the lowest foot point on the floor (the feet glide to where the motion
puts them; the slip check counts the motion proper only).
"""

from __future__ import annotations

import numpy as np

from tracker.body import ANGLES, N_STATE, Q
from tracker.rotations import matrix_to_quat, quat_to_matrix, slerp, yaw_pitch_roll_matrix

from .base import angles_from, foot_offsets, smoothstep

__all__ = ["ACQUISITION_ANGLES_DEG", "BLEND_S", "acquisition_states"]

ACQUISITION_ANGLES_DEG = {"l_shoulder_abd": -35.0, "r_shoulder_abd": -35.0,
                          "l_hip_abd": 12.0, "r_hip_abd": 12.0}
#: duration of the blend from the acquisition pose into the motion, s
BLEND_S = 0.8


def acquisition_states(subject, foot_points, first: np.ndarray, times: np.ndarray,
                       hold_s: float) -> np.ndarray:
    """Returns states (N, 23) at times (N,) in [0, hold_s + BLEND_S): the acquisition pose held
    for hold_s, then blended into the motion's first state ``first`` (23,)."""
    R_first = quat_to_matrix(first[Q])
    yaw = np.arctan2(R_first[1, 0], R_first[0, 0])
    q_acq = matrix_to_quat(yaw_pitch_roll_matrix(yaw, 0.0, 0.0))
    th_acq = angles_from(ACQUISITION_ANGLES_DEG)
    s = smoothstep((np.asarray(times, float) - hold_s) / BLEND_S)          # 0 while held
    th = th_acq[None] + s[:, None] * (first[ANGLES] - th_acq)[None]
    q = slerp(q_acq, first[Q] / np.linalg.norm(first[Q]), s)
    R = np.array([quat_to_matrix(v) for v in q])
    offs = foot_offsets(subject, foot_points, th, R)
    tz_floor = -offs[:, :, 2].min(1)
    # the motion may start in the air or seated: end the blend at its own height
    first_floor = -foot_offsets(subject, foot_points, first[None, ANGLES], R_first[None])[0, :, 2].min()
    tz = tz_floor + s * (first[2] - first_floor)
    out = np.empty((len(times), N_STATE))
    out[:, :2] = first[:2]
    out[:, 2] = tz
    out[:, Q] = q
    out[:, ANGLES] = th
    return out
