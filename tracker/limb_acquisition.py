"""Model acquisition of the four limbs (paper section 4.1, Fig. 8 f-h): steps 4 and 5 of
``tracker.acquisition`` (whose docstring describes them), in a module of their own.

``find_limbs`` takes the four largest connected components of the voxels left by the head and
the torso (two limbs joined by torso flesh parted first, ``joined_limbs``); ``place_joints``
puts each shoulder / hip at the centroid of its border with the torso (moved onto the limb's
axis with ``joint_on_limb_axis``); ``fit_limb`` fits and grows the upper part from the joint
and finds the lower part in the rest. A ``Limb`` carries what the steps measured of it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from . import anthropometry as anth
from . import templates as tp
from .config import TrackerConfig
from .voxels import VoxelSet

if TYPE_CHECKING:       # the earlier steps' results, for the annotations only (no import cycle)
    from .acquisition import HeadFound, TorsoFit

__all__ = ["Limb", "find_limbs", "place_joints", "fit_limb", "BENT_DEG", "MIN_LIMB_VOXELS", "MIN_LIMB_FRACTION"]

BENT_DEG = 20.0
MIN_LIMB_VOXELS = 5
MIN_LIMB_FRACTION = 0.025


def _radius_band(pts: np.ndarray, anchor: np.ndarray, axis: np.ndarray, length: float,
                 max_r: float, average_when_few: bool = True) -> float | None:
    """Returns sqrt(2 · median d⊥²) (a solid cylinder's radius; the median, because the
    visual hull's ghost volume adds a tail of far voxels) of the points within max_r of the
    axis over the middle 0.2 .. 0.8 of the segment, at most max_r; when there are too few, the
    average radius max_r / WIDTH_CAP, or None without ``average_when_few``."""
    d = pts - anchor
    along = d @ axis
    perp2 = np.sum(d * d, axis=1) - along ** 2
    sel = (along >= 0.2 * length) & (along <= 0.8 * length) & (perp2 <= max_r * max_r)
    if sel.sum() < 3:
        return max_r / anth.WIDTH_CAP if average_when_few else None
    return min(float(np.sqrt(2.0 * np.median(perp2[sel]))), max_r)


def _joined(vs: VoxelSet, found: dict, torso_mask: np.ndarray, directions, r_u: float) -> bool:
    """Returns whether fewer than four limbs were found and one limb component borders the
    torso on both sides of its axis (its border spans more than the torso's half-width r_u
    along one of the lateral ``directions``): two limbs joined by flesh outside the torso mask."""
    limbs = found["arm"] + found["leg"]
    if len(limbs) >= 4:
        return False
    for L in limbs:
        lat = vs.pts[vs.touching(L.mask, torso_mask)] @ np.array(directions).T     # (B, D)
        if len(lat) and float((lat.max(axis=0) - lat.min(axis=0)).max()) > r_u:
            return True
    return False


@dataclass(eq=False)
class Limb:
    """One limb, filled by the steps in turn (module docstring, steps 4 and 5).

    kind : "arm" or "leg"; mask (M,) bool, its voxels; joint (3,) the shoulder / hip (the
    centroid of its border with the torso, ``place_joints`` may move it onto ``axis``);
    depth : the border centroid's distance below the neck along the torso axis (m);
    axis (3,) its voxels' principal axis, pointing away from the joint (``place_joints``);
    upper_axis, upper_length, elbow : the upper arm / thigh (unit, m, world point);
    lower_axis, lower_length : the lower arm / calf from the elbow / knee;
    upper_radius, lower_radius (m); side : "l" or "r" (``orient``).
    """

    kind: str
    mask: np.ndarray
    joint: np.ndarray
    depth: float
    axis: np.ndarray | None = None
    upper_axis: np.ndarray | None = None
    upper_length: float | None = None
    elbow: np.ndarray | None = None
    lower_axis: np.ndarray | None = None
    lower_length: float | None = None
    upper_radius: float | None = None
    lower_radius: float | None = None
    side: str | None = None


def _limb_components(vs: VoxelSet, head: HeadFound, torso: TorsoFit, torso_mask: np.ndarray) -> dict:
    """Returns {"arm": [Limb, ...], "leg": [...]}: the largest components of the voxels outside
    the head and torso_mask that border the torso, at most two of each kind (module docstring,
    step 4)."""
    pts = vs.pts
    t_g = torso.template
    axis, length = t_g.axis, t_g.length
    rem = ~head.mask & ~torso_mask
    comp, n = vs.components(rem)
    sizes = np.bincount(comp[rem], minlength=n + 1)
    found = {"arm": [], "leg": []}
    for k in np.argsort(-sizes):
        if k == 0 or sizes[k] < max(MIN_LIMB_VOXELS, MIN_LIMB_FRACTION * vs.M):
            continue
        m = comp == k
        border = vs.touching(m, torso_mask)
        if not border.any():
            continue
        joint = pts[border].mean(axis=0)
        depth = float((joint - head.neck) @ axis)
        kind = "arm" if depth < 0.5 * length else "leg"
        if found[kind]:
            # the second arm / leg is on the other side of the torso axis
            d = joint - found[kind][0].joint
            if np.linalg.norm(d - (d @ axis) * axis) < 0.6 * t_g.r_u:
                continue
        if len(found[kind]) < 2:
            found[kind].append(Limb(kind=kind, mask=m, joint=joint, depth=depth))
    return found


def find_limbs(vs: VoxelSet, head: HeadFound, torso: TorsoFit,
               switches: TrackerConfig) -> tuple[list[Limb], np.ndarray]:
    """Returns (limbs, torso mask) of step 4: the arms then the legs (``Limb`` with kind, mask,
    joint at the border centroid and depth), and the torso's voxels after any extension or
    join."""
    s = vs.voxel_size
    t_g, rest = torso.template, torso.rest
    rp = vs.pts[rest]
    torso_mask = torso.mask
    # a limb is found where a component borders the torso, an arm on the upper half of the
    # torso, a leg on the lower half, the two largest of each. Where the grown torso stops just
    # short of the crotch the legs are still joined below it (one lower component); the torso
    # is then extended slab by slab (its own cross-section) until the legs part (the paper:
    # "the growing will stop at the place where legs part"), up to 1.4 times the average torso
    # length.
    found = _limb_components(vs, head, torso, torso_mask)
    extra = 0.0
    while len(found["leg"]) < 2 and t_g.length + extra < 1.4 * 2 * torso.lam_avg[2]:
        extra += s
        t_ext = tp.Template(t_g.anchor, t_g.axis, t_g.u, t_g.length + extra, t_g.r_u, t_g.r_v)
        m_ext = np.zeros(vs.M, bool)
        m_ext[rest[tp.inside(rp, t_ext)]] = True
        f2 = _limb_components(vs, head, torso, m_ext)
        if len(f2["leg"]) == 2:
            torso_mask, found = m_ext, f2
    # Two limbs can stay joined through torso flesh the grown template left outside: its front
    # and back where the hull is deeper than the template's width cap (seen on the acquisition
    # pose 0.6 m off the volume's centre: the hull's ghost volume added 5 cm in front of and
    # behind the chest, the two arms and that shell made one component and the second arm was
    # never found). A component whose border with the torso reaches across the torso's axis is
    # such a join. Limbs leave the torso sideways (arms at the shoulders, legs below), so the
    # remaining voxels in front of and behind the torso, between its sides (|lateral| <= its
    # half-width) and along its length, are given to the torso, and the limbs found again.
    # Where the hull's ghost volume makes the torso deeper than wide, the template's wide axis
    # u is its depth and the join runs along its sides instead: the slab across u would then
    # swallow the arms, the slab across v parts the limbs. Both are tried; the one that finds
    # more limbs is kept.
    n_found = len(found["arm"]) + len(found["leg"])
    if switches.joined_limbs and _joined(vs, found, torso_mask, (t_g.u, t_g.v), t_g.r_u):
        d = rp - t_g.anchor
        along = d @ t_g.axis
        best = None
        for lateral_dir in (t_g.u, t_g.v):
            slab = (along >= 0) & (along <= t_g.length + extra) & (np.abs(d @ lateral_dir) <= t_g.r_u)
            m_w = torso_mask.copy()
            m_w[rest[slab]] = True
            f2 = _limb_components(vs, head, torso, m_w)
            n2 = len(f2["arm"]) + len(f2["leg"])
            if n2 > n_found and (best is None or n2 > best[0]):
                best = (n2, m_w, f2)
        if best is not None:
            _, torso_mask, found = best
    if extra > 0.0 and len(found["leg"]) == 2 and switches.legs_from_torso_end:
        extension = torso_mask & ((vs.pts - t_g.anchor) @ t_g.axis > t_g.length)
        torso_mask = torso_mask & ~extension
        found["leg"] = _legs_from_torso_end(vs, found["leg"], extension, torso_mask, head.neck, t_g.axis)
    return found["arm"] + found["leg"], torso_mask


def _legs_from_torso_end(vs: VoxelSet, legs: list[Limb], extension: np.ndarray, torso_mask: np.ndarray,
                         neck: np.ndarray, axis: np.ndarray) -> list[Limb]:
    """Returns the two legs found below a torso extended past its grown length to part them,
    each with its side of the extension's voxels (beyond the paper, switch
    ``legs_from_torso_end``) and its joint at its border with the grown torso.

    The extension is the crotch the visual hull fills between the thighs (legs apart, the gap
    between the inner thighs seen by few views): the legs part only 0.2 m below the hips, and
    the border centroid there put both hips 200-230 mm low on paper.toml's first frames of
    standing-with-legs-apart poses, while the model's torso keeps its grown length; the
    acquisition's fit of that model to those hips moved the whole body ~150 mm down (head
    included; the next frame's head was then measured 190 mm off). The extension's voxels are
    split between the legs by the plane midway between their border centroids, across the line
    joining them."""
    d = legs[0].joint - legs[1].joint
    d = d - (d @ axis) * axis
    if np.linalg.norm(d) < 1e-9:
        return legs
    d /= np.linalg.norm(d)
    mid = 0.5 * (legs[0].joint + legs[1].joint)
    side = (vs.pts - mid) @ d > 0.0
    out = []
    for L, own in zip(legs, (side, ~side)):
        m = L.mask | (extension & own)
        border = vs.touching(m, torso_mask)
        if not border.any():
            out.append(L)
            continue
        joint = vs.pts[border].mean(axis=0)
        out.append(replace(L, mask=m, joint=joint, depth=float((joint - neck) @ axis)))
    return out


def place_joints(vs: VoxelSet, limbs: list[Limb], switches: TrackerConfig) -> list[Limb]:
    """Returns the limbs with their principal axis (pointing away from the joint) and, with
    the ``joint_on_limb_axis`` switch, the joint moved onto that axis line (step 4)."""
    out = []
    for L in limbs:
        lp = vs.pts[L.mask]
        # the limb's principal axis, pointing away from the joint (the centroid of the voxels
        # is pulled toward the shoulder or the pelvis by the flesh the torso left over)
        dl = lp - lp.mean(axis=0)
        a = np.linalg.eigh(dl.T @ dl)[1][:, -1]
        if a @ (lp.mean(axis=0) - L.joint) < 0:
            a = -a
        # the border centroid lies at the torso template's edge, off the limb's axis (at the
        # shoulder by up to the shoulder's flesh); the template is anchored at its projection
        # on the limb's principal axis line, which is also the joint measurement
        c_l = lp.mean(axis=0)
        joint = c_l + ((L.joint - c_l) @ a) * a if switches.joint_on_limb_axis else L.joint
        out.append(replace(L, joint=joint, axis=a))
    return out


def _lower_part(vs: VoxelSet, li: np.ndarray, in_up: np.ndarray, joint: np.ndarray, tu: tp.Template,
                f_low: float, f_extra: float) -> tuple[np.ndarray, float] | None:
    """Returns (axis, length) of the lower part: the component of the limb's voxels outside
    the upper template nearest its far end (not a sleeve around it), its extent scaled to
    exclude the hand / foot; None when there is none near enough."""
    s = vs.voxel_size
    pts = vs.pts
    rest_l = np.zeros(vs.M, bool)
    rest_l[li[~in_up]] = True
    if rest_l.sum() < MIN_LIMB_VOXELS:
        return None
    c2, n2 = vs.components(rest_l)
    best, best_d = None, np.inf
    for k2 in range(1, n2 + 1):
        mm = c2 == k2
        if mm.sum() < 3:
            continue
        # flesh left around the upper part (a sleeve: its centroid inside the upper
        # template's cylinder, seen when a straight thigh's template grew past the
        # knee) is no lower part: its direction from the joint's end points back up
        cm = pts[mm].mean(axis=0) - joint
        a_cm = float(cm @ tu.axis)
        if 0.0 <= a_cm <= tu.length and np.linalg.norm(cm - a_cm * tu.axis) <= tu.r_u:
            continue
        dmin = float(np.min(np.linalg.norm(pts[mm] - tu.end, axis=1)))
        if dmin < best_d:
            best, best_d = mm, dmin
    if best is None or best_d > 3 * s + tu.r_u:
        return None
    bp = pts[best]
    al = bp.mean(axis=0) - tu.end
    al /= max(np.linalg.norm(al), 1e-9)
    extent = float(np.max((bp - tu.end) @ al)) + 0.5 * s
    return al, extent * f_low / (f_low + f_extra)


def fit_limb(vs: VoxelSet, limb: Limb, stature: float) -> Limb:
    """Returns the limb with its upper and lower parts fitted and their radii (step 5); limb
    has its joint and axis (``place_joints``)."""
    s = vs.voxel_size
    kind = limb.kind
    up_key, low_key = ("upper_arm", "lower_arm") if kind == "arm" else ("thigh", "calf")
    lp = vs.pts[limb.mask]
    li = np.flatnonzero(limb.mask)
    joint, a = limb.joint, limb.axis
    r_avg = anth.RADIUS_FRACTION[up_key] * stature
    l_avg = anth.LENGTH_FRACTION[up_key] * stature
    t0 = tp.Template(joint, a, tp.perpendicular(a), 0.3 * l_avg, s, s)
    tu, in_up = tp.grow(lp, t0, s, elliptic=False, max_length=1.6 * l_avg,
                        length_fill=tp.GROW_FILL_LIMB_LENGTH, skip=0.4 * l_avg)
    f_up, f_low = anth.LENGTH_FRACTION[up_key], anth.LENGTH_FRACTION[low_key]
    f_extra = anth.HAND_LENGTH_FRACTION if kind == "arm" else anth.ANKLE_HEIGHT_FRACTION
    up_len, up_axis = tu.length, tu.axis
    low = _lower_part(vs, li, in_up, joint, tu, f_low, f_extra)
    total = float(np.max(np.linalg.norm(lp - joint, axis=1))) + 0.5 * s
    if low is None or float(up_axis @ low[0]) > np.cos(np.radians(BENT_DEG)):
        # a straight limb shows no border between its parts (paper 4.2): its total length
        # (to the fingertips / sole) is split in the table's proportions
        up_len = total * f_up / (f_up + f_low + f_extra)
        low = (up_axis, total * f_low / (f_up + f_low + f_extra))
    elbow = joint + up_len * up_axis
    r_low = anth.RADIUS_FRACTION[low_key] * stature
    return replace(limb, upper_axis=up_axis, upper_length=up_len, elbow=elbow, lower_axis=low[0],
                   lower_length=low[1],
                   upper_radius=_radius_band(lp, joint, up_axis, up_len, anth.WIDTH_CAP * r_avg),
                   lower_radius=_radius_band(lp, elbow, low[0], low[1], anth.WIDTH_CAP * r_low))
