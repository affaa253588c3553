"""Hard postures: the subject stands and goes, again and again, into a posture where the
voxels of two parts touch or one part hides another, turning slowly so that every camera sees
it from several sides.

Postures (the angles they reach; the others keep the standing pose):

* ``head_bow``: the head bent forward onto the chest, neck flexion to its 70° limit;
* ``elbow_fold``: both elbows folded to 140°, the forearm against the upper arm, the upper
  arms hanging a little forward;
* ``arm_at_side``: both arms hanging against the torso (shoulder abduction -90°, elbows
  straight): no gap between arm and torso in any view;
* ``feet_together``: standing with the feet together (hip abduction -2°, the legs touching).

One cycle: stand ``stand_s``, go into the posture over ``go_s`` (a C2 ramp), hold
``hold_s``, come back over ``go_s``. The feet stay on the floor; the torso turns at
``turn_deg_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tracker.rotations import quat_from_euler, yaw_pitch_roll_matrix

from ._registry import register
from .base import MotionContext, MotionSample, angles_from, foot_offsets, smoothstep, states_from

__all__ = ["PostureParams", "POSTURES_DEG", "STANDING_DEG", "posture"]

#: the standing pose the postures start from and return to, degrees (angles not named are 0)
STANDING_DEG = {"l_shoulder_abd": -70.0, "r_shoulder_abd": -70.0, "l_elbow_flex": 10.0, "r_elbow_flex": 10.0,
                "l_hip_abd": 6.0, "r_hip_abd": 6.0}
#: what each posture changes, degrees
POSTURES_DEG = {
    "head_bow": {"neck_flex": 70.0},
    "elbow_fold": {"l_elbow_flex": 140.0, "r_elbow_flex": 140.0, "l_shoulder_flex": 20.0, "r_shoulder_flex": 20.0,
                   "l_shoulder_abd": -80.0, "r_shoulder_abd": -80.0},
    "arm_at_side": {"l_shoulder_abd": -90.0, "r_shoulder_abd": -90.0, "l_elbow_flex": 0.0, "r_elbow_flex": 0.0},
    "feet_together": {"l_hip_abd": -2.0, "r_hip_abd": -2.0},
}


@dataclass(frozen=True)
class PostureParams:
    """Into a hard posture and out again, repeated, turning slowly."""

    posture: str = field(default="head_bow", metadata={"choices": tuple(POSTURES_DEG)})
    stand_s: float = field(default=0.8, metadata={"range": (0.0, 10.0)})
    go_s: float = field(default=1.2, metadata={"range": (0.2, 10.0)})
    hold_s: float = field(default=1.5, metadata={"range": (0.0, 20.0)})
    #: the torso's turning rate, deg/s
    turn_deg_s: float = field(default=15.0, metadata={"range": (-90.0, 90.0)})
    #: heading at the start (deg, 0 = facing +x)
    heading_deg: float = field(default=0.0, metadata={"range": (-180.0, 180.0)})


def posture_weight(p: PostureParams, t: np.ndarray) -> np.ndarray:
    """Returns how far into the posture the subject is at times t (s): 0 standing, 1 held."""
    period = p.stand_s + 2.0 * p.go_s + p.hold_s
    u = np.mod(np.asarray(t, float), period) - p.stand_s
    return smoothstep(u / p.go_s) - smoothstep((u - p.go_s - p.hold_s) / p.go_s)


@register("posture", PostureParams)
def posture(p: PostureParams, ctx: MotionContext) -> MotionSample:
    """A hard posture (module docstring), feet on the floor at the centre of the volume."""
    t = np.asarray(ctx.times, float)
    stand = angles_from(STANDING_DEG)
    target = angles_from({**STANDING_DEG, **POSTURES_DEG[p.posture]})
    w = posture_weight(p, t)
    th = stand[None] + w[:, None] * (target - stand)[None]
    yaw = np.radians(p.heading_deg + p.turn_deg_s * t)
    R = yaw_pitch_roll_matrix(yaw, 0.0, 0.0)
    trans = np.zeros((len(t), 3))
    trans[:, 2] = -foot_offsets(ctx.subject, ctx.foot_points, th, R)[:, :, 2].min(1)
    return MotionSample(states_from(trans, quat_from_euler(yaw, 0.0, 0.0), th))
