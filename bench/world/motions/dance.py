"""A dance routine: arms above the head and across the body, a stepping turn about the
vertical, steps, a leg lifted sideways — keyframes joined by monotone cubics (no
overshoot past a key, so the angles stay in range), the feet kept on the floor by the
contact solver (the stance foot pivots while the free foot is lifted).

The routine lasts ``ROUTINE_S`` and repeats, turning on (each routine turns by
``turn_deg``). ``tempo`` scales time (2 = twice as fast).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tracker.rotations import matrix_to_quat, yaw_pitch_roll_matrix

from ._registry import register
from .base import (ANGLE_INDEX, MotionContext, MotionSample, Track, foot_offsets, solve_root, solver_grid,
                   states_from)

__all__ = ["DanceParams", "dance", "ROUTINE"]

_DOWN = {"l_shoulder_abd": -80, "r_shoulder_abd": -80, "l_elbow_flex": 15, "r_elbow_flex": 15}
_T = {"l_shoulder_abd": 0, "r_shoulder_abd": 0}
_UP = {"l_shoulder_abd": 100, "r_shoulder_abd": 100, "l_elbow_flex": 10, "r_elbow_flex": 10,
       "l_hip_abd": 8, "r_hip_abd": 8}


def _lift(side: str, arms: dict) -> dict:
    return {**arms, f"{side}_hip_flex": 35, f"{side}_knee_flex": 55}


#: (time s, angles deg, turn fraction of the routine's turn, roll deg)
ROUTINE = (
    (0.0, _DOWN, 0.0, 0.0),
    (1.0, _UP, 0.0, 0.0),
    (1.6, _UP, 0.0, 0.0),
    # the left arm across the chest, then the right
    (2.3, {"l_shoulder_abd": 10, "l_shoulder_flex": 115, "l_elbow_flex": 25, "r_shoulder_abd": 0}, 0.0, 0.0),
    (3.0, {"r_shoulder_abd": -10, "r_shoulder_flex": 115, "r_elbow_flex": 25, "l_shoulder_abd": 0}, 0.0, 0.0),
    (3.5, _T, 0.0, 0.0),
    # a stepping turn: lift a foot, turn on the other, put it down
    (3.85, _lift("r", _T), 0.125, 0.0), (4.2, _T, 0.25, 0.0),
    (4.55, _lift("l", _T), 0.375, 0.0), (4.9, _T, 0.5, 0.0),
    (5.25, _lift("r", _T), 0.625, 0.0), (5.6, _T, 0.75, 0.0),
    (5.95, _lift("l", _T), 0.875, 0.0), (6.3, _T, 1.0, 0.0),
    # the right leg lifted sideways, the torso leaning away from it
    (7.0, {"r_hip_abd": 45, "l_shoulder_abd": 90, "r_shoulder_abd": 10, "l_elbow_flex": 10}, 1.0, -10.0),
    (7.6, {"r_hip_abd": 45, "l_shoulder_abd": 90, "r_shoulder_abd": 10, "l_elbow_flex": 10}, 1.0, -10.0),
    (8.2, _DOWN, 1.0, 0.0),
    # marching steps with swinging arms
    (8.6, {**_lift("l", _DOWN), "r_shoulder_flex": 40, "l_shoulder_flex": -30}, 1.0, 0.0),
    (9.0, {**_DOWN, "l_shoulder_flex": 0, "r_shoulder_flex": 0}, 1.0, 0.0),
    (9.4, {**_lift("r", _DOWN), "l_shoulder_flex": 40, "r_shoulder_flex": -30}, 1.0, 0.0),
    (9.8, _DOWN, 1.0, 0.0),
)
ROUTINE_S = 10.0


@dataclass(frozen=True)
class DanceParams:
    """A repeated dance routine."""

    tempo: float = field(default=1.0, metadata={"range": (0.5, 2.0)})
    #: the turn of one routine, deg (positive: to the left)
    turn_deg: float = field(default=180.0, metadata={"range": (-360.0, 360.0)})
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})


def _tracks():
    times = [k[0] for k in ROUTINE] + [ROUTINE_S]
    ang = np.array([[k[1].get(n, 0.0) for n in ANGLE_INDEX] for k in ROUTINE] + [[ROUTINE[0][1].get(n, 0.0) for n in ANGLE_INDEX]])
    turn = [k[2] for k in ROUTINE] + [1.0]
    roll = [k[3] for k in ROUTINE] + [0.0]
    return Track(times, ang), Track(times, turn), Track(times, roll)


_TRACKS = _tracks()


def _curves(p: DanceParams, t: np.ndarray):
    u = t * p.tempo
    k, r = np.floor(u / ROUTINE_S), np.mod(u, ROUTINE_S)
    ang, turn, roll = _TRACKS
    th = np.radians(ang(r))
    yaw = np.radians(p.heading_deg + p.turn_deg * (k + turn(r)))
    R = yaw_pitch_roll_matrix(yaw, 0.0, np.radians(roll(r)))
    return th, R


@register("dance", DanceParams)
def dance(p: DanceParams, ctx: MotionContext) -> MotionSample:
    """Dancing: arms above the head and across the body, a stepping turn, a leg lifted sideways."""
    grid = solver_grid(float(ctx.times[-1]))
    th_g, R_g = _curves(p, grid)
    path = solve_root(foot_offsets(ctx.subject, ctx.foot_points, th_g, R_g), grid, False)
    th, R = _curves(p, ctx.times)
    return MotionSample(states_from(path.at(ctx.times), matrix_to_quat(R), th))
