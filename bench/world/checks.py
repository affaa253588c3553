"""Physical checks of a generated sequence, computed on the MuJoCo humanoid's geoms.

Each check returns figures for checks.json; ``run_checks`` raises ``PhysicsCheckError``
(one line) when one is broken. Thresholds (named here, used nowhere else):

* ``FLOOR_TOL_M`` : no geom may reach below the floor (z = 0) by more than 1 cm. The
  lowest point of each geom is exact (support function of its sphere, capsule,
  ellipsoid or box at its MuJoCo pose).
* ``DEEP_PENETRATION_M`` : two parts that are not adjacent in the kinematic tree may
  overlap by at most 2 cm (MuJoCo contact depth, ``mj_collision``): flesh gives that much
  where an arm rests on the torso, more means limbs pass through each other. Adjacent
  parts (torso-head, torso-upper arm, upper-lower arm, torso-thigh, thigh-calf) overlap at
  their joints by design and are not checked. A seat may be entered by at most 1 cm.
* ``SLIP_MAX_M`` : walk and run: a foot on the floor (a foot-box corner within
  ``CONTACT_TOL_M`` of it) may slide at most 2 cm per step. Slip is the horizontal
  displacement, frame to frame, of the foot's lowest corner (its contact point), summed
  over a step; a foot rolling over its heel or toe edge, or pivoting about the vertical
  on its contact point (a turning walker), does not slide. The pivot is reported as twist.
  The slip is measured on the motion followed at ``bench.world.sequence.CHECK_HZ`` (60 Hz) when
  the capture is slower: at 5 fps a running foot can touch, fly and touch again 20 cm on
  between two frames, which the frames alone would count as slip.
* ``VOLUME_TOL_M`` : the scene (every geom, the seat included) must stay inside the capture
  volume (``voxels.bounds``) to within 1 cm, the floor's own tolerance (a foot on the floor
  is at the volume's bottom face); a part outside it is cut from the visual hull. Figures in
  checks.json's ``capture_volume`` (``bench.world.sequence``); ``voxbench run`` refuses a scene
  that leaves the volume, ``voxbench simulate`` only reports it.
* flight (jump, and reported for every kind): frames where every geom is above the floor
  by ``FLIGHT_CLEARANCE_M``; a jump must have some, and its torso height over each flight
  of at least 3 frames is fitted with a parabola whose curvature gives g.
"""

from __future__ import annotations


import mujoco
import numpy as np

from bench.errors import InputError
from tracker.body import ANGLES, angle_limits

__all__ = ["PhysicsCheckError", "FLOOR_TOL_M", "DEEP_PENETRATION_M", "SEAT_TOL_M", "SLIP_MAX_M",
           "CONTACT_TOL_M", "FLIGHT_CLEARANCE_M", "VOLUME_TOL_M", "ADJACENT_PARTS", "geom_half_extents", "geom_lowest_z", "box_corners",
           "penetrations", "foot_slip", "flight_frames", "fit_gravity", "run_checks"]

FLOOR_TOL_M = 0.01
DEEP_PENETRATION_M = 0.02
SEAT_TOL_M = 0.01
SLIP_MAX_M = 0.02
CONTACT_TOL_M = 0.0001
FLIGHT_CLEARANCE_M = 0.001
VOLUME_TOL_M = 0.01

ADJACENT_PARTS = frozenset(frozenset(p) for p in (
    ("torso", "head"), ("torso", "l_upper_arm"), ("torso", "r_upper_arm"),
    ("l_upper_arm", "l_lower_arm"), ("r_upper_arm", "r_lower_arm"),
    ("torso", "l_thigh"), ("torso", "r_thigh"), ("l_thigh", "l_calf"), ("r_thigh", "r_calf")))


class PhysicsCheckError(InputError):
    """A generated motion breaks a physical check (the scenario asks for the impossible)."""


def geom_half_extents(geoms, xmat: np.ndarray) -> np.ndarray:
    """Returns (N, G, 3) the half sizes along world x, y, z of each geom's axis-aligned
    bounding box (support functions of its sphere, capsule, ellipsoid or box): xmat (N, G, 3, 3)."""
    out = np.empty(xmat.shape[:3])
    for g, info in enumerate(geoms):
        R, s = xmat[:, g], np.asarray(info.size)          # R[:, k, :]: world axis k in local axes
        if info.type == "sphere":
            out[:, g] = s[0]
        elif info.type == "capsule":
            out[:, g] = np.abs(R[:, :, 2]) * s[1] + s[0]
        elif info.type == "ellipsoid":
            out[:, g] = np.sqrt(((R * s) ** 2).sum(2))
        elif info.type == "box":
            out[:, g] = (np.abs(R) * s).sum(2)
        else:
            raise ValueError(f"geom {info.name}: unsupported type {info.type}")
    return out


def geom_lowest_z(geoms, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Returns (N, G) the lowest z of each geom: xpos (N, G, 3), xmat (N, G, 3, 3)."""
    return xpos[:, :, 2] - geom_half_extents(geoms, xmat)[:, :, 2]


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def box_corners(size, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """Returns (N, 8, 3) world corners of a box geom of half sizes ``size`` at poses (N, 3), (N, 3, 3)."""
    local = _SIGNS * np.asarray(size)
    return xpos[:, None, :] + np.einsum("nij,kj->nki", xmat, local)


def penetrations(humanoid, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """Returns (depth (N,), seat depth (N,), worst pair per frame): the deepest overlap of
    non-adjacent parts and of any person geom with the seat, metres (0 if none)."""
    m, d = humanoid.model, humanoid.data
    part_of = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g.name): g.part for g in humanoid.geoms}
    seat_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "seat")
    person = [i for i, p in part_of.items() if p != "seat"]
    depth = np.zeros(len(states))
    seat_depth = np.zeros(len(states))
    worst: list = [None] * len(states)
    fromto = np.zeros(6)
    for i, x in enumerate(states):
        humanoid.set_state(x)
        mujoco.mj_collision(m, d)
        for c in d.contact[:d.ncon]:
            p1, p2 = part_of.get(c.geom1), part_of.get(c.geom2)
            if p1 is None or p2 is None or p1 == p2 or frozenset((p1, p2)) in ADJACENT_PARTS:
                continue                                   # the floor, or flesh at a joint
            if -c.dist > depth[i]:
                depth[i] = -c.dist
                worst[i] = (m.geom(c.geom1).name, m.geom(c.geom2).name)
        if seat_id >= 0:
            for g in person:
                dist = mujoco.mj_geomDistance(m, d, seat_id, g, 0.05, fromto)
                seat_depth[i] = max(seat_depth[i], -dist)
    return depth, seat_depth, worst


def foot_slip(humanoid, xpos: np.ndarray, xmat: np.ndarray, motion: np.ndarray) -> dict:
    """Returns per-step slip and twist figures of both feet (see the module docstring).

    motion : (N,) bool, the frames over which slip counts (the motion proper).
    A step is a run of frames in which the foot touches the floor. Its slip sums, frame to
    frame, the horizontal displacement of the foot's lowest corner while that same corner
    stays lowest and touching; its twist is the foot's rotation about the vertical over the
    step (the model has no hip rotation, so a turning walker pivots on the stance foot).
    """
    names = [g.name for g in humanoid.geoms]
    steps, twists = [], []
    for side in "lr":
        g = names.index(f"{side}_foot_extra")
        corners = box_corners(humanoid.geoms[g].size, xpos[:, g], xmat[:, g])      # (N, 8, 3)
        low = corners[:, :, 2].argmin(1)
        on = (corners[:, :, 2].min(1) < CONTACT_TOL_M) & motion
        heading = np.unwrap(np.arctan2(xmat[:, g, 1, 0], xmat[:, g, 0, 0]))
        acc, start = 0.0, None
        for i in range(len(on)):
            if on[i] and start is None:
                start, acc = i, 0.0
            if start is not None and (i + 1 == len(on) or not on[i + 1]):
                steps.append(acc)
                twists.append(abs(heading[i] - heading[start]))
                start = None
            elif start is not None and low[i] == low[i + 1] and on[i + 1]:
                k = low[i]
                acc += float(np.linalg.norm(corners[i + 1, k, :2] - corners[i, k, :2]))
    slips = np.array(steps)
    return {"steps": len(steps),
            "max_step_slip_m": float(slips.max()) if len(slips) else 0.0,
            "mean_step_slip_m": float(slips.mean()) if len(slips) else 0.0,
            "max_step_twist_deg": float(np.degrees(max(twists))) if twists else 0.0}


def flight_frames(lowest: np.ndarray) -> np.ndarray:
    """Returns (N,) bool: every person geom clear of the floor (lowest (N, G) without the seat)."""
    return (lowest > FLIGHT_CLEARANCE_M).all(1)


def fit_gravity(times: np.ndarray, tz: np.ndarray, flight: np.ndarray) -> list[float]:
    """Returns g (m/s²) fitted to the torso height over each run of >= 3 flight frames."""
    out = []
    i, n = 0, len(flight)
    while i < n:
        if not flight[i]:
            i += 1
            continue
        j = i
        while j < n and flight[j]:
            j += 1
        if j - i >= 3:
            a = np.polyfit(times[i:j], tz[i:j], 2)[0]
            out.append(float(-2.0 * a))
        i = j
    return out


def run_checks(humanoid, kind: str, times: np.ndarray, states: np.ndarray, xpos: np.ndarray,
               xmat: np.ndarray, motion: np.ndarray, dense=None) -> dict:
    """Returns the checks' figures; raises PhysicsCheckError when one is broken.

    motion : (N,) bool, frames of the motion proper (after the acquisition segment)
    dense : optional (xpos, xmat, motion) of the same motion at a higher rate, for the
        slip check: between two frames of a slow capture a foot may leave the floor and
        land elsewhere, which the frames alone would count as slip
    """
    lo, hi = angle_limits()
    th = states[:, ANGLES]
    margin = float(min((th - lo).min(), (hi - th).min()))
    geoms = humanoid.geoms
    person = [i for i, g in enumerate(geoms) if g.part != "seat"]
    lowest = geom_lowest_z([geoms[i] for i in person], xpos[:, person], xmat[:, person])
    below = float(max(0.0, -lowest.min()))
    depth, seat_depth, worst = penetrations(humanoid, states)
    flight = flight_frames(lowest) & motion
    checks = {
        "frames": int(len(states)),
        "angles_in_range": margin >= -1e-9,
        "angle_min_margin_deg": float(np.degrees(margin)),
        "floor_max_penetration_m": below,
        "floor_tolerance_m": FLOOR_TOL_M,
        "self_max_penetration_m": float(depth.max()),
        "self_penetration_limit_m": DEEP_PENETRATION_M,
        "self_worst_pair": list(worst[int(depth.argmax())]) if depth.max() > 0 else None,
        "seat_max_penetration_m": float(seat_depth.max()),
        "flight_frames": int(flight.sum()),
        "flight_g_fit": fit_gravity(times, states[:, 2], flight),
    }
    failures = []
    if not checks["angles_in_range"]:
        failures.append(f"an angle leaves its range by {-np.degrees(margin):.2f} deg")
    if below > FLOOR_TOL_M:
        f = int(lowest.min(1).argmin())
        failures.append(f"geom {geoms[person[int(lowest[f].argmin())]].name} is {below * 100:.1f} cm "
                        f"below the floor at frame {f} (limit {FLOOR_TOL_M * 100:.0f} cm)")
    if depth.max() > DEEP_PENETRATION_M:
        f = int(depth.argmax())
        failures.append(f"{worst[f][0]} and {worst[f][1]} interpenetrate by {depth[f] * 100:.1f} cm at "
                        f"frame {f} (limit {DEEP_PENETRATION_M * 100:.0f} cm)")
    if seat_depth.max() > SEAT_TOL_M:
        failures.append(f"the body enters the seat by {seat_depth.max() * 100:.1f} cm "
                        f"(limit {SEAT_TOL_M * 100:.0f} cm)")
    if kind in ("walk", "run"):
        slip = foot_slip(humanoid, xpos, xmat, motion) if dense is None else foot_slip(humanoid, *dense)
        checks["stance_slip"] = slip
        if slip["max_step_slip_m"] > SLIP_MAX_M:
            failures.append(f"a stance foot slides {slip['max_step_slip_m'] * 100:.1f} cm in one step "
                            f"(limit {SLIP_MAX_M * 100:.0f} cm)")
    if kind == "jump" and motion.any() and not flight.any():
        failures.append("the jump has no frame with both feet off the floor (raise fps or jump_height_m)")
    checks["passed"] = not failures
    if failures:
        raise PhysicsCheckError(f"{kind} motion fails its physical checks: {'; '.join(failures)}")
    return checks
