"""Subjects: a person's true dimensions from a stature and the bench's anthropometric table.

The bench's table (segment lengths and widths as fractions of stature H) follows
Drillis & Contini as tabulated by Winter (Biomechanics and Motor Control of Human
Movement, table 4.1): hip joint at 0.530 H, shoulder at 0.818 H, chin at 0.870 H,
upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, thigh 0.245 H, shank 0.246 H, ankle
height 0.039 H, foot length 0.152 H, shoulder width 0.259 H. Widths not in that table
(segment radii, torso depth) are round values that give a plausible adult figure; they
are the bench's, and the tracker keeps an independent table of its own.

Each segment of a subject is the table's value times a seeded factor ~ N(1, variation)
(clipped to ±3 sd), so no subject has exactly the table's proportions; left and right
sides share a factor. ``SubjectConfig.length_mm`` replaces a segment's full length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.errors import InputError
from tracker.body import BodyModel

__all__ = ["Subject", "make_subject", "subject_from_stature", "FIG11_STATURES_MM", "SEGMENTS", "TABLE"]

#: the five people of the paper's Fig. 11, by stature (mm)
FIG11_STATURES_MM = (1295.4, 1619.25, 1651.0, 1816.1, 1879.0)

#: fractions of stature H (see the module docstring for the source of each)
TABLE = {
    "head_length": 1.0 - 0.870,            # chin (neck point) to vertex
    "head_radius": 0.050,
    "torso_length": 0.870 - 0.530,         # hip-joint line to chin level
    "torso_half_width": 0.095,
    "torso_half_depth": 0.065,
    "upper_arm_length": 0.186,
    "upper_arm_radius": 0.024,
    "lower_arm_length": 0.146,
    "lower_arm_radius": 0.019,
    "thigh_length": 0.245,
    "thigh_radius": 0.040,
    "calf_length": 0.246,
    "calf_radius": 0.028,
    "hand_length": 0.108,
    "ankle_height": 0.039,
    "foot_length": 0.152,
    "neck_radius": 0.030,
}
SEGMENTS = tuple(TABLE)
#: the segments stacked from the floor to the vertex when standing straight
_STACK = ("ankle_height", "calf_length", "thigh_length", "torso_length", "head_length")
#: the segment names SubjectConfig.length_mm may override, and the table key each replaces
LENGTH_KEYS = {"head": "head_length", "torso": "torso_length", "upper_arm": "upper_arm_length",
               "lower_arm": "lower_arm_length", "thigh": "thigh_length", "calf": "calf_length",
               "hand": "hand_length", "foot": "foot_length"}


@dataclass(frozen=True)
class Subject:
    """A person of the bench: true model dimensions plus what the tracker does not model.

    height_m : nominal stature the subject was made from; stature_m : the actual one.
    body : the true BodyModel (what body.json holds).
    """

    height_m: float
    body: BodyModel
    ankle_height_m: float
    foot_length_m: float
    hand_length_m: float
    neck_radius_m: float

    @property
    def stature_m(self) -> float:
        """Returns floor-to-vertex height standing straight."""
        return self.ankle_height_m + self.body.stature()

    def standing_tz(self) -> float:
        """Returns the torso centroid height when standing straight with feet on the floor."""
        b = self.body
        return self.ankle_height_m + b.length("l_calf") + b.length("l_thigh") + b.length("torso") / 2


def _body_from_segments(seg: dict[str, float]) -> BodyModel:
    # λ0 (depth, x) <= λ1 (width, y) <= λ2 holds for any plausible person; min() keeps the
    # axes' meaning if an extreme override would break it.
    half_len = seg["torso_length"] / 2
    width = min(seg["torso_half_width"], half_len)
    T = (min(seg["torso_half_depth"], width), width, half_len)
    head = (seg["head_radius"], seg["head_radius"], max(seg["head_length"] / 2, seg["head_radius"]))

    def limb(name):
        r, h = seg[f"{name}_radius"], seg[f"{name}_length"] / 2
        return (min(r, h), min(r, h), h)

    lam = (T, head, limb("upper_arm"), limb("upper_arm"), limb("lower_arm"), limb("lower_arm"),
           limb("thigh"), limb("thigh"), limb("calf"), limb("calf"))
    return BodyModel(lam=lam)


def subject_from_stature(height_m: float, factors: dict[str, float] | None = None,
                         lengths_m: dict[str, float] | None = None) -> Subject:
    """Returns the subject of the table at stature height_m, each segment times its factor."""
    factors = factors or {}
    seg = {k: v * height_m * factors.get(k, 1.0) for k, v in TABLE.items()}
    # The variation changes proportions, not stature: the segments stacked from floor to
    # vertex are rescaled so the subject has the stature asked for (overridden ones kept).
    lengths_m = lengths_m or {}
    fixed = {LENGTH_KEYS[k] for k in lengths_m}
    free = [k for k in _STACK if k not in fixed]
    rest = height_m - sum(lengths_m[k] for k in lengths_m if LENGTH_KEYS[k] in _STACK)
    if free and rest > 0:
        scale = rest / sum(seg[k] for k in free)
        for k in free:
            seg[k] *= scale
    for k, v in lengths_m.items():
        seg[LENGTH_KEYS[k]] = v
    return Subject(height_m=height_m, body=_body_from_segments(seg), ankle_height_m=seg["ankle_height"],
                   foot_length_m=seg["foot_length"], hand_length_m=seg["hand_length"],
                   neck_radius_m=seg["neck_radius"])


def make_subject(cfg, seed: int, where: str = "subject") -> Subject:
    """Returns the subject of a SubjectConfig, with seeded per-segment variation."""
    rng = np.random.default_rng([int(seed), 0x5B1EC7])
    v = float(cfg.variation)
    factors = {k: float(np.clip(1.0 + v * rng.standard_normal(), 1 - 3 * v, 1 + 3 * v)) for k in SEGMENTS}
    unknown = sorted(set(cfg.length_mm) - set(LENGTH_KEYS))
    if unknown:
        raise InputError(f"subject.length_mm.{unknown[0]} is not a segment; expected one of "
                         f"{sorted(LENGTH_KEYS)} ({where})")
    for k, mm in cfg.length_mm.items():
        if not 10.0 <= mm <= 1500.0:
            raise InputError(f"subject.length_mm.{k} must be in [10, 1500] mm, got {mm} ({where})")
    return subject_from_stature(cfg.height_mm / 1000.0, factors,
                                {k: mm / 1000.0 for k, mm in cfg.length_mm.items()})
