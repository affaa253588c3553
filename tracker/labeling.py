"""Voxel labeling for tracking (paper section 3, Fig. 6) and the Mahalanobis baseline.

Given the predicted state x̂ and the body dimensions, one frame is labeled in the paper's order:

1. **Head**: the spherical crust (``tracker.head``) with r_in = λH0 (head radius) and
   r_out = λH2 (half the head length), searched only within ``head_search_radius_m`` of the
   predicted head centre. Head voxels (within λH2 + one voxel of the centre, so the sphere
   covers the whole head), head centre and neck as in ``tracker.head``. Beyond the paper
   (switch ``head_fallback``): when the best centre near the prediction is not head-like (fewer than ``HEAD_MIN_OPEN_BINS`` = 17
   of the 26 directions open; measured at 25 mm: a head 19-22, a knee 14, the chest 9), the
   head moved farther than the search radius (a jump at 10 fps) and the whole volume is
   searched with the known head size (with the world's up, as at acquisition: ``tracker.head``).
   Beyond the paper (switch ``neck_cone``): the neck is the mean of the head's border voxels
   within ``head.NECK_CONE_DEG`` of the predicted neck direction, not of the whole border
   (``tracker.head``). Beyond the paper (switch ``neck_at_head_end``): the measured neck, from
   which the torso hangs (step 2), is the border's mean moved toward the head's centre to the
   head's half length λH2 from it (``neck_at_head_end``): the border voxels lie on the head
   sphere, cut a voxel wider than the head, so their mean lies up to a voxel beyond the head's
   end, and the torso, the shoulders and the hips hung from it that much low (at 40 mm the
   estimated neck 16 mm low, the whole upper body 11-16 mm; at 25 mm the neck 10 mm). A mean
   nearer the centre than λH2 is kept: a head bowed onto the chest touches it beside the chin,
   and the border's mean lies there, short of the neck and off its direction; carried out to
   λH2 along that direction, it took the torso down with it (head_bow 26.9 -> 61 mm).
   Beyond the paper (switch ``head_above_neck``): no candidate centre below the plane through the
   predicted neck across the predicted torso axis is taken near the prediction (the neck flexes
   at most 70°, so a head's centre lies above it; a shoulder under a raised arm lies below). A
   held-out noisy dance (2 px) with its arms raised to 80° had such a shoulder score 17 open bins
   200 mm from the head, which the arms and their ghost volume enclosed (under 15): the torso hung
   from it tilted 46° and the run turned round (44.9 -> 321 mm); whether something near the
   prediction looked head-like (the hold and the fallback below) is still judged from the first,
   unrestricted search; the hold's search is restricted too. Re-tracked: the held-out noise
   capture 22.12 -> 18.21 mm (two dances better, 321 -> 22 and 46 -> 31 mm, no run worse); clean
   captures (paper.toml, three held-out sets, the postures, the rigs, the CMU clips) within
   0.15 mm of before in every run.
   Beyond the paper (switch ``head_hold``): when no centre near the
   prediction is head-like, the centre is searched within the head's radius λH0 of the
   prediction only, and the whole volume's head replaces it only when its neck lies within
   ``head.NECK_CONE_DEG`` of the predicted neck direction. Arms raised round the head (a dance,
   hands over the head) and the hull's ghost volume between them close most of the head's
   directions: the head scored 8-13 open bins, and so did a shoulder under a raised arm 190 mm
   below it, within the search radius (and 13-16 over the whole volume, its "neck" beside it).
   On paper.toml's 15 dances the head was then more than 100 mm off in 8 of them for 7 frames
   running, the torso and legs hung from it. Measured, paper.toml's captures re-tracked (74 runs,
   MPJPE median / mean / max, runs over 40 mm): before 18.2 / 24.4 / 373 mm, 2; with both
   17.3 / 18.0 / 31.3, 0 (dances: mean 48.0 -> 16.0); ``neck_cone`` alone 18.2 / 20.3 / 47.9, 3;
   ``head_hold`` alone 17.9 / 19.1 / 33.7, 0. Held-out (devtools dev / dev2, 15 runs each): mean
   18.1 -> 16.5 and 14.3 -> 12.7, max 28.9 -> 21.2 and 22.9 -> 15.3. What they cost: 0.4 mm of the
   jumps' mean on paper.toml (the cone), and on a held-out jump two take-off frames (head 200 mm
   off, back the next frame: MPJPE 17.6 -> 21.2), where the prediction lagged the rising head, the
   best centre within the search radius was the head (14 open bins) and the held one not (6): a
   shoulder under a raised arm scored as well (15 against the enclosed head's 9) on a dance, so
   the score cannot choose between them.
2. **Torso**: the torso template (round cross-section of radius λT1, length 2λT2) anchored at
   the neck and fitted (``templates.fit``) starting from the predicted torso axis (beyond the
   paper, switch ``torso_from_prediction``; the paper aims it through the centroid of the
   non-head voxels). Beyond the paper (switch ``torso_elliptic``): the torso's
   twist about its axis, which a round template cannot see, is taken from the principal
   directions of the cross-section of the voxels inside the *elliptic* template (λT0, λT1)
   when that cross-section is clearly elongated (ratio of principal spreads >= 1.15), and from
   the prediction otherwise, and the torso voxels are those inside the elliptic template with
   half a voxel of margin; the paper's (switch off): the twist from the prediction, the voxels
   inside the round template. With ``twist_from_shoulders`` (beyond the paper, session 13;
   ``torso_twist``) the twist is the shoulder girdle's: the cross-section from the neck down to
   the shoulder joints' level ((1 - h_shoulder) λT2), as wide as the joints (d_shoulder λT1)
   and as deep as the torso (λT0), the last two + half a voxel, measured
   again in a crop turned to the axes it found until they move by under a degree (at most
   ``TWIST_ITERATIONS`` times). It is the torso's most elongated section and has no arm beside
   it, and the crop follows the voxels: the whole torso cropped at the predicted twist kept half
   of a lagging prediction's error (``tests/test_twist_from_shoulders.py``). A girdle section
   elongated by less than ``GIRDLE_MIN_ELONGATION`` = 1.5 is not a girdle (a neck misplaced
   with a misfound head puts the band on the neck or the head: logged against the truth on
   held-out 2 px captures with a band down to the joints' level, such frames were 21-30° off on
   average, the others 2.5-2.9° against the whole torso's 4.4-5.9) and the whole torso's twist
   is taken, as without the switch; so is one whose width direction has turned from the
   predicted one by more than ``GIRDLE_MAX_TURN_DEG`` = 45° (session 15), nearer the predicted
   depth direction than the predicted width. The elliptic crop biases the axes it finds toward
   its own, and beyond 45° a turn is no longer told from a section stretched across the crop:
   on a held-out noisy dance (2 px + 1 % speckle) the iterated crop ran 63 -> 93 -> 170° in
   three frames and kept the torso turned round; on clean tracks every girdle twist taken lay
   within 10° of the prediction (two paper.toml dances logged). The cost: a girdle truly
   turned that far from the prediction is found without the bound and not with it
   (``tests/test_twist_from_shoulders.py``). Sessions 13 and 14 used a band twice as deep
   (down as far below the joints as they lie below the neck) because the thin one, unbounded,
   turned such dances round; bounded, the thin one is better everywhere it was re-tracked
   (README, session 15).
   The torso frame gives torso_c, the shoulders and the hips.
3. **Limbs moved**: the predicted angles are kept and the torso pose replaced by the measured
   one, so the predicted limbs follow the new torso (Fig. 6d). Beyond the paper (switch
   ``limbs_keep_direction``, session 14; ``limbs_kept_in_world``): the limbs follow the new
   torso's position, their shoulders and hips where it puts them, but keep the world directions
   the prediction gave them (their angles re-posed by a few Gauss-Newton steps). A twist the
   torso measurement corrects (an acquisition whose torso was 26° off, a prediction that lagged
   a turn) otherwise swings every limb with it, and a limb the prediction had where it was is
   then looked for 20-30 cm away. Re-tracked (saved voxels, session 14): paper.toml 15.01 ->
   14.98 mm (median run 14.9 -> 14.4), four_cameras.toml's ring of four 21.1 -> 20.0 (1.76 ->
   1.68x of six, 12.0 -> 11.9), held-out dev captures 15.83 -> 15.51 and 12.51 -> 11.67,
   voxel_size.toml 40 mm 20.4 -> 19.4, the CMU walk / hop 23.9 / 22.1 -> 23.2 / 21.8; held-out
   noise 20.25 -> 20.15 (80 runs, median per run -0.18); noise.toml's 4 px rows 66 / 48 / 162 ->
   89 / 47 / 160 (one run 23 mm worse); postures unchanged.
4. **Limb voxels**: every voxel not head or torso goes to the limb (pair of parts) whose part
   is nearest in normalised distance (``geometry.normalised_distances``: the part's ellipsoid
   inflated by one voxel); voxels farther than ``limb_gate`` (in units of the inflated part)
   from every limb part stay unassigned (-1). This is the paper's Mahalanobis assignment with
   the part's own dimensions as its covariance (the gate is a choice where the paper is
   silent: a voxel far from every limb is noise or visual-hull excess). Beyond the paper
   (switch ``limb_attachment``, ``_assign_limbs``): a
   connected component of these voxels that touches the torso is split only among the limbs
   whose joints it touches, without the gate, so that a limb predicted far from where it is
   (a swing at 10 fps, a wrong first fit on a visual hull) is still found where it is attached.
5. **Upper arm / thigh**: a template of the part's length and radius + one voxel, anchored at
   the shoulder / hip, fitted inside the limb's voxels from the moved prediction's direction
   and, when that holds little of the limb, also from the direction of the limb's voxels
   (``_fit_part``, beyond the paper: switch ``part_fit_restart``; the voxels within two radii
   of the joint do not steer it, a choice: ``templates.fit``, skip). The restart must hold
   clearly more than the prediction's template, by ``RESTART_MARGIN`` of the part's own flesh
   in voxels, unless the prediction's holds less than half that flesh, and is not tried on a
   part whose voxels are mostly ghost volume (``_fit_part``).
   The elbow / knee is its far end. Beyond the paper (switch ``joint_flesh_to_torso``): limb
   voxels outside that template and not beyond the joint by more than the part's radius + one
   voxel are torso flesh (shoulder girdle, pelvis) and labeled torso. The rest of the limb is
   lower arm / calf; its template is
   anchored at the elbow / knee and fitted the same way; the hand / foot point is its far end.
6. **Points**: part centroids are the template midpoints, joints the template ends (the paper's
   "centroids and endpoints of appropriate blobs"). A part with fewer than ``MIN_VOXELS``
   voxels inside its template is not measured, nor are the points that depend on it. Beyond
   the paper (switch ``part_min_flesh``, session 14): nor is one whose template holds fewer
   than ``MIN_FLESH_FRACTION`` = 1/4 of the part's own flesh in voxels (``_flesh_voxels``; at
   25 mm a forearm's quarter is about 13 voxels). A view eroded by a few pixels carves a forearm
   down to a handful of voxels, and a template fitted to them puts the part's end anywhere.
   Measured on held-out 2 px captures (40 runs, every limb part fitted while tracking, its end
   against the truth): fitted from under a tenth of the flesh the end lay a median 120 mm off
   (farther than the filter's prediction in half the fits), from a tenth to a quarter 59 mm (90th
   percentile 214 mm), from a quarter to a half 27 mm, from more 16-22 mm. Re-tracked (saved
   voxels): held-out 2 px 25.0 -> 23.5 mm, with 1 % speckle 27.4 -> 27.2; noise.toml's 4 px rows
   85 / 50 / 164 -> 66 / 48 / 162; clean captures unchanged (paper.toml 15.02 -> 15.01, the
   dev captures identical, the ring of four 21.5 -> 21.1). A tenth instead: 24.8 / 27.7; two
   fifths: 24.3 / 27.0, and the held-out clean runs 15.1 -> 15.6.

The baseline ``labeling = "mahalanobis"`` (the paper's earlier method) is
``tracker.labeling_mahalanobis``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import anthropometry as anth
from .body import ANGLE_NAMES, PART_INDEX, POINT_INDEX, POINT_NAMES, Q, T, BodyModel, angle_index
from .config import TrackerConfig
from .geometry import normalised_distances, part_frames
from .head import UP, HeadResult, find_head, in_cone
from .kinematics import points as model_points
from .kinematics import fit_angles
from . import templates as tp
from .rotations import frame_from_axes, matrix_to_quat, quat_to_matrix
from .voxels import VoxelSet

__all__ = ["FrameLabels", "label_paper", "limbs_kept_in_world", "neck_at_head_end", "LIMBS", "MIN_VOXELS"]

MIN_VOXELS = 3
ATTACH_MIN_FRACTION = 0.25
HEAD_MIN_OPEN_BINS = 17
TWIST_MIN_ELONGATION = 1.15
#: ``twist_from_shoulders`` (``torso_twist``): the shoulder girdle's axes are measured again in a
#: crop turned to them at most this many times, until they move by under a degree; a girdle
#: section elongated by less than GIRDLE_MIN_ELONGATION, or whose width direction has turned
#: from the predicted one by more than GIRDLE_MAX_TURN_DEG, gives way to the whole torso's
TWIST_ITERATIONS = 4
TWIST_CONVERGED = np.cos(np.radians(1.0))
GIRDLE_MIN_ELONGATION = 1.5
GIRDLE_MAX_TURN_DEG = 45.0
GIRDLE_MAX_TURN_COS = np.cos(np.radians(GIRDLE_MAX_TURN_DEG))
#: ``_fit_part``: the restart from the limb voxels' direction wins when its template holds more
#: voxels than the prediction's, by ``RESTART_MARGIN`` of the part's own flesh
#: (``_flesh_voxels``) unless the prediction's holds less than ``RESTART_BELOW`` of that flesh,
#: and never with less than ``RESTART_BELOW`` of it; it is not tried on more than
#: ``RESTART_MAX_FLESH`` times that flesh (ghost volume)
RESTART_MARGIN = 0.2
RESTART_BELOW = 0.5
RESTART_MAX_FLESH = 4.0
#: ``part_min_flesh``: a limb part whose fitted template holds fewer voxels than this fraction of
#: the part's own flesh (``_flesh_voxels``) is not measured (module docstring, step 6)
MIN_FLESH_FRACTION = 0.25
#: limb -> (upper part, lower part, proximal joint, middle joint, distal point)
LIMBS = {
    "l_arm": ("l_upper_arm", "l_lower_arm", "l_shoulder", "l_elbow", "l_hand"),
    "r_arm": ("r_upper_arm", "r_lower_arm", "r_shoulder", "r_elbow", "r_hand"),
    "l_leg": ("l_thigh", "l_calf", "l_hip", "l_knee", "l_foot"),
    "r_leg": ("r_thigh", "r_calf", "r_hip", "r_knee", "r_foot"),
}


@dataclass
class FrameLabels:
    """One frame's labeling: labels (M,) int8, points (23, 3), measured (23,) bool, and what
    the refinement needs (limb voxel masks, joint anchors and fitted axes)."""

    labels: np.ndarray
    points: np.ndarray
    measured: np.ndarray
    head_found: bool
    torso_R: np.ndarray | None = None
    limb_masks: dict[str, np.ndarray] = field(default_factory=dict)
    limb_fit: dict[str, tuple] = field(default_factory=dict)   # limb -> (anchor, upper axis, elbow, lower axis)


def _empty(M: int) -> FrameLabels:
    return FrameLabels(np.full(M, -1, np.int8), np.zeros((len(POINT_NAMES), 3)),
                       np.zeros(len(POINT_NAMES), bool), False)


def label_paper(vs: VoxelSet, body: BodyModel, x_pred: np.ndarray, *, head_search_radius: float,
                limb_gate: float, switches: TrackerConfig) -> FrameLabels:
    """Returns the paper's labeling of one frame (module docstring, steps 1-6).

    switches : a resolved ``TrackerConfig``; its switches ``head_fallback``, ``head_hold``,
    ``head_centre_cuts``, ``neck_cone``, ``torso_from_prediction``, ``torso_elliptic``, ``twist_from_shoulders``,
    ``limbs_keep_direction``, ``limb_attachment``, ``joint_flesh_to_torso``,
    ``part_fit_restart`` and ``part_min_flesh`` turn this labeling's additions beyond the paper on or off.
    """
    sw = switches
    out = _empty(vs.M)
    if vs.M == 0:
        return out
    s = vs.voxel_size
    pts = vs.pts
    lam = body.lam_array
    p_pred = model_points(body, x_pred)
    R_pred = quat_to_matrix(x_pred[Q])
    labels = out.labels
    z, meas = out.points, out.measured

    # 1. head near its prediction
    lam_head = lam[PART_INDEX["head"]]
    r_in, r_out = lam_head[0], max(lam_head[0], lam_head[2])
    p_head = p_pred[POINT_INDEX["head_c"]]
    neck_dir = p_pred[POINT_INDEX["neck"]] - p_head
    near_kw = dict(label_radius=r_out + s, centre_cuts=sw.head_centre_cuts,
                   neck_up=R_pred[:, 2] if sw.neck_border_top else None,        # issue 14: the bowed head
                   neck_dir=neck_dir if sw.neck_cone else None)
    head = find_head(vs, r_in, r_out, near=p_head, search_radius=head_search_radius, **near_kw)
    near_open = -1 if head is None else head.open_bins
    if sw.head_above_neck:
        # no head centre lies below the plane through the predicted neck across the predicted
        # torso axis (a shoulder under a raised arm does): the searches near the prediction take
        # none; near_open stays the first search's (something near the prediction was head-like)
        neck_pred, up_pred = p_pred[POINT_INDEX["neck"]], R_pred[:, 2]
        near_kw["exclude"] = (pts - neck_pred) @ up_pred < 0.0
        if head is not None and float((head.centre - neck_pred) @ up_pred) < 0.0:
            head = find_head(vs, r_in, r_out, near=p_head, search_radius=head_search_radius, **near_kw) or head
    if sw.head_hold and 0 <= near_open < HEAD_MIN_OPEN_BINS:
        # no centre is head-like: the score no longer tells the head from what surrounds it
        head = find_head(vs, r_in, r_out, near=p_head, search_radius=r_in, **near_kw) or head
    if sw.head_fallback and near_open < HEAD_MIN_OPEN_BINS:
        wide = find_head(vs, r_in, r_out, label_radius=r_out + s, up=UP, centre_cuts=sw.head_centre_cuts)
        if wide is not None and wide.open_bins > near_open and (not sw.head_hold or _neck_along(wide, neck_dir)):
            head = wide
    if head is not None and head.mask.sum() >= MIN_VOXELS:
        out.head_found = True
        labels[head.mask] = PART_INDEX["head"]
        z[POINT_INDEX["head_c"]], meas[POINT_INDEX["head_c"]] = head.centre, True
        head_mask = head.mask
        neck = head.neck if head.neck is not None else p_pred[POINT_INDEX["neck"]]
        if head.neck is not None:
            if sw.neck_at_head_end:
                neck = neck_at_head_end(head.centre, head.neck, lam_head[2])
            z[POINT_INDEX["neck"]], meas[POINT_INDEX["neck"]] = neck, True
    else:
        head_mask = np.zeros(vs.M, bool)
        neck = p_pred[POINT_INDEX["neck"]]

    # 2. torso fitted at the neck, from the predicted axis
    rest = ~head_mask
    T0, T1, T2 = lam[0]
    down = -R_pred[:, 2]
    left_pred = R_pred[:, 1]
    ri = np.flatnonzero(rest)
    if not sw.torso_from_prediction and ri.size:
        # the paper: the axis through the centroid of the non-head voxels
        a0 = pts[ri].mean(axis=0) - neck
        if np.linalg.norm(a0) > 1e-9:
            down = a0 / np.linalg.norm(a0)
    t_round = tp.Template(neck, down, tp.perpendicular(down, left_pred), 2 * T2, T1, T1)
    pts_rest = pts[ri]
    t_fit, in_round = tp.fit(pts_rest, t_round)
    axis = t_fit.axis
    u = tp.perpendicular(axis, left_pred)
    if sw.torso_elliptic:
        t_ell = tp.Template(neck, axis, u, 2 * T2, T1 + 0.5 * s, T0 + 0.5 * s)
        in_ell = tp.inside(pts_rest, t_ell)
        u_pca, elong = torso_twist(pts_rest, t_ell, in_ell, body, s, girdle=sw.twist_from_shoulders)
        if elong >= TWIST_MIN_ELONGATION:
            u = u_pca
            t_ell = tp.Template(neck, axis, u, 2 * T2, T1 + 0.5 * s, T0 + 0.5 * s)
            in_ell = tp.inside(pts_rest, t_ell)
    else:
        in_ell = in_round                   # the paper: the voxels inside the round template
    torso_mask = np.zeros(vs.M, bool)
    torso_mask[ri[in_ell]] = True
    labels[torso_mask] = PART_INDEX["torso"]
    R_torso = frame_from_axes(-axis, u)
    out.torso_R = R_torso
    t_torso = neck + T2 * axis
    x_mod = np.array(x_pred, dtype=float)
    x_mod[T] = t_torso
    x_mod[Q] = matrix_to_quat(R_torso)
    if sw.limbs_keep_direction:
        x_mod = limbs_kept_in_world(body, x_mod, p_pred)
    p_mod = model_points(body, x_mod)
    if torso_mask.sum() >= MIN_VOXELS:
        for name in ("torso_c", "l_shoulder", "r_shoulder", "l_hip", "r_hip"):
            z[POINT_INDEX[name]], meas[POINT_INDEX[name]] = p_mod[POINT_INDEX[name]], True
        if not meas[POINT_INDEX["neck"]]:
            z[POINT_INDEX["neck"]], meas[POINT_INDEX["neck"]] = p_mod[POINT_INDEX["neck"]], True

    # 3-4. limbs moved with the torso (or their directions kept); remaining voxels to the limbs
    # (components, then distance)
    rem = np.flatnonzero(~head_mask & ~torso_mask)
    if rem.size == 0:
        return out
    limb_parts = tuple(PART_INDEX[p] for limb in LIMBS.values() for p in limb[:2])
    frames_mod = part_frames(body, x_mod)
    d = normalised_distances(pts[rem], body, x_mod, s, limb_parts, frames=frames_mod)
    d_limb = np.minimum(d[:, 0::2], d[:, 1::2])                     # (n, 4) per limb
    limb_of, ok = _assign_limbs(vs, rem, torso_mask, d_limb, p_mod, limb_gate, attach=sw.limb_attachment,
                                reach=_limb_reach(body, s))
    long_mod = frames_mod[2]

    def min_part(lam_part: np.ndarray) -> float:
        # the voxels a fitted part must hold to be measured (step 6)
        return max(MIN_VOXELS, MIN_FLESH_FRACTION * _flesh_voxels(lam_part, s) if sw.part_min_flesh else 0.0)

    for k, (limb, (up, low, j0, j1, j2)) in enumerate(LIMBS.items()):
        members = rem[ok & (limb_of == k)]
        mask = np.zeros(vs.M, bool)
        mask[members] = True
        out.limb_masks[limb] = mask
        if members.size < MIN_VOXELS:
            continue
        # 5. upper part anchored at the proximal joint, then the lower part at the middle joint
        anchor = p_mod[POINT_INDEX[j0]]
        lu = lam[PART_INDEX[up]]
        t_up, in_up = _fit_part(pts[members], anchor, long_mod[PART_INDEX[up]], 2 * lu[2], lu[0] + s,
                                skip=2 * lu[0], restart=sw.part_fit_restart, flesh=_flesh_voxels(lu, s))
        labels[members] = PART_INDEX[low]
        labels[members[in_up]] = PART_INDEX[up]
        # flesh at the joint's level or behind it, outside the upper template, is the torso's
        # (shoulder girdle, pelvis), which the torso template's round ends do not cover
        behind = ~in_up & (((pts[members] - anchor) @ t_up.axis) < lu[0] + s) & sw.joint_flesh_to_torso
        labels[members[behind]] = PART_INDEX["torso"]
        in_up = in_up[~behind]
        members = members[~behind]
        if in_up.sum() < min_part(lu):
            continue
        elbow = t_up.end
        z[POINT_INDEX[f"{up}_c"]], meas[POINT_INDEX[f"{up}_c"]] = anchor + lu[2] * t_up.axis, True
        z[POINT_INDEX[j1]], meas[POINT_INDEX[j1]] = elbow, True
        lower = members[~in_up]
        ll = lam[PART_INDEX[low]]
        out.limb_fit[limb] = (anchor, t_up.axis, elbow, None)
        if lower.size < MIN_VOXELS:
            continue
        t_low, in_low = _fit_part(pts[lower], elbow, long_mod[PART_INDEX[low]], 2 * ll[2], ll[0] + s,
                                  restart=sw.part_fit_restart, flesh=_flesh_voxels(ll, s))
        if in_low.sum() < min_part(ll):
            continue
        z[POINT_INDEX[f"{low}_c"]], meas[POINT_INDEX[f"{low}_c"]] = elbow + ll[2] * t_low.axis, True
        z[POINT_INDEX[j2]], meas[POINT_INDEX[j2]] = t_low.end, True
        out.limb_fit[limb] = (anchor, t_up.axis, elbow, t_low.axis)
    return out


def torso_twist(pts: np.ndarray, t_ell: tp.Template, in_ell: np.ndarray, body: BodyModel, s: float, *,
                girdle: bool) -> tuple[np.ndarray, float]:
    """Returns (u, elongation): the torso's measured width direction ⟂ its axis and the ratio of
    its cross-section's principal spreads (step 2; the caller takes u when the ratio is at least
    ``TWIST_MIN_ELONGATION``).

    pts : (N, 3) the frame's non-head voxels; t_ell : the elliptic torso template at the neck,
    along the fitted axis, turned to the predicted twist; in_ell : pts inside it; s : voxel (m).
    girdle False: the principal axes of the voxels inside t_ell. girdle True
    (``twist_from_shoulders``): the shoulder girdle's (module docstring, step 2), and the former
    where the girdle's section is elongated by less than ``GIRDLE_MIN_ELONGATION`` or its width
    direction lies more than ``GIRDLE_MAX_TURN_DEG`` from t_ell's (the predicted twist).
    """
    if girdle:
        T0, T1, T2 = body.lam_array[PART_INDEX["torso"]]
        u = t_ell.u
        for _ in range(TWIST_ITERATIONS):
            t = tp.Template(t_ell.anchor, t_ell.axis, u, (1 - body.h_shoulder) * T2, body.d_shoulder * T1 + 0.5 * s,
                            T0 + 0.5 * s)
            u_new, elong = tp.cross_section_axes(pts, t, tp.inside(pts, t))
            settled = u_new @ u > TWIST_CONVERGED or elong < TWIST_MIN_ELONGATION
            u = u_new
            if settled:
                break
        if elong >= GIRDLE_MIN_ELONGATION and abs(u @ t_ell.u) >= GIRDLE_MAX_TURN_COS:
            return u, elong
    return tp.cross_section_axes(pts, t_ell, in_ell)


def neck_at_head_end(centre: np.ndarray, border_mean: np.ndarray, half_length: float) -> np.ndarray:
    """Returns the neck (3,): the border's mean (3,) moved toward the head's centre (3,) to
    half_length (the head's λH2, m) from it, or the border's mean itself where it lies nearer
    (module docstring, step 1; switch ``neck_at_head_end``)."""
    border_mean = np.asarray(border_mean, float)
    d = border_mean - centre
    n = float(np.linalg.norm(d))
    return centre + d * (half_length / n) if n > half_length else border_mean


def _neck_along(head: HeadResult, direction: np.ndarray) -> bool:
    """Returns whether the head's neck, seen from its centre, lies within ``head.NECK_CONE_DEG``
    of ``direction`` (3,) (False without a neck)."""
    return head.neck is not None and bool(in_cone((head.neck - head.centre)[None], direction)[0])


def _assign_limbs(vs: VoxelSet, rem: np.ndarray, torso_mask: np.ndarray, d_limb: np.ndarray,
                  p_mod: np.ndarray, limb_gate: float, *, attach: bool,
                  reach: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Returns (limb index (n,), assigned (n,) bool) of the remaining voxels ``rem``.

    Step 4 of the module docstring, made robust to a poor prediction: each 26-connected
    component of the remaining voxels that touches the torso is a limb, or several limbs
    merged, attached where it borders the torso. The limbs it may hold are those whose
    proximal joint (of the moved prediction) is the nearest joint to at least
    ``ATTACH_MIN_FRACTION`` of its border voxels; its voxels are split among those limbs by
    normalised distance, without a gate (a limb that swung far from its prediction is still
    attached where it was). Voxels within the gate keep the paper's nearest limb; only those
    beyond it (far from every predicted limb) are given to the attached limbs in this way, and
    only to a limb that can reach them: within ``reach`` (4,) of its proximal joint
    (``_limb_reach``: the limb's length with its hand or foot); what no limb can reach stays
    unassigned. (On a held-out jumping run this bound and the limb repair's support test,
    ``Tracker._repair_limbs``, brought MPJPE from 68 to 37 mm: an arm had been given voxels it
    cannot reach and re-posed onto them.)
    A component that does not touch the torso (a piece cut off by the
    carving) goes by normalised distance with the gate, as the paper's assignment does.
    ``attach`` False (switch ``limb_attachment``, the paper): every voxel goes that way.
    """
    n = len(rem)
    limb_of = np.argmin(d_limb, axis=1)
    ok = d_limb[np.arange(n), limb_of] <= limb_gate
    if not attach:
        return limb_of, ok
    sub = np.zeros(vs.M, bool)
    sub[rem] = True
    comp, nc = vs.components(sub)
    comp_r = comp[rem]
    border = vs.touching(sub, torso_mask)[rem]
    joints = np.array([p_mod[POINT_INDEX[j[2]]] for j in LIMBS.values()])          # (4, 3)
    if not border.any():
        return limb_of, ok
    bi = np.flatnonzero(border)
    near_j = np.argmin(np.linalg.norm(vs.pts[rem[bi]][:, None, :] - joints[None], axis=2), axis=1)
    counts = np.zeros((nc + 1, len(LIMBS)), int)
    np.add.at(counts, (comp_r[bi], near_j), 1)
    for c in np.unique(comp_r[bi]):
        tot = counts[c].sum()
        allowed = counts[c] >= ATTACH_MIN_FRACTION * tot
        sel = np.flatnonzero((comp_r == c) & ~ok)
        if sel.size == 0:
            continue
        can = allowed[None, :]
        if reach is not None:
            can = can & (np.linalg.norm(vs.pts[rem[sel]][:, None, :] - joints[None], axis=2) <= reach[None, :])
        dd = np.where(can, d_limb[sel], np.inf)
        limb_of[sel] = np.argmin(dd, axis=1)
        ok[sel] = np.isfinite(dd[np.arange(len(sel)), limb_of[sel]])
    return limb_of, ok


#: ``limbs_keep_direction``: the limb angles (shoulders, elbows, hips, knees) and the limb
#: points (parts' centres, elbows, hands, knees, feet)
_LIMB_ANGLES = np.array([angle_index(n) for n in ANGLE_NAMES if n.split("_")[1] in ("shoulder", "elbow", "hip", "knee")])
_LIMB_POINTS = np.array([POINT_INDEX[name] for up, low, _j0, j1, j2 in LIMBS.values()
                         for name in (f"{up}_c", j1, f"{low}_c", j2)])
#: Gauss-Newton steps of ``limbs_kept_in_world`` (measured on the test's pose,
#: ``tests/test_limbs_keep_direction.py``: a 30° twist correction leaves the arms' directions 13.6°
#: off after one step, 0.02° after three, 1e-4° after four; the legs settle in two)
KEEP_ITERATIONS = 4


def limbs_kept_in_world(body: BodyModel, x: np.ndarray, p_pred: np.ndarray) -> np.ndarray:
    """Returns the state x (23,) with its limb angles re-posed so that each limb keeps the world
    directions it has in the predicted points p_pred (23, 3), its proximal joint (shoulder, hip)
    where x's torso puts it (step 3, switch ``limbs_keep_direction``): each limb's predicted
    points moved by its joint's displacement are the targets, reached by damped Gauss-Newton
    steps of the limb angles alone, within the joint limits (``kinematics.fit_angles``)."""
    p0 = model_points(body, x)
    target = np.array(p_pred, float)
    for up, low, j0, j1, j2 in LIMBS.values():
        moved = p0[POINT_INDEX[j0]] - target[POINT_INDEX[j0]]
        for name in (f"{up}_c", j1, f"{low}_c", j2):
            target[POINT_INDEX[name]] += moved
    return fit_angles(body, x, target, _LIMB_POINTS, _LIMB_ANGLES, KEEP_ITERATIONS)


def _limb_reach(body: BodyModel, s: float) -> np.ndarray:
    """Returns (4,) in ``LIMBS`` order: the farthest a limb's voxel can lie from its proximal
    joint (m): its two lengths, the hand or foot beyond them (``anthropometry``, the lower
    length scaled up as the length measurement scales it down), its radius and a voxel."""
    lam = body.lam_array
    out = []
    for limb, (up, low, *_j) in LIMBS.items():
        key, extra = ("lower_arm", anth.HAND_LENGTH_FRACTION) if "arm" in limb else ("calf", anth.FOOT_LENGTH_FRACTION)
        lu, ll = lam[PART_INDEX[up]], lam[PART_INDEX[low]]
        out.append(2 * lu[2] + 2 * ll[2] * (1.0 + extra / anth.LENGTH_FRACTION[key]) + ll[0] + s)
    return np.array(out)


def _flesh_voxels(lam_part: np.ndarray, s: float) -> float:
    """Returns how many voxels of edge ``s`` the limb part's own flesh fills: its cylinder of
    radius λ0 and length 2λ2 over a voxel's volume (at 25 mm an adult's upper arm about 100, at
    10 mm 16 times that: a count in voxels that scales with the voxel size by construction)."""
    return float(np.pi * lam_part[0] ** 2 * 2.0 * lam_part[2] / s ** 3)


def _fit_part(pts: np.ndarray, anchor: np.ndarray, a_pred: np.ndarray, length: float, radius: float,
              skip: float = 0.0, *, restart: bool, flesh: float = 0.0) -> tuple[tp.Template, np.ndarray]:
    """Returns the part template anchored at ``anchor`` fitted inside ``pts`` (one limb's voxels).

    Fitted twice, from the moved prediction's direction and from the direction of the
    centroid of the limb voxels within the part's length of the anchor (the paper starts from
    the prediction only; when the prediction is off by more than the part's radius its
    template holds none of the limb and cannot steer). The restart wins when its template holds
    more voxels than the prediction's by ``RESTART_MARGIN`` x ``flesh`` (the part's own voxel
    count, ``_flesh_voxels``), or by any number when the prediction's holds less than
    ``RESTART_BELOW`` x ``flesh`` (it lost the limb), and in either case only when the restart's
    holds at least ``RESTART_BELOW`` x ``flesh`` itself: a part, not a few voxels of flesh or
    ghost volume beside one. A segmentation that erodes a view carves a forearm down to a few
    voxels, and the prediction's template then holds less than half its flesh as when it lost
    the limb; without the second bound the restart had swung 255 of 506 such parts onto the
    flesh and ghost volume beside them (forearms folded back along the upper arm, 105-150° off)
    against 162 it put right, on held-out 2 px captures (session 12; ``tests/test_fit_part_restart.py``).
    Measured (saved voxels re-tracked): held-out 2 px captures of five motions (20 runs a row)
    27.6 -> 24.8 mm, with 1 % speckle 30.5 -> 27.4; noise.toml's 2 px rows 1.26 / 1.21 / 1.24x ->
    1.21 / 1.12 / 1.13x of clean; paper.toml 16.1 -> 15.7 mm mean, worst 27.5 -> 22.2, elbow
    flexion 5.8 -> 5.4°. Nor is it tried when ``pts`` holds more than
    ``RESTART_MAX_FLESH`` x ``flesh`` voxels: a part's voxels are then mostly the hull's ghost
    volume (with 4 cameras, 1181 voxels given to a forearm of 70), whose centroid says nothing of
    the part, and the prediction is the better guide. A plain "more voxels" let the visual hull's
    ghost volume win by a few voxels: with 4 or 5 cameras the wedge between an abducted arm and
    the torso is not carved away and a template aimed into it held 94 voxels against the arm's
    91 (the arm's own voxels then went to the torso, the elbow 450 mm off for 12 frames). Measured on
    held-out walks (4-9 cameras, seeds 41/43) and the dev captures: MPJPE 4 cameras 35.7 /
    34.1 / 49.4 -> 24.8 / 25.0 / 46.2 mm, 5 cameras 41.8 -> 15.6, 6 cameras unchanged on the
    average (dev2 21.2 -> 21.0); with the ghost bound 4 cameras 23.3 / 25.0 / 31.7 and dev2 20.0
    (the bound 8: 27.3 / 25.0 / 31.7). ``restart`` False (switch ``part_fit_restart``, the paper):
    from the prediction only.
    """
    t0 = tp.Template(anchor, a_pred, tp.perpendicular(a_pred), length, radius, radius)
    best = tp.fit(pts, t0, skip=skip)
    if not restart:
        return best
    if len(pts) > RESTART_MAX_FLESH * flesh > 0:
        return best
    dv = pts - anchor
    dist = np.sqrt(dv[:, 0] * dv[:, 0] + dv[:, 1] * dv[:, 1] + dv[:, 2] * dv[:, 2])   # = norm(dv, axis=1)
    near = (dist <= length) & (dist > skip)
    n_near = np.count_nonzero(near)
    if n_near >= MIN_VOXELS:
        a = np.add.reduce(dv[near], axis=0) / n_near                                # = .mean(axis=0)
        na = np.linalg.norm(a)
        if na > 1e-9 and float(a @ best[0].axis) / na < np.cos(np.radians(10.0)):
            a = a / na
            t1 = tp.Template(anchor, a, tp.perpendicular(a), length, radius, radius)
            alt = tp.fit(pts, t1, skip=skip)
            held = best[1].sum()
            if alt[1].sum() > held + (RESTART_MARGIN * flesh if held >= RESTART_BELOW * flesh else 0.0) \
                    and alt[1].sum() >= RESTART_BELOW * flesh:
                best = alt
    return best


def _second_moments(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (w (3,) ascending, V (3, 3), columns the axes): eigen-decomposition of Σ d dᵀ, d (N, 3)."""
    return np.linalg.eigh(d.T @ d)
