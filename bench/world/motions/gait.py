"""Walking and running: hip, knee, shoulder and elbow curves shaped like clinical gait data,
the torso carried by the stance foot (``base.solve_root``).

Curves, degrees against the percentage of the gait cycle (0 = right heel strike):

* walk: shaped after Winter's normal-cadence adult data (Biomechanics and Motor Control
  of Human Movement; Perry's "Gait Analysis" gives the same shape): hip +30° at heel
  strike, -9° at 50-55 %, knee 15-20° at loading, near 10° in late stance, a swing peak
  near 70°. The humanoid's foot is rigid on the calf (the model has no ankle), so the
  curves differ from the clinical ones where a real ankle would act: a little more hip
  and knee flexion in swing (38°, 70°) gives the toe-down foot 2-5 cm of clearance, as a
  person with a braced ankle does, and the foot, carried by the other foot's toe lever,
  lands ~12 % into the tabulated cycle, where the loading knee flexion then starts.
* run: after Novacheck (Gait & Posture 7, 1998) at ~3 m/s: toe-off at ~39 %, stance knee
  peak ~40°, swing knee peak ~100°, hip -8° to +47°.

The left leg is the right leg half a cycle later. Arms swing opposite to the legs (the
left arm follows the right hip).

Speed. The feet carry the torso, so the step length is an outcome of the curves and the
subject's legs, and speed = step length x cadence. With the curves as tabulated (hip
scale 1: hip -10° at terminal stance to +30° at heel strike, +38° in late swing; knee
peak 70°) a 1.75 m subject steps 0.81 m, 1.46 m/s at 108 steps/min: a natural adult
walk (Perry: ~1.37 m/s at 113 steps/min, 0.70 m steps; the rigid foot's toe lever adds
the difference). ``speed_mps = 0`` (walk's default) walks at that natural speed, so the
hip and knee ranges are the clinical ones at every stature. A given speed instead scales
the hip curve's excursion around its mean by the factor whose steady gait has that
speed at that cadence, as people shorten their steps by narrowing the hip's range:
1 m/s at 108 steps/min asks for 0.56 m steps, which a 1.75 m person (or this model)
takes with the hip at about 0..+30°, and no curve shape with -10..+30° gives it: the
hip's excursion sets the distance between the feet at double support (a 40° split
puts the heels ~0.45 m apart plus the foot's roll), whatever the torso height or pitch
(a pitch moves both hips' flexion the same way, so it cannot widen one leg's range at
the other's expense). A gait starts from standing: the curves ramp
in over the first cycle (two for running). A circle path turns the torso at speed / radius
(the torso's path is then a circle of the asked radius to within 3 %); it does not lean
into the turn (see ``_torso_rotation``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from bench.errors import InputError

from tracker.rotations import matrix_to_quat, yaw_pitch_roll_matrix

from ._registry import register
from .base import (ANGLE_INDEX, MotionContext, MotionSample, foot_offsets, smoothstep, solve_root, solver_grid,
                   states_from)

__all__ = ["WalkParams", "RunParams", "gait_curves", "walk", "run"]

# (percent of gait cycle, degrees)
_WALK_HIP = [(0, 30), (10, 27), (20, 18), (30, 8), (40, -2), (50, -9), (55, -9), (60, -2),
             (65, 10), (70, 22), (75, 31), (80, 36), (85, 38), (90, 36), (95, 33), (100, 30)]
_WALK_KNEE = [(0, 3), (5, 3), (10, 5), (15, 9), (20, 14), (25, 17), (30, 15), (35, 11), (40, 10),
              (45, 13), (50, 20), (55, 32), (60, 46), (65, 60), (70, 68), (75, 70), (80, 66),
              (85, 52), (90, 30), (95, 12), (100, 3)]
_RUN_HIP = [(0, 32), (10, 25), (20, 12), (30, 0), (39, -8), (45, -3), (55, 16), (65, 36),
            (75, 46), (85, 47), (92, 41), (100, 32)]
_RUN_KNEE = [(0, 18), (10, 35), (17, 40), (25, 35), (32, 25), (39, 20), (45, 38), (55, 72),
             (65, 96), (72, 100), (80, 84), (88, 52), (95, 26), (100, 18)]


def _periodic(table) -> CubicSpline:
    x, y = np.array(table, float).T
    return CubicSpline(x / 100.0, y, bc_type="periodic")


_CURVES = {"walk": (_periodic(_WALK_HIP), _periodic(_WALK_KNEE)),
           "run": (_periodic(_RUN_HIP), _periodic(_RUN_KNEE))}
# the hip curve's mean (deg) around which its excursion is scaled
_HIP_MEAN = {k: float(np.mean(h(np.linspace(0, 1, 400, endpoint=False)))) for k, (h, _) in _CURVES.items()}


@dataclass(frozen=True)
class WalkParams:
    """Walking along a line or a circle."""

    #: m/s; 0 = the natural speed of the clinical curves at this cadence (hip scale 1)
    speed_mps: float = field(default=0.0, metadata={"range": (0.0, 2.2)})
    cadence_spm: float = field(default=108.0, metadata={"range": (60.0, 140.0)})
    path: str = field(default="circle", metadata={"choices": ("circle", "line")})
    #: circle radius (m); 0.9 keeps the acquisition pose's arms (reaching ~0.7 m out from
    #: the torso at the circle's start) and the whole circle inside the default 3 m volume
    radius_m: float = field(default=0.9, metadata={"range": (0.5, 50.0)})
    turn: str = field(default="left", metadata={"choices": ("left", "right")})
    #: line direction (deg, 0 = +x, 90 = +y); the start heading of a circle
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})
    #: scale of the arm swing (1 = typical)
    arm_swing: float = field(default=1.0, metadata={"range": (0.0, 2.0)})
    #: forward lean of the torso (deg)
    lean_deg: float = field(default=3.0, metadata={"range": (-10.0, 25.0)})


@dataclass(frozen=True)
class RunParams:
    """Running along a line or a circle (flight phases between the stances)."""

    #: m/s; 0 = the natural speed of the clinical curves at this cadence (hip scale 1)
    speed_mps: float = field(default=2.2, metadata={"range": (0.0, 5.0)})
    cadence_spm: float = field(default=165.0, metadata={"range": (130.0, 210.0)})
    path: str = field(default="circle", metadata={"choices": ("circle", "line")})
    radius_m: float = field(default=0.8, metadata={"range": (0.6, 50.0)})
    turn: str = field(default="left", metadata={"choices": ("left", "right")})
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})
    arm_swing: float = field(default=1.0, metadata={"range": (0.0, 2.0)})
    lean_deg: float = field(default=8.0, metadata={"range": (-10.0, 25.0)})


def gait_curves(kind: str, phase: np.ndarray, scale: float, envelope: np.ndarray,
                arm_swing: float) -> np.ndarray:
    """Returns θ (M, 16) radians of a gait at phases (M,) (cycles, 0 = right heel strike),
    hip excursion ``scale``, ramp-in ``envelope`` (M,) in [0, 1]."""
    hip_c, knee_c = _CURVES[kind]
    mean = _HIP_MEAN[kind]
    th = np.zeros((len(phase), 16))
    e = envelope
    deg = {}
    for side, off in (("r", 0.0), ("l", 0.5)):
        ph = np.mod(phase + off, 1.0)
        hip = mean + scale * (hip_c(ph) - mean)
        knee = knee_c(ph) * (0.75 + 0.25 * min(scale, 1.6))
        deg[f"{side}_hip_flex"] = e * hip
        deg[f"{side}_knee_flex"] = e * np.maximum(knee, 0.0)
        deg[f"{side}_hip_abd"] = np.full_like(ph, 1.0)
    run = kind == "run"
    for side, other in (("l", "r"), ("r", "l")):
        # the arm follows the opposite leg's hip, a little later (~4 % of the cycle)
        ph = np.mod(phase + (0.5 if other == "l" else 0.0) - 0.04, 1.0)
        swing = (hip_c(ph) - mean) * scale * (0.6 if not run else 0.9) * arm_swing
        flex = e * (swing + (4.0 if not run else 10.0))
        deg[f"{side}_shoulder_flex"] = flex
        deg[f"{side}_shoulder_abd"] = -90.0 + (6.0 if not run else 12.0) * (0.5 + 0.5 * e)
        base = 12.0 if not run else 80.0
        deg[f"{side}_elbow_flex"] = base * (0.4 + 0.6 * e) + e * np.clip(0.5 * swing, 0.0, None)
    deg["neck_flex"] = np.full_like(phase, 4.0)
    for k, v in deg.items():
        th[:, ANGLE_INDEX[k]] = np.radians(v)
    return th


def _torso_rotation(p, yaw: np.ndarray, envelope: np.ndarray) -> np.ndarray:
    """Returns R_world_torso (M, 3, 3): heading and forward lean. No lean into a circle's
    turn: the torso and pelvis are one rigid part, so rolling it by φ lowers the inner hip
    by 2 w sin φ (6 cm at the run's defaults, w the half hip width); the inner foot then
    carried every stance, the outer one touched only after long falls, and a 1.4 m circle
    came out as a 0.4-0.9 m spiral."""
    pitch = np.radians(p.lean_deg) * (0.3 + 0.7 * envelope)
    return yaw_pitch_roll_matrix(yaw, pitch, np.zeros_like(yaw))


def _steady_speed(kind: str, p, ctx: MotionContext, scale: float) -> float:
    """Returns the horizontal speed (m/s) of the steady gait with hip scale ``scale`` on a
    straight line, carried by the feet: over the second of two cycles."""
    f = p.cadence_spm / 120.0                     # cycles per second
    t = solver_grid(2.0 / f)
    th = gait_curves(kind, f * t, scale, np.ones_like(t), p.arm_swing)
    R = yaw_pitch_roll_matrix(np.zeros_like(t), np.radians(p.lean_deg), np.zeros_like(t))
    path = solve_root(foot_offsets(ctx.subject, ctx.foot_points, th, R), t, kind == "run")
    n = len(t) // 2
    x = path.trans[:, 0]
    return float((x[-1] - x[n]) / (t[-1] - t[n]))


def _solve_scale(kind: str, p, ctx: MotionContext) -> float:
    """Returns the hip scale whose steady gait has speed ``p.speed_mps`` (secant method)."""
    s0, s1 = 0.6, 1.0
    v0, v1 = _steady_speed(kind, p, ctx, s0), _steady_speed(kind, p, ctx, s1)
    for _ in range(4):
        if abs(v1 - p.speed_mps) < 0.01 * p.speed_mps or v1 == v0:
            break
        s2 = s1 + (p.speed_mps - v1) * (s1 - s0) / (v1 - v0)
        s2 = float(np.clip(s2, 0.2, 1.8))
        s0, v0, s1, v1 = s1, v1, s2, _steady_speed(kind, p, ctx, s2)
    if abs(v1 - p.speed_mps) > 0.1 * p.speed_mps:
        raise InputError(f"motion.speed_mps = {p.speed_mps} cannot be reached at cadence_spm = "
                         f"{p.cadence_spm} by this subject's {kind} (closest {v1:.2f} m/s); "
                         f"change the speed or the cadence")
    return s1


def _gait(kind: str, p, ctx: MotionContext) -> MotionSample:
    f = p.cadence_spm / 120.0
    if p.speed_mps > 0:
        speed, scale = p.speed_mps, _solve_scale(kind, p, ctx)
    else:
        speed, scale = _steady_speed(kind, p, ctx, 1.0), 1.0
    ramp = (1.0 if kind == "walk" else 2.0) / f   # cycles from standing to the full gait

    def curves(t):
        e = smoothstep(t / ramp)
        th = gait_curves(kind, f * t, scale, e, p.arm_swing)
        # heading: integral of the yaw rate, which ramps with the speed
        dist = speed * _ramp_integral(t, ramp)
        yaw = np.radians(p.heading_deg) + (0.0 if p.path == "line" else
                                           (1.0 if p.turn == "left" else -1.0) * dist / p.radius_m)
        return th, _torso_rotation(p, yaw, e)

    grid = solver_grid(float(ctx.times[-1]))
    th_g, R_g = curves(grid)
    path = solve_root(foot_offsets(ctx.subject, ctx.foot_points, th_g, R_g), grid, kind == "run")
    th, R = curves(ctx.times)
    states = states_from(path.at(ctx.times), matrix_to_quat(R), th)
    return MotionSample(states, info={"hip_scale": scale, "cadence_spm": p.cadence_spm,
                                      "target_speed_mps": speed,
                                      "flight_s": float(path.flight.sum() / (len(grid) - 1) * grid[-1])})


def _ramp_integral(t: np.ndarray, T: float) -> np.ndarray:
    """Returns ∫_0^t smoothstep(u / T) du (closed form of the C2 ramp)."""
    t = np.asarray(t, float)
    s = np.clip(t / T, 0.0, 1.0)
    inside = T * (s ** 6 - 3 * s ** 5 + 2.5 * s ** 4)     # ∫ 6s⁵-15s⁴+10s³ ds · T
    return np.where(t <= T, inside, T * 0.5 + (t - T))


@register("walk", WalkParams)
def walk(p: WalkParams, ctx: MotionContext) -> MotionSample:
    """Walking: clinical gait curves, the torso carried by the stance foot, line or circle."""
    return _gait("walk", p, ctx)


@register("run", RunParams)
def run(p: RunParams, ctx: MotionContext) -> MotionSample:
    """Running: as walking with flight phases, more knee flexion, a higher cadence."""
    return _gait("run", p, ctx)
