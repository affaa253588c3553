"""Model acquisition in the first frame (paper section 4.1, Figs. 7 and 8).

Steps, as the paper orders them. Five additions beyond the paper have their own switches
(``TrackerConfig``; off in the ``paper`` profile): ``head_profile`` (step 1), ``torso_width_run``
(step 3), ``joined_limbs`` and ``joint_on_limb_axis`` (step 4), and ``head_centre_cuts``
(``tracker.head``). The rest is the paper or a choice where it is silent: the upright head
search, the stature, the extension of the torso until the legs part (the paper's "growth will
stop at the place where legs part"), telling arms from legs and left from right, the sleeve
test for the lower part, the straight-limb split and the radii band, and the iterated EKF fit
of step 6 (the paper's "adjusted to the data using the EKF", from a zero-angle start).

1. **Head**: the spherical crust over the whole volume (``tracker.head``), r_in / r_out half the
   smallest / largest head diameter expected (``TrackerConfig.head_min/max_diameter_m``),
   near-ties between head-like candidates broken by height (world z up, ``tracker.head``).
   Measured head dimensions (not refined later, paper 4.2): beyond the paper (switch
   ``head_profile``), half-length λH2 and radius λH0 from the head's cross-section profile along neck → centre (``head.head_profile``: a
   parabola through the slab counts down to the narrowest slab, whose roots are the head
   ellipsoid's ends and whose vertex is its widest section), else (no such profile, or a
   length outside a quarter of the smallest to three quarters of the largest head diameter)
   (and with the switch off) half the extent of the head voxels from the neck (+ half a voxel) and the radius from their
   spread about that axis, sqrt(5/2 · mean d⊥²) (a solid ellipsoid of radius a has
   mean d⊥² = 2a²/5).
2. **Stature**: the extent of all voxels along the body's up direction (neck → head, after the
   torso fit) plus one voxel. It sizes the average templates (``anthropometry.average_body``)
   and gives the network's Height = stature - head length.
3. **Torso**: the average torso template (round, radius λT1) anchored at the neck, aimed through
   the centroid of the non-head voxels and fitted; then replaced by a small template (a quarter
   of the average dimensions) and grown (``templates.grow``, elliptic). Measured λT0, λT1 are
   the grown half-axes, λT2 half the grown length, except the half-width: a cylinder grown inside
   a body that narrows toward both ends stops where the band's fill drops, well inside the
   widest section (measured at 25 mm: 139 mm on a 166 mm torso, which put the shoulders, at
   ±d_shoulder·λT1, 37 mm too far in). Beyond the paper (switch ``torso_width_run``): λT1 is the lateral extent of the run of occupied voxels
   from the axis at the torso's middle (``_half_width``: median of both sides and three slabs;
   sampled every s/4, + s/4: the last occupied sample lies on average a quarter voxel inside
   the surface) when that is wider than the grown template and within the width cap (an arm
   resting against the torso continues the run, hits the cap, and the grown width is kept).
4. **Limbs**: the largest 26-connected components of the remaining voxels that touch the
   torso: on its upper half the two largest are the arms, on its lower half the two largest the
   legs (with the torso extended down until the legs part when only one is found below, up to
   1.4 times the average torso's length: growth can stop early where the waist narrows); the
   second of a pair must border the torso at least 0.6 of the torso's half-width away from the
   first, across the torso's axis (else it is a piece of the same side's flesh). When fewer
   than four are found and one component's border with the torso reaches across the torso's
   axis (beyond the paper, switch ``joined_limbs``), two limbs are joined by torso flesh outside the template (the hull's ghost volume in
   front of and behind the chest, beyond the width cap): the remaining voxels between the
   torso's sides (a slab across one cross-section axis, the wide one or the other, whichever
   parts more limbs: the hull's torso can come out deeper than wide) go to the torso and the
   limbs are found again (``_joined``).
   Shoulders and hips are the centroids of each component's voxels that touch the torso (a
   component that does not touch the torso is no limb, nor is one with fewer than
   ``MIN_LIMB_FRACTION`` = 2.5 % of the voxels: pieces of shoulder or hip flesh, noise; a
   forearm with its hand is about 3 % of a body's volume, a whole arm 6-7 %). Beyond the paper
   (switch ``joint_on_limb_axis``), the joint is then moved onto the limb component's
   principal axis line (its projection there): the border lies at the torso template's edge,
   off the limb's axis. Left and right need the person's facing direction, which the
   torso's symmetric cross-section cannot give: left-right is the line through the shoulders
   (else the hips, else the torso's wider cross-section axis), and the sign of forward comes
   from the feet (each leg's voxels within an ankle height of its lowest lie forward of those
   of the shin above, as a foot does); with no usable feet, from the knees
   (a bent knee points forward); failing both, the torso's depth axis with an arbitrary sign
   (documented fallback; the EKF and tracking then carry on, mirrored).
5. **Upper arms / thighs**: a small round template (radius one voxel) anchored at the joint,
   started along the limb component's principal axis, fitted and grown; the voxels nearer the
   joint than 0.4 of the average part length do not steer its axis (``templates.fit``, skip:
   the flesh of the shoulder girdle or pelvis the torso left over would turn it);
   **lower arms / calves**: the connected component of the rest of the limb nearest the upper
   part's far end, unless its centroid lies inside the upper template's cylinder (a sleeve of
   flesh the upper template left around itself, not the part beyond it). Its length is its extent from the elbow / knee; the extent includes the hand
   or the foot below the ankle, which the model does not have, so it is scaled by
   forearm / (forearm + hand) and calf / (calf + ankle height) of ``anthropometry`` (Winter).
   When no lower part is found or it continues the upper part's axis within ``BENT_DEG`` = 20°,
   the limb is straight and shows no border between its parts (paper 4.2): its total length
   (farthest voxel from the joint, i.e. to the fingertips / sole) is split in the table's
   proportions upper : lower : hand-or-ankle. The network then refines these lengths.
   Radii: sqrt(2 · mean d⊥²) (a solid cylinder's) of the limb voxels within twice the average
   radius of the axis over the middle 0.2 .. 0.8 of the part: growth by whole voxels is too
   coarse for a limb's radius.
   Both sides get the mean of the left and right dimensions (the body is symmetric).
6. **EKF fit**: from the measured torso frame with zero angles, the iterated EKF update with a
   broad prior fits the model to the 23 measured points; the angles are clamped after each
   of ``FIT_ROUNDS`` rounds, so the posture is kinematically valid (Fig. 8j).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import anthropometry as anth
from . import templates as tp
from .body import N_STATE, PART_INDEX, PART_NAMES, POINT_INDEX, POINT_NAMES, Q, T, BodyModel
from .config import TrackerConfig
from .ekf import EKF
from .head import UP, find_head, head_profile
from .rotations import frame_from_axes, matrix_to_quat
from .voxels import VoxelSet

__all__ = ["Acquired", "acquire", "FIT_ROUNDS", "BENT_DEG"]

FIT_ROUNDS = 6
BENT_DEG = 20.0
MIN_LIMB_VOXELS = 5
MIN_LIMB_FRACTION = 0.025


@dataclass(frozen=True)
class Acquired:
    """The first frame's model: body, fitted state x (23,), covariance P, measured points and
    lengths (hidden-node names of the network, m), and the network's Height (m)."""

    body: BodyModel
    x: np.ndarray
    P: np.ndarray
    points: np.ndarray
    measured: np.ndarray
    lengths: dict
    height_m: float
    stature_m: float


def _radius_band(pts: np.ndarray, anchor: np.ndarray, axis: np.ndarray, length: float,
                 max_r: float) -> float:
    """Returns sqrt(2 · median d⊥²) (a solid cylinder's radius; the median, because the
    visual hull's ghost volume adds a tail of far voxels) of the points within max_r of the
    axis over the middle 0.2 .. 0.8 of the segment, at most max_r; the average radius
    max_r / WIDTH_CAP when there are too few."""
    d = pts - anchor
    along = d @ axis
    perp2 = np.sum(d * d, axis=1) - along ** 2
    sel = (along >= 0.2 * length) & (along <= 0.8 * length) & (perp2 <= max_r * max_r)
    if sel.sum() < 3:
        return max_r / anth.WIDTH_CAP
    return min(float(np.sqrt(2.0 * np.median(perp2[sel]))), max_r)


def _half_width(vs: VoxelSet, centre: np.ndarray, axis: np.ndarray, u: np.ndarray) -> float:
    """Returns the torso's half-width along u at its middle: the median over both sides and
    three slabs (centre, ± one voxel along the axis) of the distance from the axis over which
    the voxels along u stay occupied (a gap of one voxel ends the run), + s/4 (module
    docstring, step 3); 0 when the middle is empty."""
    s = vs.voxel_size
    g = vs.grid
    occ = g.occupancy
    step = 0.25 * s
    k = np.arange(int(np.ceil(0.6 / step)))
    ext = []
    for off in (-s, 0.0, s):
        for sign in (1.0, -1.0):
            p = centre + off * axis + sign * np.outer(k * step, u)
            idx = np.floor((p - g.origin) / s).astype(int)
            inb = np.all((idx >= 0) & (idx < np.array(occ.shape)), axis=1)
            o = np.zeros(len(k), bool)
            o[inb] = occ[tuple(idx[inb].T)]
            if not o[0]:
                continue
            gap = np.convolve(~o, np.ones(4, int), mode="valid") == 4
            end = int(np.argmax(gap)) if gap.any() else len(k)
            last = np.flatnonzero(o[:end])
            ext.append(float(k[last[-1]] * step + step))
    return float(np.median(ext)) if ext else 0.0


def _joined(vs: VoxelSet, found: dict, torso_mask: np.ndarray, directions, r_u: float) -> bool:
    """Returns whether fewer than four limbs were found and one limb component borders the
    torso on both sides of its axis (its border spans more than the torso's half-width r_u
    along one of the lateral ``directions``): two limbs joined by flesh outside the torso mask."""
    limbs = found["arm"] + found["leg"]
    if len(limbs) >= 4:
        return False
    for L in limbs:
        lat = vs.pts[vs.touching(L["mask"], torso_mask)] @ np.array(directions).T     # (B, D)
        if len(lat) and float((lat.max(axis=0) - lat.min(axis=0)).max()) > r_u:
            return True
    return False


def acquire(vs: VoxelSet, *, head_min_diameter: float, head_max_diameter: float,
            ekf_kwargs: dict, switches: TrackerConfig) -> Acquired | None:
    """Returns the acquired model of one frame, or None when no person can be made out.

    switches : a resolved ``TrackerConfig``; its ``head_profile``, ``head_centre_cuts``,
    ``torso_width_run``, ``joined_limbs`` and ``joint_on_limb_axis`` turn the additions beyond
    the paper on or off (module docstring).
    """
    sw = switches
    if vs.M < 50:
        return None
    s = vs.voxel_size
    pts = vs.pts
    head = find_head(vs, head_min_diameter / 2, head_max_diameter / 2, up=UP, centre_cuts=sw.head_centre_cuts)
    if head is None or head.neck is None or head.mask.sum() < MIN_LIMB_VOXELS:
        return None
    neck = head.neck
    h_axis = head.centre - neck
    if np.linalg.norm(h_axis) < 1e-6:
        return None
    h_axis /= np.linalg.norm(h_axis)
    hp = pts[head.mask]
    prof = head_profile(vs, head.centre, neck, head_max_diameter / 2) if sw.head_profile else None
    if prof is not None and 0.25 * head_min_diameter <= prof[1] <= 0.75 * head_max_diameter:
        H0, H2 = min(prof[0], prof[1]), prof[1]
    else:                                                       # the paper's extent
        H2 = 0.5 * (float(np.max((hp - neck) @ h_axis)) + 0.5 * s)
        H0 = min(float(np.sqrt(2.5 * np.mean(np.sum((hp - neck - np.outer((hp - neck) @ h_axis, h_axis)) ** 2, 1)))), H2)

    # torso: average template fitted at the neck, then shrunk and grown
    rest = np.flatnonzero(~head.mask)
    if rest.size < MIN_LIMB_VOXELS:
        return None
    rp = pts[rest]
    a0 = rp.mean(axis=0) - neck
    a0 /= np.linalg.norm(a0)
    up_guess = -a0
    ext = pts @ up_guess
    stature = float(ext.max() - ext.min() + s)
    avg = anth.average_body(stature)
    lam_torso = avg.half("torso")
    t_fit, _ = tp.fit(rp, tp.Template(neck, a0, tp.perpendicular(a0), 2 * lam_torso[2], lam_torso[1],
                                      lam_torso[1]))
    small = tp.Template(neck, t_fit.axis, t_fit.u, 0.5 * lam_torso[2], 0.25 * lam_torso[1] + s,
                        0.25 * lam_torso[1] + s)
    t_g, in_torso = tp.grow(rp, small, s, elliptic=True, max_length=2.5 * lam_torso[2],
                            max_r_u=anth.WIDTH_CAP * lam_torso[1], max_r_v=anth.WIDTH_CAP * lam_torso[0])
    axis = t_g.axis
    up = -axis
    ext = pts @ up
    stature = float(ext.max() - ext.min() + s)
    torso_mask = np.zeros(vs.M, bool)
    torso_mask[rest[in_torso]] = True
    t_centre = neck + 0.5 * t_g.length * axis
    r_u = t_g.r_u
    w = _half_width(vs, t_centre, axis, t_g.u) if sw.torso_width_run else 0.0
    if r_u < w <= anth.WIDTH_CAP * lam_torso[1]:
        r_u = w
    lamT = tuple(sorted((t_g.r_v, r_u)) + [max(t_g.length / 2, r_u)])

    # limbs: the largest components of the remaining voxels; a limb is found where a component
    # borders the torso, an arm on the upper half of the torso, a leg on the lower half, the
    # two largest of each. Where the grown torso stops just short of the crotch the legs are
    # still joined below it (one lower component); the torso is then extended slab by slab (its
    # own cross-section) until the legs part (the paper: "the growing will stop at the place
    # where legs part"), up to 1.4 times the average torso length.
    def find_limbs(torso_mask, length):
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
            depth = float((joint - neck) @ axis)
            kind = "arm" if depth < 0.5 * length else "leg"
            if found[kind]:
                # the second arm / leg is on the other side of the torso axis
                d = joint - found[kind][0]["joint"]
                if np.linalg.norm(d - (d @ axis) * axis) < 0.6 * t_g.r_u:
                    continue
            if len(found[kind]) < 2:
                found[kind].append({"mask": m, "joint": joint, "depth": depth, "kind": kind})
        return found

    found = find_limbs(torso_mask, t_g.length)
    extra = 0.0
    while len(found["leg"]) < 2 and t_g.length + extra < 1.4 * 2 * lam_torso[2]:
        extra += s
        t_ext = tp.Template(t_g.anchor, t_g.axis, t_g.u, t_g.length + extra, t_g.r_u, t_g.r_v)
        m_ext = np.zeros(vs.M, bool)
        m_ext[rest[tp.inside(rp, t_ext)]] = True
        f2 = find_limbs(m_ext, t_g.length)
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
    if sw.joined_limbs and _joined(vs, found, torso_mask, (t_g.u, t_g.v), t_g.r_u):
        d = rp - t_g.anchor
        along = d @ t_g.axis
        best = None
        for lateral_dir in (t_g.u, t_g.v):
            slab = (along >= 0) & (along <= t_g.length + extra) & (np.abs(d @ lateral_dir) <= t_g.r_u)
            m_w = torso_mask.copy()
            m_w[rest[slab]] = True
            f2 = find_limbs(m_w, t_g.length)
            n2 = len(f2["arm"]) + len(f2["leg"])
            if n2 > n_found and (best is None or n2 > best[0]):
                best = (n2, m_w, f2)
        if best is not None:
            _, torso_mask, found = best
    limbs = found["arm"] + found["leg"]

    # upper and lower parts of each limb
    cos_bent = np.cos(np.radians(BENT_DEG))
    for L in limbs:
        kind = L["kind"]
        up_key, low_key = ("upper_arm", "lower_arm") if kind == "arm" else ("thigh", "calf")
        lp = pts[L["mask"]]
        li = np.flatnonzero(L["mask"])
        # the limb's principal axis, pointing away from the joint (the centroid of the voxels
        # is pulled toward the shoulder or the pelvis by the flesh the torso left over)
        dl = lp - lp.mean(axis=0)
        a = np.linalg.eigh(dl.T @ dl)[1][:, -1]
        if a @ (lp.mean(axis=0) - L["joint"]) < 0:
            a = -a
        # the border centroid lies at the torso template's edge, off the limb's axis (at the
        # shoulder by up to the shoulder's flesh); the template is anchored at its projection
        # on the limb's principal axis line, which is also the joint measurement
        c_l = lp.mean(axis=0)
        if sw.joint_on_limb_axis:
            L["joint"] = c_l + ((L["joint"] - c_l) @ a) * a
        r_avg = anth.RADIUS_FRACTION[up_key] * stature
        l_avg = anth.LENGTH_FRACTION[up_key] * stature
        t0 = tp.Template(L["joint"], a, tp.perpendicular(a), 0.3 * l_avg, s, s)
        tu, in_up = tp.grow(lp, t0, s, elliptic=False, max_length=1.6 * l_avg,
                            length_fill=tp.GROW_FILL_LIMB_LENGTH, skip=0.4 * l_avg)
        f_up, f_low = anth.LENGTH_FRACTION[up_key], anth.LENGTH_FRACTION[low_key]
        f_extra = anth.HAND_LENGTH_FRACTION if kind == "arm" else anth.ANKLE_HEIGHT_FRACTION
        up_len, up_axis = tu.length, tu.axis
        low = None                                     # (axis, length)
        rest_l = np.zeros(vs.M, bool)
        rest_l[li[~in_up]] = True
        if rest_l.sum() >= MIN_LIMB_VOXELS:
            c2, n2 = vs.components(rest_l)
            best, best_d = None, np.inf
            for k2 in range(1, n2 + 1):
                mm = c2 == k2
                if mm.sum() < 3:
                    continue
                # flesh left around the upper part (a sleeve: its centroid inside the upper
                # template's cylinder, seen when a straight thigh's template grew past the
                # knee) is no lower part: its direction from the joint's end points back up
                cm = pts[mm].mean(axis=0) - L["joint"]
                a_cm = float(cm @ tu.axis)
                if 0.0 <= a_cm <= tu.length and np.linalg.norm(cm - a_cm * tu.axis) <= tu.r_u:
                    continue
                dmin = float(np.min(np.linalg.norm(pts[mm] - tu.end, axis=1)))
                if dmin < best_d:
                    best, best_d = mm, dmin
            if best is not None and best_d <= 3 * s + tu.r_u:
                bp = pts[best]
                al = bp.mean(axis=0) - tu.end
                al /= max(np.linalg.norm(al), 1e-9)
                extent = float(np.max((bp - tu.end) @ al)) + 0.5 * s
                low = (al, extent * f_low / (f_low + f_extra))
        total = float(np.max(np.linalg.norm(lp - L["joint"], axis=1))) + 0.5 * s
        if low is None or float(up_axis @ low[0]) > cos_bent:
            # a straight limb shows no border between its parts (paper 4.2): its total length
            # (to the fingertips / sole) is split in the table's proportions
            up_len = total * f_up / (f_up + f_low + f_extra)
            low = (up_axis, total * f_low / (f_up + f_low + f_extra))
        elbow = L["joint"] + up_len * up_axis
        L["upper"] = (L["joint"], up_axis, up_len, elbow)
        L["lower"] = low
        L["upper_radius"] = _radius_band(lp, L["joint"], up_axis, up_len, anth.WIDTH_CAP * r_avg)
        r_low = anth.RADIUS_FRACTION[low_key] * stature
        L["lower_radius"] = _radius_band(lp, elbow, low[0], low[1], anth.WIDTH_CAP * r_low)

    # facing direction: feet forward of the shins, else knees; left = up x forward. A leg's
    # foot is its voxels within an ankle height of its lowest one, the shin the next two ankle
    # heights up; the foot reaches forward of the ankle (Winter: foot 0.152 H long, the ankle
    # over its back third). (Measuring the foot beyond the calf's far end along the calf's
    # axis failed where the thigh template grew to the ankle: the calf found was the foot.)
    legs = [L for L in limbs if L["kind"] == "leg"]
    fwd = np.zeros(3)
    h_ankle = anth.ANKLE_HEIGHT_FRACTION * stature
    for L in legs:
        lp = pts[L["mask"]]
        hgt = lp @ up
        hgt = hgt - hgt.min()
        foot, shin = hgt <= h_ankle, (hgt > h_ankle) & (hgt <= 3 * h_ankle)
        if foot.sum() >= 2 and shin.sum() >= 2:
            off = lp[foot].mean(axis=0) - lp[shin].mean(axis=0)
            fwd += off - (off @ up) * up
    if np.linalg.norm(fwd) < 1e-3:
        for L in legs:                      # a bent knee points forward
            bend = L["upper"][1] - L["lower"][0]
            fwd += bend - (bend @ up) * up
    # left-right is the line through the two shoulders (else hips, else the torso's wider
    # cross-section axis); the feet / knees only pick the sign of forward
    lateral = t_g.u
    for kind in ("arm", "leg"):
        pair = [L["joint"] for L in limbs if L["kind"] == kind]
        if len(pair) == 2:
            d = pair[0] - pair[1]
            d = d - (d @ axis) * axis
            if np.linalg.norm(d) > s:
                lateral = d / np.linalg.norm(d)
                break
    depth_axis = np.cross(axis, lateral)
    fwd = depth_axis if fwd @ depth_axis >= 0 else -depth_axis
    left = np.cross(up, fwd)
    R_torso = frame_from_axes(up, left)
    for L in limbs:
        L["side"] = "l" if (L["joint"] - t_centre) @ R_torso[:, 1] > 0 else "r"

    # dimensions: symmetric mean of what was measured, average values where nothing was
    lam = {"torso": lamT, "head": (H0, H0, max(H2, H0))}
    lengths_m: dict[str, float | None] = {"Torso": float(2 * lamT[2])}
    for kind, up_key, low_key, nu, nl in (("arm", "upper_arm", "lower_arm", "UpperArm", "LowerArm"),
                                          ("leg", "thigh", "calf", "Thigh", "Calf")):
        Ls = [L for L in limbs if L["kind"] == kind]
        lengths_m[nu] = float(np.mean([L["upper"][2] for L in Ls])) if Ls else None
        lengths_m[nl] = float(np.mean([L["lower"][1] for L in Ls])) if Ls else None
        U = (np.mean([L["upper_radius"] for L in Ls]) if Ls else anth.RADIUS_FRACTION[up_key] * stature,
             lengths_m[nu] or anth.LENGTH_FRACTION[up_key] * stature)
        W = (np.mean([L["lower_radius"] for L in Ls]) if Ls else anth.RADIUS_FRACTION[low_key] * stature,
             lengths_m[nl] or anth.LENGTH_FRACTION[low_key] * stature)
        for side in "lr":
            lam[f"{side}_{up_key}"] = (min(U[0], U[1] / 2),) * 2 + (U[1] / 2,)
            lam[f"{side}_{low_key}"] = (min(W[0], W[1] / 2),) * 2 + (W[1] / 2,)
    body = BodyModel(lam=tuple(tuple(float(v) for v in lam[p]) for p in PART_NAMES))

    # the 23 points
    z = np.zeros((len(POINT_NAMES), 3))
    meas = np.zeros(len(POINT_NAMES), bool)

    def put(name, p):
        z[POINT_INDEX[name]] = p
        meas[POINT_INDEX[name]] = True

    put("head_c", head.centre)
    put("neck", neck)
    put("torso_c", neck + body.lam[PART_INDEX["torso"]][2] * axis)
    for L in limbs:
        sd = L["side"]
        names = (("shoulder", "upper_arm", "elbow", "lower_arm", "hand") if L["kind"] == "arm"
                 else ("hip", "thigh", "knee", "calf", "foot"))
        joint, ua, ul, elbow = L["upper"]
        al, ll = L["lower"]
        put(f"{sd}_{names[0]}", joint)
        put(f"{sd}_{names[1]}_c", joint + 0.5 * ul * ua)
        put(f"{sd}_{names[2]}", elbow)
        put(f"{sd}_{names[3]}_c", elbow + 0.5 * ll * al)
        put(f"{sd}_{names[4]}", elbow + ll * al)

    # EKF fit to a valid posture
    x0 = np.zeros(N_STATE)
    x0[T] = z[POINT_INDEX["torso_c"]]
    x0[Q] = matrix_to_quat(R_torso)
    P0 = np.diag(np.concatenate([np.full(3, 0.05 ** 2), np.full(4, 0.1 ** 2), np.full(16, 1.0)]))
    ekf = EKF(x0, P0, **ekf_kwargs)
    for _ in range(FIT_ROUNDS):
        ekf.update(body, z, meas, iterations=3)
        ekf.reset(ekf.x, P0)
    x = ekf.x
    ekf.update(body, z, meas, iterations=1)
    head_len = 2 * lam["head"][2]
    return Acquired(body=body, x=x, P=ekf.P, points=z, measured=meas, lengths=lengths_m,
                    height_m=stature - head_len, stature_m=stature)
