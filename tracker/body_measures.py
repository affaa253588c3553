"""Body dimensions measured on one labeled frame: the length network's measurements and the
widths (``tracker.tracker`` feeds them to the network and the body; its module docstring says
when and why).

* ``measure_lengths``: the paper's network's, a bent limb's upper and lower extents;
* ``length_measurements``: the learning network's (beyond the paper, ``length_error_model``),
  each with its error model, and with ``joints_only`` the bent knees' thighs
  (``bend_joint_lengths``, ``bent_joint``);
* ``measure_widths``, ``widths_of``, ``with_widths``: the torso half-width and the limb radii
  (``width_refinement``), the head's radius and half-length (``head_refinement``).
"""

from __future__ import annotations

import numpy as np

from . import anthropometry as anth
from .acquisition import BENT_DEG, _half_width, head_dimensions
from .bayes_net import Measurement
from .body import PART_INDEX, POINT_INDEX, BodyModel
from .geometry import part_frames
from .labeling import LIMBS, FrameLabels, _second_moments
from .limb_acquisition import _radius_band
from .voxels import VoxelSet

__all__ = ["ARM_FOLD_DEG", "BEND_JOINT_DEG", "FOLD_DEG", "HEAD_WIDTH_KEYS", "LIMB_WIDTH_KEYS", "bent_joint",
           "length_measurements", "measure_head", "measure_lengths", "measure_widths", "widths_of", "with_widths"]


def measure_lengths(vs: VoxelSet, fl: FrameLabels, body: BodyModel) -> dict[str, float | None]:
    """Returns the paper's network's measurements of this frame (by hidden name, None where no
    limb measured it): each bent limb's upper and lower lengths (``_bent_limb_extents``), left
    and right averaged."""
    acc: dict[str, list[float]] = {"UpperArm": [], "LowerArm": [], "Thigh": [], "Calf": []}
    cos_bent = np.cos(np.radians(BENT_DEG))
    for limb in LIMBS:
        fit = fl.limb_fit.get(limb)
        if fit is None or fit[3] is None or float(fit[1] @ fit[3]) > cos_bent:
            continue
        L_up, ext = _bent_limb_extents(vs, fl, body, limb)
        if ext is None or L_up <= 0.0:
            continue
        nu, nl = ("UpperArm", "LowerArm") if "arm" in limb else ("Thigh", "Calf")
        f, extra = _lower_fractions(limb)
        acc[nu].append(L_up)
        acc[nl].append(ext * f / (f + extra))
    return {k: (float(np.mean(v)) if v else None) for k, v in acc.items()}


def length_measurements(vs: VoxelSet, fl: FrameLabels, body: BodyModel, height_m: float | None,
                        joints_only: bool = False, arms: bool = False) -> list[Measurement]:
    """Returns this frame's length measurements for the learning network (beyond the
    paper, ``length_error_model``), each side separately.

    A bent limb (lower axis more than ``BENT_DEG`` from the upper) gives its upper and
    lower lengths as the paper's measurement does (``measure_lengths``); a straight one
    gives its total extent along the fitted upper axis from the shoulder / hip to the
    farthest limb voxel + half a voxel (the fingertips, the sole: leaf ``ArmM`` /
    ``LegM``). Error model (``Measurement``), from what the voxels resolve: per frame one
    voxel size s (each end is found to within a voxel: quantisation and the labeled
    border); persistent half a voxel (the hull stands proud of the body by about that at
    the ends) and, for a length that includes a hand or foot the model does not have, the
    between-person spread of that hand / ankle height (``anthropometry.LENGTH_CV``).

    ``joints_only`` (``bend_joint_lengths``, beyond the paper, once the lengths have settled):
    a bent leg gives its thigh's length alone, from the knee ``bent_joint`` finds (none
    where it finds none); a straight leg nothing, and the arms nothing unless ``arms``
    (``bend_joint_arms``): then an arm bent by ``BEND_JOINT_DEG`` to ``ARM_FOLD_DEG`` gives its
    upper arm's length, from the elbow ``bent_joint`` finds.
    """
    s = vs.voxel_size
    H = height_m / (1.0 - anth.LENGTH_FRACTION["head"]) if height_m else anth.REFERENCE_STATURE_M
    cos_bent = np.cos(np.radians(BENT_DEG))
    out: list[Measurement] = []
    for limb in LIMBS:
        fit = fl.limb_fit.get(limb)
        if fit is None:
            continue
        anchor, a_up, _elbow, a_low = fit
        arm = "arm" in limb
        f, extra = _lower_fractions(limb)
        extra_sd = anth.LENGTH_CV * extra * H
        pts = vs.pts[fl.limb_masks[limb]]
        if len(pts) < 3:
            continue
        straight = a_low is None or float(a_up @ a_low) > cos_bent
        if joints_only:
            if arm and not arms:
                continue
            L_up = 0.0 if straight else _bent_joint_length(pts, fit, body, limb, s,
                                                           max_deg=ARM_FOLD_DEG if arm else FOLD_DEG)
            if L_up > 0.0:
                out.append(Measurement("UAM" if arm else "ThM", L_up, s, 0.5 * s))
            continue
        if straight:
            ext = float(np.max((pts - anchor) @ a_up)) + 0.5 * s
            out.append(Measurement("ArmM" if arm else "LegM", ext, s, float(np.hypot(0.5 * s, extra_sd))))
            continue
        L_up, ext = _bent_limb_extents(vs, fl, body, limb)
        if L_up > 0.0:
            out.append(Measurement("UAM" if arm else "ThM", L_up, s, 0.5 * s))
        if ext is not None:
            scale = f / (f + extra)
            out.append(Measurement("LAM" if arm else "CM", ext * scale, s * scale,
                                   float(np.hypot(0.5 * s, extra_sd) * scale)))
    return out


def measure_widths(vs: VoxelSet, fl: FrameLabels, body: BodyModel, height_m: float, x: np.ndarray) -> dict:
    """Returns this frame's widths as acquisition measures them (``acquisition.fit_torso``,
    ``limb_acquisition.fit_limb``): the torso's half-width (the run of occupied voxels
    across its middle along the tracked torso's width axis, the arms' voxels left out: arms
    hang against the torso while tracking; its depth is left as acquired: the run along
    the depth reached into the hull's ghost volume in front of and behind a walker, +15 to
    +38 % on held-out walks against the acquisition's +2 to +27 %) and each limb
    part's radius (the band of its limb's voxels about the fitted axis), left and right
    averaged; a width the frame does not show is None."""
    b = body
    stature = height_m + b.length("head")
    out: dict = dict.fromkeys(("torso", *LIMB_WIDTH_KEYS))
    R, c, _ = part_frames(b, x)
    i = PART_INDEX["torso"]
    occ = vs.grid.occupancy.copy()
    arm = np.isin(fl.labels, [PART_INDEX[p] for p in ("l_upper_arm", "r_upper_arm", "l_lower_arm", "r_lower_arm")])
    occ[tuple(vs.idx[arm].T)] = False
    w = _half_width(vs, c[i], R[i][:, 2], R[i][:, 1], occ)
    if 0.0 < w <= anth.WIDTH_CAP * (anth.TORSO_HALF_FRACTION[1] * stature):
        out["torso"] = w
    radii: dict[str, list[float]] = {key: [] for key in LIMB_WIDTH_KEYS}
    for limb, (up, low, *_j) in LIMBS.items():
        if limb not in fl.limb_fit:
            continue
        anchor, a_up, elbow, a_low = fl.limb_fit[limb]
        pts = vs.pts[fl.limb_masks[limb]]
        for part, origin, a in ((up, anchor, a_up), (low, elbow, a_low)):
            if a is None or origin is None:
                continue
            key = part[2:]
            r = _radius_band(pts, origin, a, b.length(part),
                             anth.WIDTH_CAP * anth.RADIUS_FRACTION[key] * stature, average_when_few=False)
            if r is not None:
                radii[key].append(r)
    for key, vals in radii.items():
        out[key] = float(np.mean(vals)) if vals else None
    return out


#: the limb parts whose radius ``Tracker._refine_widths`` refines (each side's the same)
LIMB_WIDTH_KEYS = ("upper_arm", "lower_arm", "thigh", "calf")
#: the head's dimensions ``Tracker._refine_widths`` refines with ``head_refinement``: λH0, λH2
HEAD_WIDTH_KEYS = ("head_radius", "head_half_length")


def measure_head(vs: VoxelSet, fl: FrameLabels, head_min_diameter: float,
                 head_max_diameter: float) -> dict:
    """Returns this frame's head radius λH0 and half-length λH2 (``HEAD_WIDTH_KEYS``) as
    acquisition measures them (``acquisition.head_dimensions``: the cross-section profile along
    neck -> centre), from the labeling's measured head centre and neck;
    None where the frame does not show them (no head or neck measured, no profile, or a
    half-length outside a quarter of the smallest to three quarters of the largest head
    diameter, acquisition's bounds)."""
    out: dict = dict.fromkeys(HEAD_WIDTH_KEYS)
    hc, nk = POINT_INDEX["head_c"], POINT_INDEX["neck"]
    if not (fl.head_found and fl.measured[hc] and fl.measured[nk]):
        return out
    dims = head_dimensions(vs, fl.points[hc], fl.points[nk], head_min_diameter, head_max_diameter)
    if dims is not None:
        out["head_radius"], out["head_half_length"] = dims
    return out


def widths_of(body: BodyModel) -> dict:
    """Returns the widths ``_refine_widths`` refines, as the body has them: the torso's
    half-width λ1, each limb part's radius (the left one: acquisition makes them symmetric),
    and the head's radius λH0 and half-length λH2."""
    out = {"torso": float(body.half("torso")[1])}
    for key in LIMB_WIDTH_KEYS:
        out[key] = float(body.half(f"l_{key}")[0])
    lamH = body.half("head")
    out["head_radius"], out["head_half_length"] = float(lamH[0]), float(lamH[2])
    return out


def with_widths(body: BodyModel, widths: dict) -> BodyModel:
    """Returns the body with those of ``widths_of``'s widths that ``widths`` holds (a key left
    out or None keeps the body's); lengths kept, a limb's radius at most half its length and
    the head's radius at most its half-length (as acquisition makes them)."""
    if widths.get("torso") is not None:
        lamT = body.half("torso")
        w = min(max(widths["torso"], lamT[0]), lamT[2])
        body = body.with_half("torso", (lamT[0], w, lamT[2]))
    for key in LIMB_WIDTH_KEYS:
        if widths.get(key) is None:
            continue
        for side in "lr":
            h = body.half(f"{side}_{key}")[2]
            r = min(widths[key], h)
            body = body.with_half(f"{side}_{key}", (r, r, h))
    lamH = body.half("head")
    H0 = lamH[0] if widths.get("head_radius") is None else widths["head_radius"]
    H2 = lamH[2] if widths.get("head_half_length") is None else widths["head_half_length"]
    if (H0, H2) != (lamH[0], lamH[2]):
        body = body.with_half("head", (min(H0, H2), min(H0, H2), H2))
    return body


def _lower_fractions(limb: str) -> tuple[float, float]:
    """Returns (the lower part's length, the hand or ankle height beyond it) as fractions of
    stature (``anthropometry``): a lower extent reaches the fingertips or the sole."""
    if "arm" in limb:
        return anth.LENGTH_FRACTION["lower_arm"], anth.HAND_LENGTH_FRACTION
    return anth.LENGTH_FRACTION["calf"], anth.ANKLE_HEIGHT_FRACTION


def _bent_limb_extents(vs: VoxelSet, fl: FrameLabels, body: BodyModel, limb: str) -> tuple[float, float | None]:
    """Returns (the upper part's slab extent along its fitted axis from the shoulder / hip, 0
    when none; the lower part's voxels' extent along its axis from the elbow / knee + half a
    voxel, hand or foot included, None with fewer than 3 of them) of a bent limb whose fit is
    in ``fl.limb_fit`` (the measurement of ``tracker.tracker``'s docstring, shared by the paper's network
    and the learning one)."""
    up, low, *_j = LIMBS[limb]
    anchor, a_up, elbow, a_low = fl.limb_fit[limb]
    s = vs.voxel_size
    pts = vs.pts[fl.limb_masks[limb]]
    L_up = _slab_extent(pts, anchor, a_up, max(body.lam_array[PART_INDEX[up]][0], s), s)
    lower = vs.pts[fl.labels == PART_INDEX[low]]
    if len(lower) < 3:
        return L_up, None
    return L_up, float(np.max((lower - elbow) @ a_low)) + 0.5 * s


#: the least angle (deg) between a bent limb's two lines at which ``bent_joint`` places a joint,
#: and the largest bend (deg) it accepts (a limb folded further lies along itself)
BEND_JOINT_DEG = 40.0
FOLD_DEG = 110.0
#: the largest elbow bend (deg) at which an arm's upper length is measured (``bend_joint_arms``):
#: past about 60° the joint finder's error grows beyond half a voxel on the test capsules
#: (tests/test_bend_joint.py: 6-34 mm at 60°, 14-21 at 75°, 20 at 90°), and a forearm folding
#: toward the upper arm brings its voxels into the upper arm's window (measured with 110°, the
#: legs' bound: the folded-elbow posture's upper arms 6 -> 10 % long, its held elbow 9.4 -> 11.2°;
#: with 90° 10.4°, 75° 9.7°, 60° 9.7°)
ARM_FOLD_DEG = 60.0


def bent_joint(pts: np.ndarray, anchor: np.ndarray, joint: np.ndarray, a_low: np.ndarray, r_up: float,
                r_low: float, L_low: float, s: float, rounds: int = 3,
                min_deg: float = BEND_JOINT_DEG,
                max_deg: float = FOLD_DEG) -> tuple[np.ndarray, np.ndarray] | None:
    """Returns (the middle joint (3,), the lower part's axis (3,)) of a bent limb whose voxels
    are pts (N, 3), None where the voxels do not determine it.

    The joint is where the lines through the middles of the two parts meet: the upper part's
    voxels from one radius past the shoulder / hip to one radius short of the joint, the lower
    part's from one radius past it to 0.7 of its length (no hand or foot), each within 1.5 radii
    + a voxel of its axis, a line by principal axis each; from the labeling's joint and lower
    axis, ``rounds`` times. A joint's neighbourhood is left out because the hull fills the bend's
    inside there (one polyline fitted to every voxel put a walker's thigh 5-12 % short at 20-60°
    of knee flexion; the two middles' lines, from the labeling's joint: the knee 13 mm from the
    true one, the thigh 2.5 % short from the model's hip and 0.5 % from the true one, medians
    of 690 limb-frames bent 40° or more in paper.toml's 15 walks, 8 % of them without a joint).
    None when a part has fewer than 4 such voxels, or the lines are less than ``min_deg``
    apart (their meeting point is ill-conditioned) or pass more than a radius apart, or the
    limb is bent by more than ``max_deg``."""
    k, d2 = np.asarray(joint, float), np.asarray(a_low, float)
    cos_bent = np.cos(np.radians(min_deg))
    cos_fold = np.cos(np.radians(max_deg))
    for _ in range(rounds):
        Lu = float(np.linalg.norm(k - anchor))
        if Lu <= 2.0 * r_up:
            return None
        d1 = (k - anchor) / Lu
        up = _near_axis(pts, anchor, d1, r_up, Lu - r_up, 1.5 * r_up + s)
        low = _near_axis(pts, k, d2, r_low, 0.7 * L_low, 1.5 * r_low + s)
        if len(up) < 4 or len(low) < 4:
            return None
        (c1, d1), (c2, d2) = _principal_line(up), _principal_line(low)
        if abs(float(d1 @ d2)) > cos_bent:
            return None
        k, gap = _closest_point(c1, d1, c2, d2)
        if gap > max(r_up, r_low):
            return None
        if float(d2 @ (c2 - k)) < 0.0:
            d2 = -d2
        if float(d1 @ (c1 - anchor)) < 0.0:
            d1 = -d1
        if float(d1 @ d2) < cos_fold:
            return None                 # folded back: the two parts' voxels lie side by side
    return k, d2


def _near_axis(pts: np.ndarray, origin: np.ndarray, axis: np.ndarray, t0: float, t1: float,
               radius: float) -> np.ndarray:
    """Returns the points whose projection on the axis from origin lies in (t0, t1) and that lie
    within radius of it."""
    d = pts - origin
    t = d @ axis
    perp = np.linalg.norm(d - t[:, None] * axis, axis=1)
    return pts[(t > t0) & (t < t1) & (perp < radius)]


def _principal_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (centroid, unit direction): the points' principal axis."""
    c = pts.mean(axis=0)
    return c, _second_moments(pts - c)[1][:, 2]


def _closest_point(c1: np.ndarray, d1: np.ndarray, c2: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, float]:
    """Returns (the midpoint of the closest points of the lines c1 + s d1 and c2 + t d2 (unit,
    not parallel), their distance)."""
    w = c1 - c2
    b, d, e = float(d1 @ d2), float(d1 @ w), float(d2 @ w)
    den = 1.0 - b * b
    p1 = c1 + (b * e - d) / den * d1
    p2 = c2 + (e - b * d) / den * d2
    return 0.5 * (p1 + p2), float(np.linalg.norm(p1 - p2))


def _bent_joint_length(pts: np.ndarray, fit: tuple, body: BodyModel, limb: str, s: float,
                       max_deg: float = FOLD_DEG) -> float:
    """Returns a bent limb's upper length: the shoulder / hip to the joint ``bent_joint`` finds,
    0 when it finds none (beyond the paper, ``bend_joint_lengths``); pts (N, 3): the limb's
    voxels, fit: its ``FrameLabels.limb_fit``."""
    up, low, *_j = LIMBS[limb]
    anchor, _a_up, elbow, a_low = fit
    lam = body.lam_array
    found = bent_joint(pts, anchor, elbow, a_low, max(lam[PART_INDEX[up]][0], s),
                        max(lam[PART_INDEX[low]][0], s), 2.0 * lam[PART_INDEX[low]][2], s, max_deg=max_deg)
    return 0.0 if found is None else float(np.linalg.norm(found[0] - anchor))


def _slab_extent(pts: np.ndarray, anchor: np.ndarray, axis: np.ndarray, radius: float, s: float,
                 fill: float = 0.5) -> float:
    """Returns the length from anchor along axis over which slabs of a radius-``radius`` cylinder
    stay at least ``fill`` occupied (pts: the candidate voxel centres)."""
    d = pts - anchor
    along = d @ axis
    perp2 = np.sum(d * d, axis=1) - along ** 2
    near = along[(perp2 <= radius * radius) & (along >= 0)]
    expected = np.pi * radius * radius * s / s ** 3
    counts = np.bincount((near / s).astype(int)) if near.size else np.zeros(0, int)
    n = 0
    while n < len(counts) and counts[n] >= fill * expected:
        n += 1
    return float(n * s)
