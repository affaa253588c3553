"""Countermovement jumps in place: stand, crouch, push off, ballistic flight, land, recover.

Each jump lasts ``period_s``. The crouch bends knees and hips with the torso leaning
forward so the shanks stay near vertical (the humanoid's foot is rigid on the calf). The
push-off extends the legs with a cosine profile (fastest at the end); the contact solver
(``base.solve_root``) releases the body when gravity alone would carry it above the feet,
so the flight is exactly ballistic (g = ``base.G``) from the take-off state and lands where
the falling torso meets the extended legs. The push-off duration is solved so that the
torso rises ``jump_height_m`` in flight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bench.errors import InputError

from tracker.rotations import matrix_to_quat, yaw_pitch_roll_matrix

from ._registry import register
from .base import (G, ANGLE_INDEX, MotionContext, MotionSample, Track, foot_offsets, solve_root, solver_grid,
                   states_from)

__all__ = ["JumpParams", "jump"]

_STAND_S, _CROUCH_S, _LAND_S, _RECOVER_S = 0.35, 0.5, 0.3, 0.5


@dataclass(frozen=True)
class JumpParams:
    """Countermovement jumps in place."""

    #: rise of the torso during the flight, m
    jump_height_m: float = field(default=0.25, metadata={"range": (0.05, 0.6)})
    #: knee flexion at the bottom of the countermovement, deg
    crouch_knee_deg: float = field(default=70.0, metadata={"range": (30.0, 110.0)})
    #: one jump every period_s
    period_s: float = field(default=2.6, metadata={"range": (2.0, 8.0)})
    #: swing the arms back in the crouch and up in the push-off
    arm_swing: bool = True
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})


def _curves(p: JumpParams, push_s: float, u: np.ndarray):
    """Returns θ (M, 16) and torso pitch (M,) at times u (M,) within one jump."""
    kc = p.crouch_knee_deg
    lean = 0.45 * kc                               # torso lean at the bottom, deg
    hc = kc - 8.0 + lean                           # hip flexion: shank ~8° from vertical
    t1 = _STAND_S
    t2 = t1 + _CROUCH_S
    t3 = t2 + push_s
    tf = 2.0 * np.sqrt(2.0 * G * p.jump_height_m) / G   # predicted flight time
    t4 = t3 + tf
    t5 = t4 + _LAND_S
    t6 = t5 + _RECOVER_S
    s = np.clip((u - t2) / push_s, 0.0, 1.0)
    ext = np.where(u < t2, 1.0, np.cos(0.5 * np.pi * s))          # 1 crouched -> 0 straight
    down = Track([t1, t2], [0.0, 1.0])(u)
    crouch = np.where(u < t2, down, ext)
    # flight tuck, landing absorption, recovery (fractions of the crouch)
    tuck = Track([t3, t3 + 0.45 * tf, t3 + 0.85 * tf], [0.0, 0.3, 0.0])(u) * ((u > t3) & (u < t4))
    absorb = Track([t4, t4 + 0.4 * _LAND_S, t6], [0.0, 0.55, 0.0])(u) * (u >= t4)
    bend = crouch + tuck + absorb
    th = np.zeros((len(u), 16))
    for side in "lr":
        th[:, ANGLE_INDEX[f"{side}_knee_flex"]] = np.radians(kc * bend)
        th[:, ANGLE_INDEX[f"{side}_hip_flex"]] = np.radians(hc * bend)
        th[:, ANGLE_INDEX[f"{side}_hip_abd"]] = np.radians(4.0)
        if p.arm_swing:
            back = -45.0 * down * (u < t2)
            up = Track([t2, t3, t4, t6], [-45.0, 120.0, 60.0, 0.0])(u) * (u >= t2)
            flex = back + up
        else:
            flex = np.zeros_like(u)
        th[:, ANGLE_INDEX[f"{side}_shoulder_flex"]] = np.radians(flex)
        th[:, ANGLE_INDEX[f"{side}_shoulder_abd"]] = np.radians(-84.0)
        th[:, ANGLE_INDEX[f"{side}_elbow_flex"]] = np.radians(15.0 + 15.0 * bend)
    pitch = np.radians(lean * bend)
    return th, pitch


def _path(p: JumpParams, ctx: MotionContext, push_s: float, t: np.ndarray):
    u = np.mod(t, p.period_s)
    th, pitch = _curves(p, push_s, u)
    R = yaw_pitch_roll_matrix(np.full_like(t, np.radians(p.heading_deg)), pitch, 0.0)
    return th, R, solve_root(foot_offsets(ctx.subject, ctx.foot_points, th, R), t, True)


def _rise(p: JumpParams, ctx: MotionContext, push_s: float) -> float:
    """Returns the torso's rise (m) during the first flight of one jump with this push-off."""
    t = solver_grid(p.period_s)
    _, _, path = _path(p, ctx, push_s, t)
    if not path.flights:
        return 0.0
    t0, _, z0, vz, _, _ = path.flights[0]
    return vz * vz / (2 * G)


def _solve_push(p: JumpParams, ctx: MotionContext) -> float:
    """Returns the push-off duration (s) whose flight rises jump_height_m (bisection)."""
    lo, hi = 0.08, 0.6                             # fast push: high jump; slow: low
    if _rise(p, ctx, lo) < p.jump_height_m:
        raise InputError(f"motion.jump_height_m = {p.jump_height_m} is out of reach with crouch_knee_deg = "
                         f"{p.crouch_knee_deg}; lower the height or deepen the crouch")
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        if _rise(p, ctx, mid) > p.jump_height_m:
            lo = mid
        else:
            hi = mid
        if hi - lo < 0.004:
            break
    return 0.5 * (lo + hi)


@register("jump", JumpParams)
def jump(p: JumpParams, ctx: MotionContext) -> MotionSample:
    """Countermovement jumps in place with a ballistic flight (g = 9.81 m/s²)."""
    push = _solve_push(p, ctx)
    t_end = float(ctx.times[-1])
    grid = solver_grid(t_end)
    _, _, path = _path(p, ctx, push, grid)
    u = np.mod(ctx.times, p.period_s)
    th, pitch = _curves(p, push, u)
    R = yaw_pitch_roll_matrix(np.full_like(u, np.radians(p.heading_deg)), pitch, 0.0)
    states = states_from(path.at(ctx.times), matrix_to_quat(R), th)
    # the landing's knee absorption can lift the body by a fraction of a millimetre: not a jump
    rises = [float(vz * vz / (2 * G)) for (_, _, _, vz, _, _) in path.flights if vz * vz / (2 * G) > 0.01]
    return MotionSample(states, info={"push_off_s": push, "flights": len(rises),
                                      "flight_rise_m": rises, "g": G})
