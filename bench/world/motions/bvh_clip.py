"""Real motion capture: a BVH clip retargeted onto the humanoid (see ``bench.world.bvh``).

The clip is sampled at the scenario's times (``start_s`` into the clip, linear between
the clip's frames, its last pose held past its end), its shared points are fitted by the
model within the joint limits, and the result is moved so that the feet's lowest point
over the clip touches the floor (``bench.world.sequence`` centres the scene in the volume).
By default the subject is the recorded person (segment lengths from the clip's skeleton);
``subject = "scenario"`` retargets onto the scenario's subject instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.errors import InputError
from bench.world.bvh import clip_targets, read_bvh, retarget, subject_from_clip
from tracker.body import ANGLES, Q, T
from tracker.rotations import matrix_to_quat, quat_to_matrix, yaw_pitch_roll_matrix

from ._registry import register
from .base import MotionContext, MotionSample, foot_offsets, foot_points

__all__ = ["BvhParams", "DEFAULT_CLIP", "resolve_clip", "bvh"]

#: the shared CMU walk, relative to the repository root
DEFAULT_CLIP = "../shared/mocap/cmu_131_01_walk.bvh"
_REPO_ROOT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class BvhParams:
    """A BVH motion-capture clip retargeted onto the humanoid."""

    #: BVH path, absolute or relative to the scenario file ("" = the shared CMU walk)
    clip: str = field(default="", metadata={"path": True})
    #: where in the clip the motion starts, s
    start_s: float = field(default=0.0, metadata={"range": (0.0, 3600.0)})
    #: "clip": the recorded person's segment lengths; "scenario": the scenario's subject
    subject: str = field(default="clip", metadata={"choices": ("clip", "scenario")})
    #: turn of the whole clip about the vertical, deg (0 = as recorded, after the change to
    #: the humanoid's axes); a straight walk along a diagonal fits a square capture volume
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})


def resolve_clip(clip: str, base_dir: Path) -> Path:
    """Returns the clip's path: absolute as given, relative to the scenario's folder, or the
    shared default (relative to the repository root) when empty."""
    if not clip:
        return (_REPO_ROOT / DEFAULT_CLIP).resolve()
    p = Path(clip)
    return p if p.is_absolute() else (Path(base_dir) / p).resolve()


@register("bvh", BvhParams)
def bvh(p: BvhParams, ctx: MotionContext) -> MotionSample:
    """A real motion-capture clip (BVH), retargeted onto the humanoid within its joint limits."""
    path = resolve_clip(p.clip, ctx.base_dir)
    clip = read_bvh(path)
    duration = (len(clip.motion) - 1) * clip.frame_time
    if p.start_s >= duration and len(clip.motion) > 1:
        raise InputError(f"motion.start_s must be before the clip's end ({duration:g} s: {len(clip.motion)} frames of "
                         f"{clip.frame_time:g} s), got {p.start_s:g} ({path}): the clip's last pose would be held "
                         f"for the whole run")
    subject = subject_from_clip(clip) if p.subject == "clip" else ctx.subject
    feet = foot_points(subject) if subject is not ctx.subject else ctx.foot_points
    t_clip = p.start_s + np.asarray(ctx.times, float)
    fit = retarget(subject.body, clip_targets(clip, t_clip), subject)
    x = fit.states.copy()
    R = np.array([quat_to_matrix(q) for q in x[:, Q]])
    if p.heading_deg:
        Rz = yaw_pitch_roll_matrix(np.radians(p.heading_deg), 0.0, 0.0)
        x[:, T] = x[:, T] @ Rz.T
        R = Rz[None] @ R
        x[:, Q] = matrix_to_quat(R)
    low = (foot_offsets(subject, feet, x[:, ANGLES], R)[:, :, 2] + x[:, 2:3]).min()
    x[:, 2] -= low
    info = {"clip": str(path), "clip_frames": int(len(clip.motion)), "clip_fps": 1.0 / clip.frame_time,
            "clip_held_s": float(max(0.0, t_clip[-1] - duration)), "subject": p.subject,
            "subject_height_m": float(subject.height_m), **fit.summary()}
    return MotionSample(x, subject=subject if p.subject == "clip" else None, info=info)
