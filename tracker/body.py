"""The articulated body model of the paper's section 2: 10 parts, 16 twist axes, 23 points.

Frame
-----
Everything is expressed in the torso-centred frame at the zero configuration:
origin at the torso centroid, **x forward, y to the person's left, z up**.
At zero configuration (the T pose) the legs hang straight down, the arms are straight,
horizontal and point away from the body (left arm along +y, right arm along -y), the
head sits on the neck above the torso.

Dimensions
----------
Each part i has half-dimensions ``lam[i] = (λ0, λ1, λ2)``, λ0 <= λ1 <= λ2, λ2 along the
part's long axis. For every part but the torso λ0 = λ1 (the radius). Lengths are 2·λ2.
Joint locations are fixed relative to the part dimensions (``BodyModel`` constants
``d_shoulder``, ``h_shoulder``, ``d_hip``):

====================  =================================================
neck                  [0, 0, λT2]
head centre           neck + [0, 0, λH2]
l/r shoulder          [0, ±d_shoulder·λT1, h_shoulder·λT2]
l/r elbow             shoulder ± [0, 2·λUA2, 0]
l/r hand (wrist)      elbow ± [0, 2·λLA2, 0]
l/r hip               [0, ±d_hip·λT1, -λT2]
l/r knee              hip - [0, 0, 2·λTh2]
l/r foot (ankle)      knee - [0, 0, 2·λC2]
part centroids        midpoints of their two joints (torso: origin)
====================  =================================================

Axes
----
``AXES`` below is the one table of the 16 rotation axes: name (state order), unit
direction ω in the torso frame at zero configuration, the joint whose location is the
point q on the axis, the range in degrees, and the composition order inside its chain.
The twist is ξ = (ω, v = -ω × q). Kinematics, the MuJoCo humanoid and the docs all read
this table.

Composition order (proximal first): a point is moved by the product of exponentials
``exp(ξ_1 θ_1) exp(ξ_2 θ_2) ... p(0)`` (paper eq. 4) over its chain, proximal first:

* head:  neck_flex, neck_lat
* arm:   shoulder_abd, shoulder_flex, shoulder_rot, elbow_flex
* leg:   hip_flex, hip_abd, knee_flex

The same order is used for the hinges of the MuJoCo humanoid (MuJoCo applies hinges of
one body in listed order, the first proximal). The shoulder puts abduction first so that
neither the T pose nor arms hanging at the sides is a gimbal lock: with abd = -90° (arm
down) shoulder_flex is the sagittal swing of walking; abd = +90° is the arm above the
head; abd = 0, flex ≈ 120° is the arm across the chest. The hip puts flexion first so
that sitting (flex 90°) is not a gimbal lock of abduction.

Sign conventions (positive angle):

=================  ====================================================================
neck_flex          head forward (chin to chest)
neck_lat           head tilted toward the left shoulder
shoulder_flex      arm forward (horizontal flexion in the T pose, sagittal when hanging)
shoulder_abd       arm raised (0 = horizontal, -90° = down at the side, +90° = up)
shoulder_rot       with the elbow bent forward, the forearm turns up (external rotation)
elbow_flex         forearm toward the front of the upper arm
hip_flex           thigh forward
hip_abd            thigh away from the midline
knee_flex          heel toward the buttock (0..180°, the knee cannot bend forward)
=================  ====================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Mapping

import numpy as np

__all__ = [
    "D_SHOULDER",
    "PART_NAMES",
    "ANGLE_NAMES",
    "STATE_NAMES",
    "POINT_NAMES",
    "JOINT_NAMES",
    "AXES",
    "Axis",
    "CHAINS",
    "POINT_PART",
    "POINT_CHAIN",
    "BodyModel",
    "axis_table_markdown",
    "angle_limits",
    "clamp_state",
    "zero_state",
    "N_STATE",
    "N_ANGLES",
    "N_POINTS",
    "T",
    "Q",
    "ANGLES",
    "angle_index",
    "PART_INDEX",
    "POINT_INDEX",
    "AXIS_INDEX",
]

PART_NAMES: tuple[str, ...] = (
    "torso", "head",
    "l_upper_arm", "r_upper_arm", "l_lower_arm", "r_lower_arm",
    "l_thigh", "r_thigh", "l_calf", "r_calf",
)

ANGLE_NAMES: tuple[str, ...] = (
    "neck_flex", "neck_lat",
    "l_shoulder_flex", "l_shoulder_abd", "l_shoulder_rot",
    "r_shoulder_flex", "r_shoulder_abd", "r_shoulder_rot",
    "l_elbow_flex", "r_elbow_flex",
    "l_hip_flex", "l_hip_abd", "r_hip_flex", "r_hip_abd",
    "l_knee_flex", "r_knee_flex",
)

STATE_NAMES: tuple[str, ...] = ("tx", "ty", "tz", "qw", "qx", "qy", "qz") + ANGLE_NAMES

POINT_NAMES: tuple[str, ...] = (
    "torso_c", "head_c",
    "l_upper_arm_c", "r_upper_arm_c", "l_lower_arm_c", "r_lower_arm_c",
    "l_thigh_c", "r_thigh_c", "l_calf_c", "r_calf_c",
    "neck", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_hand", "r_hand",
    "l_hip", "r_hip", "l_knee", "r_knee", "l_foot", "r_foot",
)

#: Joints: the points that axes pass through.
JOINT_NAMES: tuple[str, ...] = ("neck", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow",
                                "l_hip", "r_hip", "l_knee", "r_knee")

N_STATE, N_ANGLES, N_POINTS = len(STATE_NAMES), len(ANGLE_NAMES), len(POINT_NAMES)

#: The state's named slices: x[T] the torso centroid (3, m, world), x[Q] the torso
#: orientation quaternion (w, x, y, z), x[ANGLES] the 16 angles (rad) in ANGLE_NAMES order.
T, Q, ANGLES = slice(0, 3), slice(3, 7), slice(7, N_STATE)
#: name -> row: parts in lam and part arrays, points in (23, 3) point arrays.
PART_INDEX: dict[str, int] = {p: i for i, p in enumerate(PART_NAMES)}
POINT_INDEX: dict[str, int] = {p: i for i, p in enumerate(POINT_NAMES)}
_ANGLE_STATE_INDEX = {n: ANGLES.start + i for i, n in enumerate(ANGLE_NAMES)}


def angle_index(name: str) -> int:
    """Returns the state index of the angle ``name`` (one of ANGLE_NAMES): x[angle_index(n)]."""
    try:
        return _ANGLE_STATE_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown angle {name!r}; expected one of {', '.join(ANGLE_NAMES)}") from None


@dataclass(frozen=True)
class Axis:
    """One row of the axis table: a twist axis of the model at zero configuration."""

    name: str
    omega: tuple[float, float, float]   # unit direction, torso frame
    joint: str                          # the point q on the axis (a JOINT_NAMES entry)
    range_deg: tuple[float, float]      # (lower, upper)
    parent: str | None                  # the next proximal axis of the chain, None at the torso
    moves: str                          # the points it moves, in words (documentation)


# The one table. Order = state order (ANGLE_NAMES); `parent` gives composition order.
AXES: tuple[Axis, ...] = (
    Axis("neck_flex", (0, 1, 0), "neck", (-50, 70), None, "head_c"),
    Axis("neck_lat", (-1, 0, 0), "neck", (-45, 45), "neck_flex", "head_c"),
    Axis("l_shoulder_flex", (0, 0, -1), "l_shoulder", (-90, 135), "l_shoulder_abd",
         "l_upper_arm_c, l_elbow, l_lower_arm_c, l_hand"),
    Axis("l_shoulder_abd", (1, 0, 0), "l_shoulder", (-100, 110), None,
         "l_upper_arm_c, l_elbow, l_lower_arm_c, l_hand"),
    Axis("l_shoulder_rot", (0, -1, 0), "l_shoulder", (-90, 90), "l_shoulder_flex",
         "l_lower_arm_c, l_hand (when the elbow is bent)"),
    Axis("r_shoulder_flex", (0, 0, 1), "r_shoulder", (-90, 135), "r_shoulder_abd",
         "r_upper_arm_c, r_elbow, r_lower_arm_c, r_hand"),
    Axis("r_shoulder_abd", (-1, 0, 0), "r_shoulder", (-100, 110), None,
         "r_upper_arm_c, r_elbow, r_lower_arm_c, r_hand"),
    Axis("r_shoulder_rot", (0, -1, 0), "r_shoulder", (-90, 90), "r_shoulder_flex",
         "r_lower_arm_c, r_hand (when the elbow is bent)"),
    Axis("l_elbow_flex", (0, 0, -1), "l_elbow", (0, 150), "l_shoulder_rot",
         "l_lower_arm_c, l_hand"),
    Axis("r_elbow_flex", (0, 0, 1), "r_elbow", (0, 150), "r_shoulder_rot",
         "r_lower_arm_c, r_hand"),
    Axis("l_hip_flex", (0, -1, 0), "l_hip", (-30, 140), None,
         "l_thigh_c, l_knee, l_calf_c, l_foot"),
    Axis("l_hip_abd", (1, 0, 0), "l_hip", (-30, 70), "l_hip_flex",
         "l_thigh_c, l_knee, l_calf_c, l_foot"),
    Axis("r_hip_flex", (0, -1, 0), "r_hip", (-30, 140), None,
         "r_thigh_c, r_knee, r_calf_c, r_foot"),
    Axis("r_hip_abd", (-1, 0, 0), "r_hip", (-30, 70), "r_hip_flex",
         "r_thigh_c, r_knee, r_calf_c, r_foot"),
    Axis("l_knee_flex", (0, 1, 0), "l_knee", (0, 180), "l_hip_abd", "l_calf_c, l_foot"),
    Axis("r_knee_flex", (0, 1, 0), "r_knee", (0, 180), "r_hip_abd", "r_calf_c, r_foot"),
)
assert tuple(a.name for a in AXES) == ANGLE_NAMES

#: axis name -> its index among the 16 angles (ANGLE_NAMES order).
AXIS_INDEX: dict[str, int] = {a.name: i for i, a in enumerate(AXES)}


def _chain(axis: str | None) -> tuple[str, ...]:
    out: list[str] = []
    while axis is not None:
        out.append(axis)
        axis = AXES[AXIS_INDEX[axis]].parent
    return tuple(reversed(out))


#: The distal-most axis moving each part (None: the torso moves only with the root).
_PART_LAST_AXIS: dict[str, str | None] = {
    "torso": None, "head": "neck_lat",
    "l_upper_arm": "l_shoulder_rot", "r_upper_arm": "r_shoulder_rot",
    "l_lower_arm": "l_elbow_flex", "r_lower_arm": "r_elbow_flex",
    "l_thigh": "l_hip_abd", "r_thigh": "r_hip_abd",
    "l_calf": "l_knee_flex", "r_calf": "r_knee_flex",
}

#: For each part, its chain of axes, proximal first (paper: the set of significant rotations).
CHAINS: dict[str, tuple[str, ...]] = {p: _chain(a) for p, a in _PART_LAST_AXIS.items()}

#: The part whose rigid motion carries each point (joints belong to the distal part,
#: except where the distal part's axes all pass through the joint, which is the same).
POINT_PART: dict[str, str] = {
    "torso_c": "torso", "head_c": "head",
    "l_upper_arm_c": "l_upper_arm", "r_upper_arm_c": "r_upper_arm",
    "l_lower_arm_c": "l_lower_arm", "r_lower_arm_c": "r_lower_arm",
    "l_thigh_c": "l_thigh", "r_thigh_c": "r_thigh", "l_calf_c": "l_calf", "r_calf_c": "r_calf",
    "neck": "torso", "l_shoulder": "torso", "r_shoulder": "torso",
    "l_elbow": "l_upper_arm", "r_elbow": "r_upper_arm",
    "l_hand": "l_lower_arm", "r_hand": "r_lower_arm",
    "l_hip": "torso", "r_hip": "torso",
    "l_knee": "l_thigh", "r_knee": "r_thigh", "l_foot": "l_calf", "r_foot": "r_calf",
}
POINT_CHAIN: dict[str, tuple[str, ...]] = {p: CHAINS[POINT_PART[p]] for p in POINT_NAMES}


#: the shoulder joints' lateral offset in torso half-widths (±d_shoulder·λT1): Winter's shoulder
#: width 0.259 H over twice a torso half-width of 0.095 H; the tracker's average torso
#: (``anthropometry``) takes its half-width from the same two numbers
D_SHOULDER = 1.36


@dataclass(frozen=True)
class BodyModel:
    """Part half-dimensions (metres) and joint-placement constants of one person.

    ``lam`` : 10 triples (λ0, λ1, λ2), in ``PART_NAMES`` order, λ0 <= λ1 <= λ2, λ2 along the
    part's long axis; λ0 = λ1 for every part but the torso.
    ``d_shoulder``, ``h_shoulder``, ``d_hip`` : dimensionless, see the module docstring.
    """

    lam: tuple[tuple[float, float, float], ...]
    # Model constants (the same for everyone), from the proportions of Drillis & Contini
    # (Winter, table 4.1): shoulder width 0.259 H over a torso half-width of 0.095 H
    # (``D_SHOULDER``); shoulders at 0.818 H on a torso from the hips (0.530 H) to the chin
    # (0.870 H); hip-joint centres about 0.11 H apart.
    d_shoulder: float = D_SHOULDER
    h_shoulder: float = 0.69
    d_hip: float = 0.58

    def __post_init__(self) -> None:
        if len(self.lam) != len(PART_NAMES):
            raise ValueError(f"BodyModel.lam must have {len(PART_NAMES)} parts, got {len(self.lam)}")
        lam = tuple(tuple(float(v) for v in row) for row in self.lam)
        for name, row in zip(PART_NAMES, lam):
            if len(row) != 3 or not (0 < row[0] <= row[1] <= row[2]):
                raise ValueError(f"BodyModel {name} half-dimensions must be 0 < λ0 <= λ1 <= λ2, got {row}")
            if name != "torso" and not math.isclose(row[0], row[1], rel_tol=1e-12, abs_tol=0):
                raise ValueError(f"BodyModel {name}: λ0 must equal λ1 (got {row})")
        object.__setattr__(self, "lam", lam)

    # -- access ----------------------------------------------------------------------
    def half(self, part: str) -> np.ndarray:
        """Returns the (3,) half-dimensions of ``part`` in metres."""
        return np.array(self.lam[PART_NAMES.index(part)])

    def length(self, part: str) -> float:
        """Returns the full length 2·λ2 of ``part`` in metres."""
        return 2.0 * self.lam[PART_NAMES.index(part)][2]

    @property
    def lam_array(self) -> np.ndarray:
        """Returns the (10, 3) half-dimensions."""
        return np.array(self.lam)

    def stature(self) -> float:
        """Returns the standing height (floor to head top) implied by the model, metres.

        The ankle height below the foot point is not part of the model; this is the height
        from the ankle (foot point) to the top of the head.
        """
        return (self.length("l_calf") + self.length("l_thigh") + self.length("torso")
                + self.length("head"))

    def with_half(self, part: str, half: tuple[float, float, float]) -> "BodyModel":
        """Returns a copy with one part's half-dimensions replaced."""
        lam = list(self.lam)
        lam[PART_NAMES.index(part)] = tuple(half)
        return replace(self, lam=tuple(lam))

    def with_lengths(self, lengths: Mapping[str, float]) -> "BodyModel":
        """Returns a copy with the given parts' full lengths (2·λ2) replaced.

        Widths are kept; a width larger than the new half-length is clipped to it so
        the ordering λ0 <= λ1 <= λ2 holds.
        """
        lam = [list(r) for r in self.lam]
        for part, L in lengths.items():
            row = lam[PART_NAMES.index(part)]
            row[2] = float(L) / 2.0
            row[0] = min(row[0], row[2])
            row[1] = min(row[1], row[2])
        return replace(self, lam=tuple(tuple(r) for r in lam))

    # -- joints and points at zero configuration ---------------------------------------
    def joints_zero(self) -> dict[str, np.ndarray]:
        """Returns each joint's location in the torso frame at zero configuration."""
        T0, T1, T2 = self.lam[0]
        H2 = self.lam[1][2]
        ua, la = self.lam[2][2], self.lam[4][2]
        ua_r, la_r = self.lam[3][2], self.lam[5][2]
        th, ca = self.lam[6][2], self.lam[8][2]
        th_r, ca_r = self.lam[7][2], self.lam[9][2]
        ys, zs = self.d_shoulder * T1, self.h_shoulder * T2
        yh = self.d_hip * T1
        j = {
            "neck": np.array([0.0, 0.0, T2]),
            "l_shoulder": np.array([0.0, ys, zs]),
            "r_shoulder": np.array([0.0, -ys, zs]),
            "l_hip": np.array([0.0, yh, -T2]),
            "r_hip": np.array([0.0, -yh, -T2]),
        }
        j["l_elbow"] = j["l_shoulder"] + [0.0, 2 * ua, 0.0]
        j["r_elbow"] = j["r_shoulder"] - [0.0, 2 * ua_r, 0.0]
        j["l_hand"] = j["l_elbow"] + [0.0, 2 * la, 0.0]
        j["r_hand"] = j["r_elbow"] - [0.0, 2 * la_r, 0.0]
        j["l_knee"] = j["l_hip"] - [0.0, 0.0, 2 * th]
        j["r_knee"] = j["r_hip"] - [0.0, 0.0, 2 * th_r]
        j["l_foot"] = j["l_knee"] - [0.0, 0.0, 2 * ca]
        j["r_foot"] = j["r_knee"] - [0.0, 0.0, 2 * ca_r]
        j["head_top"] = j["neck"] + [0.0, 0.0, 2 * H2]
        return j

    def points_zero(self) -> np.ndarray:
        """Returns the (23, 3) points in the torso frame at zero configuration."""
        j = self.joints_zero()
        c = {
            "torso_c": np.zeros(3),
            "head_c": j["neck"] + [0.0, 0.0, self.lam[1][2]],
        }
        for side in "lr":
            c[f"{side}_upper_arm_c"] = 0.5 * (j[f"{side}_shoulder"] + j[f"{side}_elbow"])
            c[f"{side}_lower_arm_c"] = 0.5 * (j[f"{side}_elbow"] + j[f"{side}_hand"])
            c[f"{side}_thigh_c"] = 0.5 * (j[f"{side}_hip"] + j[f"{side}_knee"])
            c[f"{side}_calf_c"] = 0.5 * (j[f"{side}_knee"] + j[f"{side}_foot"])
        c.update(j)
        return np.array([c[p] for p in POINT_NAMES])

    # -- serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict:
        """Returns a JSON-able dict; ``from_dict`` inverts it exactly."""
        return {
            "parts": {name: list(row) for name, row in zip(PART_NAMES, self.lam)},
            "d_shoulder": self.d_shoulder,
            "h_shoulder": self.h_shoulder,
            "d_hip": self.d_hip,
            "units": "metres (half-dimensions λ0 <= λ1 <= λ2)",
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "BodyModel":
        """Returns the BodyModel written by ``to_dict``."""
        parts = d["parts"]
        missing = [p for p in PART_NAMES if p not in parts]
        if missing:
            raise ValueError(f"body dict: missing parts {missing}")
        consts = {f.name: float(d[f.name]) for f in fields(cls) if f.name != "lam" and f.name in d}
        return cls(lam=tuple(tuple(float(v) for v in parts[p]) for p in PART_NAMES), **consts)


def angle_limits() -> tuple[np.ndarray, np.ndarray]:
    """Returns (lower, upper) angle limits in radians, (16,) each, in ANGLE_NAMES order."""
    lo = np.radians([a.range_deg[0] for a in AXES])
    hi = np.radians([a.range_deg[1] for a in AXES])
    return lo, hi


_LO, _HI = angle_limits()


def clamp_state(x: np.ndarray) -> np.ndarray:
    """Returns a copy of state x (23,) with unit quaternion (w >= 0) and angles in range.

    As in the paper, an angle that exceeds its interval is set to the interval limit.
    """
    x = np.array(x, dtype=float)
    q = x[Q]
    n = np.linalg.norm(q)
    q = q / n if n > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    x[Q] = q if q[0] >= 0 else -q
    x[ANGLES] = np.clip(x[ANGLES], _LO, _HI)
    return x


def zero_state(t: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Returns the (23,) state of the T pose with the torso centroid at t, torso frame = world."""
    x = np.zeros(N_STATE)
    x[T] = t
    x[Q.start] = 1.0
    return x


def axis_table_markdown() -> str:
    """Returns the axis table as Markdown (used by the README and `voxbench humanoid`)."""
    rows = ["| # | name | ω (torso frame) | q (joint) | range (deg) | proximal axis | moves |",
            "|---|---|---|---|---|---|---|"]
    for i, a in enumerate(AXES):
        rows.append(f"| {i} | `{a.name}` | ({a.omega[0]:+d}, {a.omega[1]:+d}, {a.omega[2]:+d}) | "
                    f"{a.joint} | {a.range_deg[0]:g} .. {a.range_deg[1]:g} | "
                    f"{a.parent or 'torso'} | {a.moves} |")
    return "\n".join(rows)
