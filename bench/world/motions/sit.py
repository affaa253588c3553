"""Sitting down on a seat and standing up again, repeated.

The seated pose has the torso upright, the shanks vertical (feet flat under the knees)
and the thighs resting on the seat: hip = knee flexion = 90° + asin((knee height - hip
height) / thigh length), the hip joint one thigh radius above the seat top. The seat's
default height is the subject's knee height less a thigh radius (hips and knees at 90°).
Going down and up, the torso leans forward (up to ``lean_deg``) as people do to bring
their weight over the feet. The seat is a box of the scene placed under the seated
hips; ``seat_visible`` says whether later stages render it (an occluder).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bench.errors import InputError
from bench.world.humanoid import Seat
from tracker.rotations import matrix_to_quat, yaw_pitch_roll_matrix

from ._registry import register
from .base import (ANGLE_INDEX, MotionContext, MotionSample, Track, foot_offsets, solve_root, solver_grid,
                   states_from)

__all__ = ["SitParams", "sit", "seated_angles_deg"]


@dataclass(frozen=True)
class SitParams:
    """Sit down on a seat, stay, stand up (repeated)."""

    #: height of the seat top, m; 0 = the subject's knee height less a thigh radius
    seat_height_m: float = field(default=0.0, metadata={"range": (0.0, 1.0)})
    #: whether the seat is rendered (an occluder) by later stages
    seat_visible: bool = True
    stand_s: float = field(default=1.0, metadata={"range": (0.2, 10.0)})
    down_s: float = field(default=1.6, metadata={"range": (0.6, 5.0)})
    sit_s: float = field(default=2.5, metadata={"range": (0.2, 20.0)})
    up_s: float = field(default=1.6, metadata={"range": (0.6, 5.0)})
    #: largest forward lean of the torso while sitting down and standing up, deg
    lean_deg: float = field(default=35.0, metadata={"range": (0.0, 60.0)})


def seated_angles_deg(subject, seat_height_m: float) -> float:
    """Returns the hip (= knee) flexion in degrees that seats the subject on a seat of this height."""
    b = subject.body
    r_thigh = b.half("l_thigh")[0]
    knee_z = subject.ankle_height_m + b.length("l_calf")
    hip_z = seat_height_m + r_thigh
    s = (knee_z - hip_z) / b.length("l_thigh")
    if not -0.05 <= s <= 0.7:
        raise InputError(f"motion.seat_height_m = {seat_height_m:.3f} does not seat this subject "
                         f"(knee height {knee_z:.3f} m): use a seat between {knee_z - r_thigh - 0.7 * b.length('l_thigh'):.2f} "
                         f"and {knee_z - r_thigh + 0.05 * b.length('l_thigh'):.2f} m, or 0 for the default")
    return float(90.0 + np.degrees(np.arcsin(s)))


def _curves(p: SitParams, seated_deg: float, t: np.ndarray):
    T = p.stand_s + p.down_s + p.sit_s + p.up_s
    u = np.mod(t, T)
    a, b = p.stand_s, p.stand_s + p.down_s
    c, d = b + p.sit_s, b + p.sit_s + p.up_s
    level = Track([a, b], [0.0, 1.0])(u) * (u < c) + Track([c, d], [1.0, 0.0])(u) * (u >= c)
    # the lean rises early going down and early going up, and is back to 0 when seated
    lean = (Track([a, a + 0.5 * p.down_s, b], [0.0, 1.0, 0.0])(u) * (u < c)
            + Track([c, c + 0.4 * p.up_s, d], [0.0, 1.0, 0.0])(u) * (u >= c))
    pitch = np.radians(p.lean_deg) * lean
    th = np.zeros((len(t), 16))
    for side in "lr":
        # the hip flexes more than the knee by the lean, so the shank stays near vertical
        th[:, ANGLE_INDEX[f"{side}_hip_flex"]] = np.radians(seated_deg * level) + pitch
        th[:, ANGLE_INDEX[f"{side}_knee_flex"]] = np.radians(seated_deg * level)
        th[:, ANGLE_INDEX[f"{side}_hip_abd"]] = np.radians(5.0)
        th[:, ANGLE_INDEX[f"{side}_shoulder_abd"]] = np.radians(-82.0)
        th[:, ANGLE_INDEX[f"{side}_shoulder_flex"]] = np.radians(10.0 + 35.0 * level + 20.0 * lean)
        th[:, ANGLE_INDEX[f"{side}_elbow_flex"]] = np.radians(10.0 + 40.0 * level)
    th[:, ANGLE_INDEX["neck_flex"]] = np.radians(-10.0 * lean)
    R = yaw_pitch_roll_matrix(np.zeros_like(t), pitch, 0.0)
    return th, R


@register("sit", SitParams)
def sit(p: SitParams, ctx: MotionContext) -> MotionSample:
    """Stand, sit down on a seat (hips and knees near 90°), stay, stand up."""
    subj = ctx.subject
    h = p.seat_height_m or (subj.ankle_height_m + subj.body.length("l_calf") - subj.body.half("l_thigh")[0])
    seated = seated_angles_deg(subj, h)
    # The seat goes where the first seated pose puts the hips, so the solver always runs at
    # least up to it, however short the sequence (the solver is causal: a longer grid does
    # not change the earlier path).
    t_seated = p.stand_s + p.down_s + 0.5 * p.sit_s
    grid = solver_grid(max(float(ctx.times[-1]), t_seated))
    th_g, R_g = _curves(p, seated, grid)
    path = solve_root(foot_offsets(subj, ctx.foot_points, th_g, R_g), grid, False)
    # seated, the torso is upright, so the hip joints are straight below its centroid
    hip_x, hip_y = path.at(np.array([t_seated]))[0, :2]
    # the motion's own frame: seated hips at x = 0.1, the seat placed from there (bench.world.sequence
    # then centres the whole scene, seat included, in the capture volume)
    path = path.shifted((-hip_x + 0.1, -hip_y))
    # the seat reaches 15 cm behind the hip joints and stops 8 cm short of the shanks (the
    # shank leans while sitting down and standing up), whatever the thigh's length
    back = 0.1 - 0.15
    front = 0.1 + subj.body.length("l_thigh") - subj.body.half("l_calf")[0] - 0.08
    half_x = 0.5 * (front - back)
    seat = Seat(height_m=float(h), x=0.5 * (front + back), y=0.0, half_x=half_x, half_y=0.25)
    th, R = _curves(p, seated, ctx.times)
    trans = path.at(ctx.times)
    return MotionSample(states_from(trans, matrix_to_quat(R), th), seat=seat, seat_visible=p.seat_visible,
                        info={"seat_height_m": float(h), "seated_hip_knee_deg": seated})
