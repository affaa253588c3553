"""A held pose, for acquisition tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tracker.rotations import quat_from_euler, yaw_pitch_roll_matrix

from ._registry import register
from .acquisition import ACQUISITION_ANGLES_DEG
from .base import MotionContext, MotionSample, angles_from, foot_offsets, states_from

__all__ = ["StaticParams", "POSES_DEG", "static"]

#: the held poses, degrees (angles not named are 0)
POSES_DEG = {
    "acquisition": ACQUISITION_ANGLES_DEG,
    "t_pose": {},
    "stand": {"l_shoulder_abd": -84.0, "r_shoulder_abd": -84.0, "l_elbow_flex": 10.0, "r_elbow_flex": 10.0},
}


@dataclass(frozen=True)
class StaticParams:
    """A held pose."""

    pose: str = field(default="acquisition", metadata={"choices": tuple(POSES_DEG)})
    #: heading of the torso (deg, 0 = facing +x)
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})


@register("static", StaticParams)
def static(p: StaticParams, ctx: MotionContext) -> MotionSample:
    """A held pose (for acquisition tests), feet on the floor at the centre of the volume."""
    n = len(ctx.times)
    th = np.repeat(angles_from(POSES_DEG[p.pose])[None], n, 0)
    yaw = np.full(n, np.radians(p.heading_deg))
    R = yaw_pitch_roll_matrix(yaw, 0.0, 0.0)
    tz = -foot_offsets(ctx.subject, ctx.foot_points, th[:1], R[:1])[0, :, 2].min()
    trans = np.zeros((n, 3))
    trans[:, 2] = tz
    return MotionSample(states_from(trans, quat_from_euler(yaw, 0.0, 0.0), th))
