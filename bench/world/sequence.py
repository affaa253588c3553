"""The ground-truth sequence of a scenario: the motion's states run through the MuJoCo
humanoid (qpos + ``mj_kinematics``) into sites and geom poses, physically checked.

``generate_sequence(scenario)`` is the one entry point; ``write_truth(seq, out_dir)``
writes what ``voxbench simulate`` promises (truth.parquet, checks.json, humanoid.xml,
body.json, angles.png, poses.png).

Place: the scene (every geom, the seat included, over the motion followed at ``CENTRE_HZ``)
is moved horizontally so that its box is centred in the capture volume (``voxels.bounds``);
checks.json's ``capture_volume`` says whether the frames fit (``voxbench run`` refuses a scene
that does not).

Timeline: frame i is at t = i / fps. With ``motion.acquisition`` on, the subject holds the
acquisition pose for ``acquisition_s`` (``acquisition_frames`` frames), blends into the
motion over ``motions.acquisition.BLEND_S``, and the motion's own clock starts after it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from bench.errors import InputError
from bench.fileio import atomic_path, atomic_write_text
from bench.run_folder import point_table, write_body_files
from bench.world.checks import VOLUME_TOL_M, geom_half_extents, run_checks
from bench.world.humanoid import Humanoid, build_humanoid
from bench.world.motions import get_motion
from bench.world.motions.acquisition import BLEND_S, acquisition_states
from bench.world.motions.base import MotionContext, foot_points
from bench.world.motions.plots import plot_angles, plot_poses
from bench.world.subject import Subject, make_subject
from tracker.body import STATE_NAMES

__all__ = ["Sequence", "generate_sequence", "write_truth", "truth_frame", "foot_points",
           "REPO_ROOT"]

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True, eq=False)
class Sequence:
    """A generated ground-truth sequence.

    times : (N,) s; states : (N, 23) as STATE_NAMES; points : (N, 23, 3) MuJoCo sites, world m;
    geom_xpos (N, G, 3), geom_xmat (N, G, 3, 3) in ``humanoid.geoms`` order (seat last when present);
    acquisition_frames : leading frames holding the acquisition pose;
    checks : the physical checks' figures (and the motion's own, under "motion").
    """

    subject: Subject
    humanoid: Humanoid
    times: np.ndarray
    states: np.ndarray
    points: np.ndarray
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    seat_visible: bool
    acquisition_frames: int
    checks: dict
    kind: str


def _base_dir(scenario) -> Path:
    return Path(scenario.source).resolve().parent if scenario.source else Path.cwd()


#: the slip check follows the motion at least this often (Hz): between two frames of a
#: slow capture a running foot can leave the floor and land again further on
CHECK_HZ = 60.0
#: the scene is centred in the capture volume on its box over the motion followed this often
#: (Hz): at 20 Hz a body part at 2 m/s moves 10 cm between samples, so the box misses an
#: extreme by at most ~5 cm and the centring by half that (the volume check itself uses the
#: frames); a BVH clip is retargeted at every sample, 6-7 ms each
CENTRE_HZ = 20.0
#: kinds whose stance-foot slip is checked
_SLIP_KINDS = ("walk", "run")


def _motion_states(kind, params, subject, feet, mc, scenario, times: np.ndarray):
    """Returns (states (N, 23), sample, subject, feet) of the scenario's motion at times (N,)."""
    t0 = (mc.acquisition_s + BLEND_S) if mc.acquisition else 0.0
    tau = times - t0
    motion = tau >= 0
    ctx = MotionContext(subject=subject, times=np.concatenate([[0.0], tau[motion]]), fps=float(scenario.fps),
                        rng=np.random.default_rng([int(scenario.seed), 0x30710]),
                        foot_points=feet, base_dir=_base_dir(scenario))
    sample = kind.generate(params, ctx)
    if sample.subject is not None and sample.subject is not subject:
        subject = sample.subject
        feet = foot_points(subject)
    states = np.empty((len(times), 23))
    states[motion] = sample.states[1:]
    if (~motion).any():
        states[~motion] = acquisition_states(subject, feet, sample.states[0], times[~motion], mc.acquisition_s)
    return states, motion, sample, subject, feet


def _poses(humanoid: Humanoid, states: np.ndarray):
    """Returns sites (N, 23, 3), geom xpos (N, G, 3), xmat (N, G, 3, 3) of states (N, 23)."""
    n, G = len(states), len(humanoid.geoms)
    points = np.empty((n, 23, 3))
    xpos = np.empty((n, G, 3))
    xmat = np.empty((n, G, 3, 3))
    for i in range(n):
        humanoid.set_state(states[i])
        points[i] = humanoid.site_positions()
        xpos[i], xmat[i] = humanoid.geom_poses()
    return points, xpos, xmat


def _geom_boxes(humanoid: Humanoid, xpos: np.ndarray, xmat: np.ndarray):
    """Returns (lo, hi), each (N, G, 3): every geom's axis-aligned box in every frame."""
    ext = geom_half_extents(humanoid.geoms, xmat)
    return xpos - ext, xpos + ext


def _volume_figures(humanoid: Humanoid, xpos, xmat, b_lo, b_hi) -> dict:
    """Returns checks.json's capture-volume figures: the box of the scene's frames against
    voxels.bounds, and where the scene first leaves them (frame, geom, axis, coordinate)."""
    lo, hi = _geom_boxes(humanoid, xpos, xmat)
    over = np.maximum(b_lo - lo, hi - b_hi)                       # (N, G, 3), > 0 outside
    out = {"bounds_m": [b_lo.tolist(), b_hi.tolist()], "scene_min_m": lo.min(axis=(0, 1)).tolist(),
           "scene_max_m": hi.max(axis=(0, 1)).tolist(), "tolerance_m": VOLUME_TOL_M,
           "inside": bool(over.max() <= VOLUME_TOL_M), "first_outside": None}
    if not out["inside"]:
        f, g, a = (int(v) for v in np.argwhere(over > VOLUME_TOL_M)[0])
        side = lo[f, g, a] if lo[f, g, a] < b_lo[a] else hi[f, g, a]
        out["first_outside"] = {"frame": f, "geom": humanoid.geoms[g].name, "axis": "xyz"[a],
                                "coordinate_m": float(side), "bounds_m": [float(b_lo[a]), float(b_hi[a])]}
    return out


def generate_sequence(scenario) -> Sequence:
    """Returns the checked ground-truth sequence of a scenario; raises InputError (one line)
    for an impossible motion or a broken physical check."""
    mc = scenario.motion
    try:
        kind = get_motion(mc.kind)
    except KeyError as e:
        raise InputError(str(e.args[0])) from None
    params = mc.params if mc.params is not None else kind.params_cls()
    subject0 = make_subject(scenario.subject, scenario.seed)
    feet0 = foot_points(subject0)
    fps, n = float(scenario.fps), int(scenario.frames)
    times = np.arange(n) / fps
    states, motion, sample, subject, feet = _motion_states(kind, params, subject0, feet0, mc, scenario, times)
    acq_frames = int((times < mc.acquisition_s).sum()) if mc.acquisition else 0

    # centre the scene in the capture volume: its box (every geom, the seat included) over
    # the motion followed at CENTRE_HZ from 0 to the last frame's time, a grid that depends on
    # the duration only, so one motion captured at any rate is placed the same
    humanoid = build_humanoid(subject, sample.seat)
    t_c = np.union1d(np.arange(0.0, times[-1], 1.0 / CENTRE_HZ), times[-1:])
    st_c = _motion_states(kind, params, subject0, feet0, mc, scenario, t_c)[0]
    lo, hi = _geom_boxes(humanoid, *_poses(humanoid, st_c)[1:])
    lo, hi = lo.min(axis=(0, 1)), hi.max(axis=(0, 1))
    b_lo, b_hi = (np.asarray(v, float) for v in scenario.voxels.bounds)
    shift = np.zeros(3)
    shift[:2] = (b_lo[:2] + b_hi[:2]) / 2 - (lo[:2] + hi[:2]) / 2
    states[:, :2] += shift[:2]
    seat = sample.seat
    if seat is not None:
        seat = replace(seat, x=seat.x + shift[0], y=seat.y + shift[1])
        humanoid = build_humanoid(subject, seat)
    points, xpos, xmat = _poses(humanoid, states)
    dense = None
    if mc.kind in _SLIP_KINDS and fps < CHECK_HZ and n > 1:
        # the same continuous-time motion followed at CHECK_HZ (the frame times included)
        t_d = np.union1d(np.arange(0.0, times[-1], 1.0 / CHECK_HZ), times)
        st_d, mo_d, _, _, _ = _motion_states(kind, params, subject0, feet0, mc, scenario, t_d)
        st_d[:, :2] += shift[:2]
        _, xpos_d, xmat_d = _poses(humanoid, st_d)
        dense = (xpos_d, xmat_d, mo_d)
    checks = run_checks(humanoid, mc.kind, times, states, xpos, xmat, motion, dense=dense)
    checks = {"kind": mc.kind, "fps": fps, "acquisition_frames": acq_frames, **checks,
              "capture_volume": _volume_figures(humanoid, xpos, xmat, b_lo, b_hi),
              "motion": sample.info}
    return Sequence(subject=subject, humanoid=humanoid, times=times, states=states, points=points,
                    geom_xpos=xpos, geom_xmat=xmat, seat_visible=bool(sample.seat is not None and sample.seat_visible),
                    acquisition_frames=acq_frames, checks=checks, kind=mc.kind)


def truth_frame(seq: Sequence):
    """Returns the truth table (pandas DataFrame): frame, time_s, STATE_NAMES, <point>_x/_y/_z."""
    cols = {"frame": np.arange(len(seq.times)), "time_s": seq.times}
    for j, name in enumerate(STATE_NAMES):
        cols[name] = seq.states[:, j]
    cols.update(point_table(seq.points))
    return pd.DataFrame(cols)


def write_truth(seq: Sequence, out_dir, plots: bool = True) -> dict[str, Path]:
    """Writes truth.parquet, checks.json, humanoid.xml, body.json and (plots) angles.png,
    poses.png into out_dir; returns their paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {k: out / k for k in ("truth.parquet", "checks.json", "humanoid.xml", "body.json",
                                  *(("angles.png", "poses.png") if plots else ()))}
    with atomic_path(paths["truth.parquet"]) as tmp:
        truth_frame(seq).to_parquet(tmp, index=False)
    atomic_write_text(paths["checks.json"], json.dumps(seq.checks, indent=2) + "\n")
    write_body_files(seq.humanoid, out)              # humanoid.xml, body.json as `voxbench humanoid`
    if plots:
        plot_angles(seq, paths["angles.png"])
        plot_poses(seq, paths["poses.png"])
    return paths
