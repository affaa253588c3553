"""What every motion kind shares: the context it gets, the sample it returns, pose helpers,
smooth keyframe tracks and the solver of the torso trajectory from the feet on the floor.

Symbols
-------
x : (23,) state [t (3, m, world), q (w, x, y, z), θ (16, rad)] as ``tracker.body.STATE_NAMES``
θ : (M, 16) angles over time, ``ANGLE_NAMES`` order, radians
R_world_torso : (M, 3, 3) torso orientation over time
foot points : (P, 3) material points of the feet (the corners of the humanoid's foot boxes)
    in zero-configuration torso coordinates, each carried by its calf

Contact model (``solve_root``)
------------------------------
The legs are driven by angle curves; the torso position follows from the feet, not the
other way round. On the ground, the torso height puts the lowest foot point on the floor
(z = 0) and the torso's horizontal position keeps that material point where it touched
down: a rigid foot rolls from heel edge to toe edge without slipping, and the stance foot
changes when the other foot's point becomes the lowest. The body leaves the floor when
ballistic motion (gravity ``G``) from the last state would lift every foot point more than
``TOUCH_M`` above it, and lands at the first step where the ballistic torso brings a foot
point within ``TOUCH_M`` of it. ``TOUCH_M`` is at least the physical checks' contact
tolerance, so a foot the checks see touching the floor is a foot the solver holds: with a
looser rule a running foot could graze the floor (take off, hover within a tenth of a
millimetre while the body moves on, land) and slide centimetres. The solver steps on a
fixed grid of ``SOLVER_HZ`` independent of the scenario's fps, so one motion sampled at
any rate is the same motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
from scipy.interpolate import PchipInterpolator

from bench.world.checks import box_corners
from bench.world.humanoid import build_humanoid
from bench.world.subject import Subject
from tracker.body import ANGLE_NAMES, ANGLES, AXIS_INDEX, N_ANGLES, N_STATE, Q, T, angle_limits, zero_state
from tracker.kinematics import joint_transforms

__all__ = ["G", "SOLVER_HZ", "TOUCH_M", "MotionContext", "MotionSample", "angles_from", "Track", "smoothstep", "RootPath",
           "solve_root", "solver_grid", "foot_points", "foot_offsets", "states_from", "ANGLE_INDEX"]

#: gravity, m/s²
G = 9.81
#: rate of the contact solver's fixed time grid, Hz
SOLVER_HZ = 240.0
#: a foot point this close to the floor touches it (>= bench.world.checks.CONTACT_TOL_M)
TOUCH_M = 0.0001

ANGLE_INDEX = AXIS_INDEX          # angle name -> its index among the 16 angles (tracker.body)
_KNEE_SLOT = {"l": ANGLE_INDEX["l_knee_flex"], "r": ANGLE_INDEX["r_knee_flex"]}
_LO, _HI = angle_limits()


@dataclass(frozen=True)
class MotionContext:
    """What a motion kind is given.

    times : (N,) motion-local sample times, s (0 = the first instant of the motion proper)
    foot_points : side ("l"/"r") -> (P, 3) foot material points in zero-configuration torso
        coordinates, carried by that side's calf
    base_dir : folder that relative paths in the params are resolved against (the scenario's)
    """

    subject: Subject
    times: np.ndarray
    fps: float
    rng: np.random.Generator
    foot_points: Mapping[str, np.ndarray]
    base_dir: Path = Path(".")


@dataclass(frozen=True)
class MotionSample:
    """What a motion kind returns: the states at ``ctx.times`` and what the scene needs.

    subject : set when the motion brings its own subject (a BVH clip's skeleton)
    seat : a ``bench.world.humanoid.Seat`` when the motion has one
    info : kind-specific figures for checks.json (JSON-able)
    """

    states: np.ndarray
    seat: object = None
    seat_visible: bool = False
    subject: Subject | None = None
    info: dict = field(default_factory=dict)


def angles_from(values: Mapping[str, float | np.ndarray], n: int | None = None) -> np.ndarray:
    """Returns θ (16,) or (n, 16) in radians from a mapping name -> degrees (others 0)."""
    unknown = set(values) - set(ANGLE_NAMES)
    if unknown:
        raise KeyError(f"unknown angle names {sorted(unknown)}")
    out = np.zeros((N_ANGLES,) if n is None else (n, N_ANGLES))
    for k, v in values.items():
        out[..., ANGLE_INDEX[k]] = np.radians(v)
    return out


def smoothstep(s) -> np.ndarray:
    """Returns the C2 ramp 0 -> 1 of s clipped to [0, 1] (6s⁵ - 15s⁴ + 10s³)."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


class Track:
    """A smooth, overshoot-free curve through keyframes (monotone cubic, PCHIP), constant
    before the first key and after the last."""

    def __init__(self, times, values):
        t = np.asarray(times, dtype=float)
        v = np.asarray(values, dtype=float)
        if len(t) == 1:
            t, v = np.array([t[0], t[0] + 1.0]), np.array([v[0], v[0]])
        self._t0, self._t1 = t[0], t[-1]
        self._f = PchipInterpolator(t, v, axis=0)

    def __call__(self, t) -> np.ndarray:
        return self._f(np.clip(np.asarray(t, dtype=float), self._t0, self._t1))


def foot_points(subject: Subject) -> dict[str, np.ndarray]:
    """Returns side -> (8, 3) corners of the humanoid's foot box in zero-configuration torso
    coordinates (the material points the contact solver keeps on the floor)."""
    h = build_humanoid(subject)
    h.set_state(zero_state())
    xpos, xmat = h.geom_poses()
    names = [g.name for g in h.geoms]
    out = {}
    for side in "lr":
        g = names.index(f"{side}_foot_extra")
        out[side] = box_corners(h.geoms[g].size, xpos[g:g + 1], xmat[g:g + 1])[0]
    return out


def foot_offsets(subject: Subject, foot_points: Mapping[str, np.ndarray], theta: np.ndarray,
                 R_world_torso: np.ndarray) -> np.ndarray:
    """Returns (M, P_l + P_r, 3): the foot points relative to the torso centroid, world axes,
    for angles θ (M, 16) and torso orientations (M, 3, 3)."""
    body = subject.body
    pl, pr = foot_points["l"], foot_points["r"]
    out = np.empty((len(theta), len(pl) + len(pr), 3))
    for i in range(len(theta)):
        R, t = joint_transforms(body, theta[i])
        kl, kr = _KNEE_SLOT["l"], _KNEE_SLOT["r"]
        p = np.concatenate([pl @ R[kl].T + t[kl], pr @ R[kr].T + t[kr]])
        out[i] = p @ R_world_torso[i].T
    return out


@dataclass(frozen=True)
class RootPath:
    """The torso translation on the solver grid, with the flights kept exactly.

    times : (M,) s; trans : (M, 3) torso centroid; flight : (M,) bool;
    flights : (t_takeoff, t_landing, z0, vz, xy0 (2,), vxy (2,)) per flight, so that samples
    inside a flight are evaluated on the exact parabola.
    """

    times: np.ndarray
    trans: np.ndarray
    flight: np.ndarray
    flights: tuple

    def at(self, t: np.ndarray) -> np.ndarray:
        """Returns the torso translations (N, 3) at times t (linear between grid steps,
        exact ballistic inside flights)."""
        t = np.asarray(t, dtype=float)
        out = np.stack([np.interp(t, self.times, self.trans[:, c]) for c in range(3)], 1)
        for (t0, t1, z0, vz, xy0, vxy) in self.flights:
            m = (t > t0) & (t < t1)
            tau = t[m] - t0
            out[m, 2] = z0 + vz * tau - 0.5 * G * tau * tau
            out[m, :2] = xy0 + np.outer(tau, vxy)
        return out

    def shifted(self, dxy) -> "RootPath":
        """Returns the path moved horizontally by dxy (2,)."""
        d = np.array([dxy[0], dxy[1], 0.0])
        fl = tuple((a, b, z, v, xy + d[:2], vxy) for (a, b, z, v, xy, vxy) in self.flights)
        return RootPath(self.times, self.trans + d, self.flight, fl)


def solve_root(offsets: np.ndarray, times: np.ndarray, allow_flight: bool,
               start_xy=(0.0, 0.0)) -> RootPath:
    """Returns the torso path that keeps the feet on the floor (see the module docstring).

    offsets : (M, P, 3) foot points relative to the torso centroid (``foot_offsets``)
    times : (M,) the solver grid, uniform
    allow_flight : whether the body may leave the floor (run, jump); otherwise the lowest
        foot point is on the floor at every step
    """
    M = len(times)
    dt = float(times[1] - times[0]) if M > 1 else 1.0
    low = np.argmin(offsets[:, :, 2], axis=1)
    d = -offsets[np.arange(M), low, 2]            # torso height with the lowest point on the floor
    trans = np.zeros((M, 3))
    flight = np.zeros(M, bool)
    flights = []
    anchor = int(low[0])
    anchor_xy = np.asarray(start_xy, float) + offsets[0, anchor, :2]
    trans[0] = (*(anchor_xy - offsets[0, anchor, :2]), d[0])
    in_air = None      # (t0, z0, vz, xy0, vxy) while flying
    for i in range(1, M):
        if in_air is None:
            if allow_flight and i >= 2:
                vz = (trans[i - 1, 2] - trans[i - 2, 2]) / dt
                zb = trans[i - 1, 2] + vz * dt - 0.5 * G * dt * dt
                if zb > d[i] + TOUCH_M and vz > 0:
                    vxy = (trans[i - 1, :2] - trans[i - 2, :2]) / dt
                    in_air = (times[i - 1], trans[i - 1, 2], vz, trans[i - 1, :2].copy(), vxy)
            if in_air is None:
                if low[i] != anchor:
                    xy = anchor_xy - offsets[i, anchor, :2]
                    anchor = int(low[i])
                    anchor_xy = xy + offsets[i, anchor, :2]
                trans[i, :2] = anchor_xy - offsets[i, anchor, :2]
                trans[i, 2] = d[i]
                continue
        t0, z0, vz, xy0, vxy = in_air
        tau = times[i] - t0
        zb = z0 + vz * tau - 0.5 * G * tau * tau
        xy = xy0 + vxy * tau
        if zb <= d[i] + TOUCH_M:
            # landing: the first solver grid step where a foot point is within TOUCH_M of the
            # floor (a foot that grazes the floor has landed: it is held, it does not skim)
            flights.append((t0, times[i], z0, vz, xy0, vxy))
            in_air = None
            anchor = int(low[i])
            anchor_xy = xy + offsets[i, anchor, :2]
            trans[i] = (*xy, d[i])
        else:
            flight[i] = True
            trans[i] = (*xy, zb)
    if in_air is not None:
        t0, z0, vz, xy0, vxy = in_air
        flights.append((t0, times[-1] + 1e9, z0, vz, xy0, vxy))
    return RootPath(times, trans, flight, tuple(flights))


def solver_grid(t_end: float) -> np.ndarray:
    """Returns the solver's time grid from 0 to at least t_end."""
    n = int(np.ceil(max(t_end, 0.0) * SOLVER_HZ)) + 2
    return np.arange(n) / SOLVER_HZ


def states_from(trans: np.ndarray, quat: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Returns states (N, 23) from translations (N, 3), quaternions (N, 4) and angles (N, 16),
    angles clipped to their limits (the curves stay inside; this removes rounding only)."""
    x = np.empty((len(trans), N_STATE))
    x[:, T] = trans
    x[:, Q] = quat
    x[:, ANGLES] = np.clip(theta, _LO, _HI)
    return x
