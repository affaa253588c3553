"""Model acquisition in the first frame (paper section 4.1, Figs. 7 and 8).

Steps, as the paper orders them. The additions beyond the paper have their own switches
(``TrackerConfig``; off in the ``paper`` profile): ``head_profile`` (step 1), ``torso_width_run``,
``torso_width_fine``, ``torso_growth_bound``, ``torso_length_floor`` (step 3), ``joined_limbs``,
``legs_from_torso_end`` and ``joint_on_limb_axis`` (step 4), ``stature_upright`` (step 6), and
``head_centre_cuts`` (``tracker.head``). The rest is the paper or a choice where it is silent:
the upright head search, the stature, the extension of the torso until the legs part (the
paper's "growth will stop at the place where legs part"), telling arms from legs and left from
right, the sleeve test for the lower part, the straight-limb split and the radii band, and the iterated EKF fit
of step 6 (the paper's "adjusted to the data using the EKF", from a zero-angle start).

Each step is a function of its own, fed the previous steps' results: ``find_head_part`` (1),
``fit_torso`` (2, 3), ``find_limbs`` and ``place_joints`` (4), ``fit_limb`` per limb (5; a
``Limb`` carries what the steps measured of it), ``orient`` (the facing and the sides, 4),
``dimensions`` and ``measured_points`` (the model and its 23 points), ``initial_pose`` (6);
``acquire`` runs them in order. The limb steps (4, 5) live in ``tracker.limb_acquisition``.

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
   Lateral is the longer of the runs along the template's two cross-section axes
   (``_width_axes``): a template grown round inside the torso has arbitrary principal axes, and
   the run along its u was, in a tenth of the first frames of paper.toml (jumps and sits, arms
   at the sides), the torso's depth (widths 20-45 mm short, shoulders as far in).
   Beyond the paper (switch ``torso_width_fine``): also when the run lies within one growth
   step (a voxel) below the grown width. Growth steps whole voxels from a start a quarter of the
   average torso's width, so the grown width lies on a lattice that moves with that average
   (held-out 25 mm captures: the grown width up to a voxel wider than the run, e.g. 191 against
   162-178 mm on 168-177 mm torsos); the run, sampled every quarter voxel, resolves within a step.
   Beyond the paper (switch ``torso_growth_bound``): the runs measured before growth at the
   average torso's middle bound the growth's half-axes (each run + a voxel, where within the
   cap); from the bounded template, growth then goes on to the caps (it rarely widens: the band
   now spans the waist). Arms hanging against the torso and the hull's ghost volume keep the growth band full,
   so the half-width grew to the cap, which moves with the average; a template grown that wide
   at the chest then stopped short at the waist (0.2-0.4 m long against 0.55-0.6), the torso's
   length and the shoulders following the average's shoulder factor.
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
   limbs are found again (``_joined``). Beyond the paper (switch ``legs_from_torso_end``):
   when the torso had to be extended for the legs to part (the hull fills the crotch of legs
   held apart, and they part 0.2 m below the hips), the extension's voxels go back to the
   legs, split midway between them, and the hips are found at the grown torso's end
   (``limb_acquisition._legs_from_torso_end``).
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
   Beyond the paper (switch ``stature_upright``): the stature of step 2 is the extent of the
   body *in the acquisition pose*, and the network takes it for the stature standing straight
   (Height). The pose the paper asks for has the legs apart, which lowers the head: 12° at each
   hip, 18 mm by the legs' geometry on a 1.75 m subject, and every length the network infers
   from Height (the torso's, which no frame measures) came out that much short (held-out
   captures, 25 mm:
   the acquisition's stature 13.5 mm short on average, sd 4.9, and the torso 25, 2 and 5 mm
   short on three sets of 15 to 75 runs). ``upright_stature`` adds how far the fitted pose's
   legs lower the body: per leg, its straight length (thigh + calf) less its hip-to-ankle extent
   along the torso's up, the smaller of the two legs' (the leg reaching lower sets the extent).
   Measured on the same sets (with ``labeling``'s ``neck_at_head_end``, made with it): the torso
   -25 / -2 / -5 -> -13 / +9 / +5 mm, unbiased across them; what is left is each subject's own
   torso against its legs, which the network still takes from the prior (the legs' leaves are
   measured from the model's hip, which hangs from the torso).
   The correction assumes the feet stay flat, as a person's do; the bench's humanoid, with no
   ankle joint, tilts them with the legs onto their inner edges, which raises its ankles about
   8 mm, so on its captures the stature comes out that much long (the held-out sets of seeds
   101 / 207: -13.5 -> +8.7 and +10.0 mm, sd 7.4 / 5.0).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import anthropometry as anth
from . import templates as tp
from .body import N_STATE, PART_INDEX, PART_NAMES, POINT_INDEX, POINT_NAMES, Q, T, BodyModel
from .config import TrackerConfig
from .ekf import EKF
from .head import UP, find_head, head_profile
from .kinematics import points as model_points
from .limb_acquisition import BENT_DEG, MIN_LIMB_VOXELS, Limb, find_limbs, fit_limb, place_joints
from .rotations import frame_from_axes, matrix_to_quat
from .voxels import VoxelSet

__all__ = ["Acquired", "acquire", "HeadFound", "TorsoFit", "Limb", "find_head_part", "head_dimensions", "fit_torso", "find_limbs",
           "place_joints", "fit_limb", "orient", "dimensions", "measured_points", "initial_pose", "upright_stature",
           "FIT_ROUNDS", "BENT_DEG"]

FIT_ROUNDS = 6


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


def _half_width(vs: VoxelSet, centre: np.ndarray, axis: np.ndarray, u: np.ndarray,
                occ: np.ndarray | None = None) -> float:
    """Returns the torso's half-width along u at its middle: the median over both sides and
    three slabs (centre, ± one voxel along the axis) of the distance from the axis over which
    the voxels along u stay occupied (a gap of one voxel ends the run), + s/4 (module
    docstring, step 3); 0 when the middle is empty. occ: the occupancy to run over (the grid's
    by default)."""
    s = vs.voxel_size
    g = vs.grid
    occ = g.occupancy if occ is None else occ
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


def _width_axes(vs: VoxelSet, centre: np.ndarray, axis: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Returns (u_w, width, depth): of u and axis × u the direction along which the torso's run
    of occupied voxels at centre is the longer (``_half_width``), and the runs along it and
    across it. The principal axes of a template's voxels do not tell the torso's width from its
    depth while the template lies inside the torso (its cross-section is then the template's
    own, round), and a run measured along the depth is no width."""
    v = np.cross(axis, u)
    wu, wv = _half_width(vs, centre, axis, u), _half_width(vs, centre, axis, v)
    return (u, wu, wv) if wu >= wv else (v, wv, wu)


@dataclass(frozen=True, eq=False)
class HeadFound:
    """Step 1: the head. centre, neck (3,) world (m); axis (3,) unit, neck -> centre; mask (M,)
    bool, its voxels; H0, H2 its measured radius and half-length (m)."""

    centre: np.ndarray
    neck: np.ndarray
    axis: np.ndarray
    mask: np.ndarray
    H0: float
    H2: float


@dataclass(frozen=True, eq=False)
class TorsoFit:
    """Step 2 (stature) and 3 (torso). template: the grown torso (``templates.Template``,
    anchored at the neck, axis down the body); mask (M,) bool, its voxels; rest (K,) indices of
    the non-head voxels; centre (3,) the torso centroid; up (3,) = -template.axis; lam (3,) the
    measured half-dimensions λT0 <= λT1 <= λT2; stature (m, along ``up``); lam_avg (3,) the
    average torso's half-dimensions for the first stature estimate (it caps the growth)."""

    template: tp.Template
    mask: np.ndarray
    rest: np.ndarray
    centre: np.ndarray
    up: np.ndarray
    lam: tuple
    stature: float
    lam_avg: np.ndarray


def head_dimensions(vs: VoxelSet, centre: np.ndarray, neck: np.ndarray, head_min_diameter: float,
                    head_max_diameter: float) -> tuple[float, float] | None:
    """Returns the head's (radius λH0, half-length λH2) from its cross-section profile along
    neck -> centre (``head.head_profile``; the radius at most the half-length), None where there is
    no profile or the half-length lies outside a quarter of the smallest to three quarters of the
    largest head diameter (step 1, ``head_profile``; ``body_measures.measure_head`` measures it
    again while tracking)."""
    prof = head_profile(vs, centre, neck, head_max_diameter / 2)
    if prof is None or not 0.25 * head_min_diameter <= prof[1] <= 0.75 * head_max_diameter:
        return None
    return min(prof[0], prof[1]), prof[1]


def find_head_part(vs: VoxelSet, head_min_diameter: float, head_max_diameter: float,
                   switches: TrackerConfig) -> HeadFound | None:
    """Returns the head (step 1) found over the whole volume, or None when there is none."""
    sw = switches
    s = vs.voxel_size
    head = find_head(vs, head_min_diameter / 2, head_max_diameter / 2, up=UP, centre_cuts=sw.head_centre_cuts)
    if head is None or head.neck is None or head.mask.sum() < MIN_LIMB_VOXELS:
        return None
    neck = head.neck
    h_axis = head.centre - neck
    if np.linalg.norm(h_axis) < 1e-6:
        return None
    h_axis /= np.linalg.norm(h_axis)
    hp = vs.pts[head.mask]
    dims = head_dimensions(vs, head.centre, neck, head_min_diameter, head_max_diameter) if sw.head_profile else None
    if dims is not None:
        H0, H2 = dims
    else:                                                       # the paper's extent
        H2 = 0.5 * (float(np.max((hp - neck) @ h_axis)) + 0.5 * s)
        H0 = min(float(np.sqrt(2.5 * np.mean(np.sum((hp - neck - np.outer((hp - neck) @ h_axis, h_axis)) ** 2, 1)))), H2)
    return HeadFound(centre=head.centre, neck=neck, axis=h_axis, mask=head.mask, H0=H0, H2=H2)


def fit_torso(vs: VoxelSet, head: HeadFound, switches: TrackerConfig) -> TorsoFit | None:
    """Returns the torso (steps 2 and 3): the average template fitted at the neck, then shrunk
    and grown, and the stature; None when too few voxels are left besides the head."""
    s = vs.voxel_size
    pts = vs.pts
    neck = head.neck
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
    t_fit, in_fit = tp.fit(rp, tp.Template(neck, a0, tp.perpendicular(a0), 2 * lam_torso[2], lam_torso[1],
                                           lam_torso[1]))
    caps = dict(max_length=2.5 * lam_torso[2], max_r_u=anth.WIDTH_CAP * lam_torso[1],
                max_r_v=anth.WIDTH_CAP * lam_torso[0],
                min_length=anth.LENGTH_FLOOR * 2 * lam_torso[2] if switches.torso_length_floor else 0.0)
    small = tp.Template(neck, t_fit.axis, t_fit.u, 0.5 * lam_torso[2], 0.25 * lam_torso[1] + s,
                        0.25 * lam_torso[1] + s)
    bound = dict(caps)
    if switches.torso_growth_bound:
        u0, _ = tp.cross_section_axes(rp, t_fit, in_fit)
        _, w0, d0 = _width_axes(vs, neck + lam_torso[2] * t_fit.axis, t_fit.axis, u0)
        if 0.0 < w0 <= caps["max_r_u"]:
            bound["max_r_u"] = w0 + s
        if 0.0 < d0 <= caps["max_r_v"]:
            bound["max_r_v"] = d0 + s
    t_g, in_torso = tp.grow(rp, small, s, elliptic=True, **bound)
    if bound != caps:           # the length reached, growth goes on to the caps
        t_g, in_torso = tp.grow(rp, t_g, s, elliptic=True, **caps)
    axis = t_g.axis
    up = -axis
    ext = pts @ up
    stature = float(ext.max() - ext.min() + s)
    torso_mask = np.zeros(vs.M, bool)
    torso_mask[rest[in_torso]] = True
    t_centre = neck + 0.5 * t_g.length * axis
    w = 0.0
    if switches.torso_width_run:
        u_w, w, _ = _width_axes(vs, t_centre, axis, t_g.u)
        if u_w is not t_g.u:            # the same ellipse, its half-axes named along the width
            t_g = tp.Template(t_g.anchor, axis, u_w, t_g.length, t_g.r_v, t_g.r_u)
    r_u = t_g.r_u
    low = r_u - s if switches.torso_width_fine else r_u
    if low < w <= anth.WIDTH_CAP * lam_torso[1]:
        r_u = w
    lamT = tuple(sorted((t_g.r_v, r_u)) + [max(t_g.length / 2, r_u, t_g.r_v)])
    return TorsoFit(template=t_g, mask=torso_mask, rest=rest, centre=t_centre, up=up, lam=lamT,
                    stature=stature, lam_avg=lam_torso)


def orient(vs: VoxelSet, torso: TorsoFit, limbs: list[Limb]) -> tuple[np.ndarray, list[Limb]]:
    """Returns (R_world_torso (3, 3), the limbs with their side): the facing direction from the
    feet (else the knees), left-right from the shoulders (else hips, else the torso's wider
    cross-section axis), module docstring step 4."""
    s = vs.voxel_size
    pts = vs.pts
    up, axis, stature = torso.up, torso.template.axis, torso.stature
    # facing direction: feet forward of the shins, else knees; left = up x forward. A leg's
    # foot is its voxels within an ankle height of its lowest one, the shin the next two ankle
    # heights up; the foot reaches forward of the ankle (Winter: foot 0.152 H long, the ankle
    # over its back third). (Measuring the foot beyond the calf's far end along the calf's
    # axis failed where the thigh template grew to the ankle: the calf found was the foot.)
    legs = [L for L in limbs if L.kind == "leg"]
    fwd = np.zeros(3)
    h_ankle = anth.ANKLE_HEIGHT_FRACTION * stature
    for L in legs:
        lp = pts[L.mask]
        hgt = lp @ up
        hgt = hgt - hgt.min()
        foot, shin = hgt <= h_ankle, (hgt > h_ankle) & (hgt <= 3 * h_ankle)
        if foot.sum() >= 2 and shin.sum() >= 2:
            off = lp[foot].mean(axis=0) - lp[shin].mean(axis=0)
            fwd += off - (off @ up) * up
    if np.linalg.norm(fwd) < 1e-3:
        for L in legs:                      # a bent knee points forward
            bend = L.upper_axis - L.lower_axis
            fwd += bend - (bend @ up) * up
    # left-right is the line through the two shoulders (else hips, else the torso's wider
    # cross-section axis); the feet / knees only pick the sign of forward
    lateral = torso.template.u
    for kind in ("arm", "leg"):
        pair = [L.joint for L in limbs if L.kind == kind]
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
    sided = [replace(L, side="l" if (L.joint - torso.centre) @ R_torso[:, 1] > 0 else "r") for L in limbs]
    return R_torso, sided


#: ``legs_complete``: the least length of a leg (thigh + calf) acquisition accepts, as a
#: fraction of what the table's proportions make of the torso and head measured with it. The
#: proportions vary between people by ``anthropometry.LENGTH_CV`` of each segment, about 6 % of
#: the ratio; a leg at 0.65 of it lies six of those below, and a hull that lost its lower legs
#: gives about half. Measured on the first frames of held-out and shipped captures (205 runs,
#: clean and with 2 px noise): 0.75 to 1.34, 5 % of them below 0.85; noise.toml's 4 px rows, the
#: calves eroded away: 0.46-0.51 in 6 of 9
LEG_COMPLETE_FRACTION = 0.65


def legs_complete(head: HeadFound, torso: TorsoFit, limbs: list[Limb]) -> bool:
    """Returns whether every leg found is long enough to be a whole leg for this torso and head
    (beyond the paper, switch ``complete_legs``): its thigh + calf (``fit_limb``'s lengths, the
    sole's ankle height left out) at least ``LEG_COMPLETE_FRACTION`` of the table's
    (thigh + calf) / (torso + head) times the measured torso length + head length (neck to top).

    A visual hull whose silhouettes were eroded in one view loses a thin part in every view: in
    noise.toml's 4 px rows the calves and feet of the first frame were gone in two of nine
    runs, the feet then could not tell the facing, and the model acquired there was short-legged
    and turned round for the whole run (MPJPE 370-390 mm). Without legs nothing is refused
    (acquisition then uses the table's)."""
    f = anth.LENGTH_FRACTION
    expected = (f["thigh"] + f["calf"]) / (f["torso"] + f["head"]) * (2.0 * torso.lam[2] + 2.0 * head.H2)
    return all(L.upper_length + L.lower_length >= LEG_COMPLETE_FRACTION * expected
               for L in limbs if L.kind == "leg")


def dimensions(head: HeadFound, torso: TorsoFit, limbs: list[Limb]) -> tuple[BodyModel, dict]:
    """Returns (body, lengths): the symmetric mean of what was measured, average values where
    nothing was; lengths by the network's hidden-node names (m, None where unmeasured)."""
    stature = torso.stature
    lamT = torso.lam
    H0, H2 = head.H0, head.H2
    lam = {"torso": lamT, "head": (H0, H0, max(H2, H0))}
    lengths_m: dict[str, float | None] = {"Torso": float(2 * lamT[2])}
    for kind, up_key, low_key, nu, nl in (("arm", "upper_arm", "lower_arm", "UpperArm", "LowerArm"),
                                          ("leg", "thigh", "calf", "Thigh", "Calf")):
        Ls = [L for L in limbs if L.kind == kind]
        lengths_m[nu] = float(np.mean([L.upper_length for L in Ls])) if Ls else None
        lengths_m[nl] = float(np.mean([L.lower_length for L in Ls])) if Ls else None
        U = (np.mean([L.upper_radius for L in Ls]) if Ls else anth.RADIUS_FRACTION[up_key] * stature,
             lengths_m[nu] or anth.LENGTH_FRACTION[up_key] * stature)
        W = (np.mean([L.lower_radius for L in Ls]) if Ls else anth.RADIUS_FRACTION[low_key] * stature,
             lengths_m[nl] or anth.LENGTH_FRACTION[low_key] * stature)
        for side in "lr":
            lam[f"{side}_{up_key}"] = (min(U[0], U[1] / 2),) * 2 + (U[1] / 2,)
            lam[f"{side}_{low_key}"] = (min(W[0], W[1] / 2),) * 2 + (W[1] / 2,)
    return BodyModel(lam=tuple(tuple(float(v) for v in lam[p]) for p in PART_NAMES)), lengths_m


#: each limb kind's point names: proximal joint, upper centroid, middle joint, lower centroid, end
_LIMB_POINTS = {"arm": ("shoulder", "upper_arm", "elbow", "lower_arm", "hand"),
                "leg": ("hip", "thigh", "knee", "calf", "foot")}


def measured_points(head: HeadFound, torso: TorsoFit, limbs: list[Limb],
                    body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """Returns (z (23, 3), measured (23,) bool): the points the acquisition measured."""
    z = np.zeros((len(POINT_NAMES), 3))
    meas = np.zeros(len(POINT_NAMES), bool)
    put = {"head_c": head.centre, "neck": head.neck,
           "torso_c": head.neck + body.lam[PART_INDEX["torso"]][2] * torso.template.axis}
    for L in limbs:
        sd, names = L.side, _LIMB_POINTS[L.kind]
        put[f"{sd}_{names[0]}"] = L.joint
        put[f"{sd}_{names[1]}_c"] = L.joint + 0.5 * L.upper_length * L.upper_axis
        put[f"{sd}_{names[2]}"] = L.elbow
        put[f"{sd}_{names[3]}_c"] = L.elbow + 0.5 * L.lower_length * L.lower_axis
        put[f"{sd}_{names[4]}"] = L.elbow + L.lower_length * L.lower_axis
    for name, p in put.items():
        z[POINT_INDEX[name]] = p
        meas[POINT_INDEX[name]] = True
    return z, meas


def initial_pose(body: BodyModel, z: np.ndarray, meas: np.ndarray, R_torso: np.ndarray,
                 ekf_kwargs: dict) -> EKF:
    """Returns the EKF fitted to the measured points from the torso frame with zero angles
    (step 6): its x is the valid initial posture, its P the covariance after one last update."""
    x0 = np.zeros(N_STATE)
    x0[T] = z[POINT_INDEX["torso_c"]]
    x0[Q] = matrix_to_quat(R_torso)
    P0 = np.diag(np.concatenate([np.full(3, 0.05 ** 2), np.full(4, 0.1 ** 2), np.full(16, 1.0)]))
    ekf = EKF(x0, P0, **ekf_kwargs)
    for _ in range(FIT_ROUNDS):
        ekf.update(body, z, meas, iterations=3)
        ekf.reset(ekf.x, P0)
    return ekf


def acquire(vs: VoxelSet, *, head_min_diameter: float, head_max_diameter: float,
            ekf_kwargs: dict, switches: TrackerConfig) -> Acquired | None:
    """Returns the acquired model of one frame, or None when no person can be made out.

    The steps of the module docstring in order: ``find_head_part``, ``fit_torso``,
    ``find_limbs``, ``place_joints``, ``fit_limb`` for each, ``orient``, ``dimensions``,
    ``measured_points`` and ``initial_pose``.

    switches : a resolved ``TrackerConfig``; its ``head_profile``, ``head_centre_cuts``,
    ``torso_width_run``, ``joined_limbs`` and ``joint_on_limb_axis`` turn the additions beyond
    the paper on or off (module docstring).
    ekf_kwargs : the EKF's parameters (``tracker.ekf.ekf_params``).
    """
    if vs.M < 50:
        return None
    head = find_head_part(vs, head_min_diameter, head_max_diameter, switches)
    if head is None:
        return None
    torso = fit_torso(vs, head, switches)
    if torso is None:
        return None
    limbs, _ = find_limbs(vs, head, torso, switches)
    limbs = [fit_limb(vs, L, torso.stature) for L in place_joints(vs, limbs, switches)]
    if switches.complete_legs and not legs_complete(head, torso, limbs):
        return None
    R_torso, limbs = orient(vs, torso, limbs)
    body, lengths_m = dimensions(head, torso, limbs)
    z, meas = measured_points(head, torso, limbs, body)
    ekf = initial_pose(body, z, meas, R_torso, ekf_kwargs)
    x = ekf.x
    ekf.update(body, z, meas, iterations=1)
    stature = upright_stature(body, x, torso.up, torso.stature) if switches.stature_upright else torso.stature
    return Acquired(body=body, x=x, P=ekf.P, points=z, measured=meas, lengths=lengths_m,
                    height_m=stature - 2 * body.lam[PART_INDEX["head"]][2], stature_m=stature)


def upright_stature(body: BodyModel, x: np.ndarray, up: np.ndarray, stature: float) -> float:
    """Returns the stature standing straight (m): stature, the body's extent along up (3,) in
    the pose x (23,) of body, plus what that pose lowers the head by its legs (module docstring,
    step 6): the smaller over the legs of the straight leg's length (hip to knee to ankle) less
    its hip-to-ankle extent along up, never negative."""
    p = model_points(body, x)
    drops = []
    for side in ("l", "r"):
        hip, knee, ankle = (p[POINT_INDEX[f"{side}_{joint}"]] for joint in ("hip", "knee", "foot"))
        straight = np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee)
        drops.append(straight - float((hip - ankle) @ np.asarray(up, float)))
    return stature + max(min(drops), 0.0)
