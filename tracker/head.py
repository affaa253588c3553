"""Locating the head with the spherical-crust template (paper section 3, Fig. 4, and 4.1).

The crust is the shell between an inner radius r_in and an outer radius r_out. Its centre is
put where it holds the most *surface* voxels; the voxels inside the outer sphere are the
head, the centre is recomputed as their mean, and the neck is the mean of the head voxels
that touch a non-head body voxel (26-neighbourhood).

Choices where the paper is silent
---------------------------------
(and one change and one addition, marked). The open-bin score below *replaces* the paper's raw
count rather than adding to it, so it has no switch: with the raw count the crust settles on
the chest (measured below) and neither profile would find a head at all.

* The raw count "surface voxels in the crust" does not single out the head on our bodies: a
  centre in the chest or between the thighs sees as many surface voxels in a crust of head size
  (measured: chest 251 vs head 196 at 25 mm). What makes the head a head is that it is a *ball*:
  in most directions from its centre there is surface in the crust *and free space just beyond
  it*. The score therefore splits the directions from a candidate centre into 26 bins (the
  26-neighbour directions) and counts the "open" bins: at least one surface voxel in the crust
  and no occupied voxel in the collar shell just outside it (r_out .. r_out + collar, collar =
  max(1.5 voxels, 0.3 r_out)). Ties are broken by the paper's count of surface voxels in the
  crust. This is orientation-free (no "up" is assumed) ...
* ... except at acquisition (a search of the whole volume), where the caller may give the
  world's up direction (the carving's frame has z up and the floor at z = 0; the paper
  acquires a standing person). The head is then the highest of the candidates within
  ``UPRIGHT_MARGIN`` = 2 open bins of the best: a small head (CMU subject, radius 77 mm)
  under a crust sized for the largest head sees its shoulders in the collar and scores 19,
  while a foot, open below, or a bent knee scored 20-21 on its visual hull.
* With up given, the candidates are restricted to the upper half of the voxels' extent along
  up: a standing, sitting or dancing person's head lies there, and the feet, knees and legs,
  the other ball-like ends and open places, lie below. Measured: on the 30 mm visual hull
  of the acquisition pose a straight leg's middle scored 20 open bins, the head 18, and the
  search picked the knee; tracking's whole-volume fallback of a dance with the hands over
  the head (which fill the collar above it) picked a foot 1.09 m away. (Also tried: a head
  must be open upward; it added nothing to this restriction and, by a different choice
  among equally good head centres, changed one acquisition for the worse.)
* Candidate centres are occupied voxel centres (the head centre lies inside the head): every
  other voxel in each axis over the whole volume (acquisition) or within ``search_radius`` of
  the predicted head centre (tracking), then every voxel next to the ``REFINE_TOP`` = 5 best
  (coarse to fine: a head is several voxels across, so the coarse lattice cannot miss it).
* The crust is widened by one voxel inward and half a voxel outward: voxel centres of a
  surface lie up to a voxel inside the true surface.
* The head voxels are those inside the outer sphere; the centre is recomputed as their mean
  and the sphere re-cut once around it (the paper's "true centre recomputed from those voxels").
  These labels and the neck (the mean of the head voxels touching the rest) are the paper's.
* Beyond the paper (switch ``TrackerConfig.head_centre_cuts``): the *centre* is then
  recomputed from the head proper: the outer sphere (it must cover the
  whole head) also holds neck and, when the head is tilted onto a shoulder, shoulder voxels,
  which pulled the mean toward them (measured: 12.7 mm low on the upright CMU subject at 25 mm,
  26-29 mm with the head lying sideways; 20-26 mm on every kind at 30 mm). Two cuts, each
  iterated ``NECK_CUT_ITERATIONS`` = 3 times (each pass moves the centre toward the true one,
  so the next cut is closer to the head's true boundary):
  (1) the voxels farther than r_out (half the head length) from the centre toward the neck are
  dropped (the head ends there along its axis); (2) for every direction bin that is *closed*
  (collar occupied: the body continues there) the voxels farther than (r_in + r_out) / 2, the
  head's mean half-dimension, along that direction are dropped. Open directions, the head's
  free surface, are never cut, so a ball's centre is unmoved. The head is centrally symmetric,
  so cutting it alike on the neck side leaves its mean near the centre. Measured with the
  humanoid's geom voxels, 50 frames of each kind (head within 2 cm): 20 mm bvh 98 -> 100 %;
  25 mm bvh 96 -> 100 %; 30 mm bvh 0 -> 94 %, dance 28 -> 100 %, jump and sit 70 -> 100 %; the
  other kinds stay at 100 % (mean error at 25 mm 1.5-3.1 -> 1.0-3.7 mm, max <= 7.2 mm).
* Beyond the paper (switch ``TrackerConfig.neck_cone``; issue 13): while tracking, the neck is
  the mean of the head's border voxels seen from the head's centre within ``NECK_CONE_DEG`` =
  45 deg of the predicted neck direction (centre to neck), of the whole border when none is.
  The neck is where the head meets the trunk, below it along the head's axis; arms raised
  beside the head, and the hull's ghost volume between them and the head, touch it at the
  level of its centre, and the whole border's mean rose with them (a dance with the hands over
  the head: from 8 to 97 mm off, 18 mm below the centre, and the torso hung from it 90 mm high,
  the legs after it). The neck of a head on its neck lies within about 30 deg of its axis
  (a neck 55 mm in radius cut 110-135 mm from the centre), so the cone leaves it whole with a
  prediction 15 deg off.
* Beyond the paper, off by default (``TrackerConfig.neck_border_top``; issue 14, the bowed
  head): the neck is the mean of the head's border voxels within ``NECK_TOP_VOXELS`` = 1.5
  voxels of the top, along the torso's predicted up axis, of the border voxels not above the
  head's centre, not of the whole border. The neck is the top of the torso; the other places a
  bowed head touches the body (a chin on the chest) lie lower along it, and hands on the head
  touch it from above the centre. Measured on two head_bow captures (25 mm, the humanoid's
  true neck): upright 6-7 mm either way; bowed to 70 deg the border grows from about 16 to 90
  voxels and its mean lies 67 mm from the neck, toward the chin, and the torso hung from it
  follows (neck flexion tracked 37-43 deg off); its top's mean lies 13-25 mm from it. Tracked:
  neck flexion 37.4 -> 3.2 deg and 43.4 -> 7.7 deg off while bowed, MPJPE 29.9 -> 25.3 and
  40.0 -> 36.8 mm. Off by default because held-out captures get worse: dance 23.7 -> 32.4 and
  18.6 -> 21.2 mm (the top of the whole border, without the "not above the centre" rule: 43.7
  and 30.4), jump 44.9 -> 52.5 (and 24.5 -> 23.7); run, walk and sit within 0.4 mm. Tried first: the border voxels near the predicted neck:
  right on one capture, but the prediction then fed itself and drifted 40 mm on the other,
  before the head was even bowed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .voxels import VoxelSet

__all__ = ["HeadResult", "find_head", "head_profile", "in_cone", "UP"]

REFINE_TOP = 5
#: most (candidate, offset) pairs the crust score holds at once (``_scores``): its memory is
#: bounded, and a chunk of 32 K pairs (about 0.6 MB of look-up addresses) stays in cache (with
#: the 4 M pairs of issue 11 the look-ups at 25 mm took about twice as long)
SCORE_CHUNK_ELEMENTS = 1 << 15
UP = np.array([0.0, 0.0, 1.0])          # the world's up (voxel grids: z up, floor at z = 0)
UPRIGHT_MARGIN = 2.0
NECK_CUT_ITERATIONS = 3      # passes of each centre cut (module docstring)
NECK_TOP_VOXELS = 1.5        # the neck: the head's border voxels this near its top (voxels)
NECK_CONE_DEG = 45.0         # the neck: the head's border voxels this near its predicted direction
_DIRS = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                  if (i, j, k) != (0, 0, 0)], dtype=float)
_DIRS /= np.linalg.norm(_DIRS, axis=1)[:, None]



@dataclass(frozen=True)
class HeadResult:
    """centre (3,), neck (3,) or None, mask (M,) bool head voxels, score (crust count),
    open_bins: how many of the 26 directions are open (see the module docstring)."""

    centre: np.ndarray
    neck: np.ndarray | None
    mask: np.ndarray
    score: float
    open_bins: int = 0


def find_head(vs: VoxelSet, r_in: float, r_out: float, *, near: np.ndarray | None = None,
              search_radius: float = 0.0, exclude: np.ndarray | None = None,
              label_radius: float | None = None, up: np.ndarray | None = None,
              centre_cuts: bool = True, neck_up: np.ndarray | None = None,
              neck_dir: np.ndarray | None = None) -> HeadResult | None:
    """Returns the head found by the crust template, or None when there are no candidates.

    r_in, r_out : crust radii (m); near : predicted centre (3,) to search around, or None for
    the whole volume; exclude : (M,) bool voxels never taken as a candidate centre;
    label_radius : radius of the sphere whose voxels are the head (default r_out). It must
    cover the whole head, or the top of the head counts as "non-head" and pulls the neck up.
    up : the world's up direction, or None. When given, the centre is the highest (along up)
    of the candidates scoring within ``UPRIGHT_MARGIN`` open bins of the best (module
    docstring). centre_cuts : recompute the centre from the head proper (module docstring; beyond
    the paper, switch ``TrackerConfig.head_centre_cuts``); False: the head sphere's mean.
    neck_up : the torso's up direction (3,), or None: the neck is then the mean of the head's
    border voxels within ``NECK_TOP_VOXELS`` voxels of the top along it of those not above the
    head's centre, not of the whole border (module docstring; ``TrackerConfig.neck_border_top``).
    neck_dir : the predicted direction (3,) from the head's centre to its neck, or None: the neck
    is then the mean of the border voxels seen from the centre within ``NECK_CONE_DEG`` of it
    (module docstring; ``TrackerConfig.neck_cone``).
    """
    if vs.M == 0:
        return None
    s = vs.voxel_size
    rin, rout = max(r_in - s, 0.0), r_out + 0.5 * s
    rcol = rout + max(1.5 * s, 0.3 * rout)
    box, R = _state_box(vs, rcol)
    allowed = np.ones(vs.M, bool) if exclude is None else ~exclude
    region = allowed
    if near is not None:
        region = allowed & (vs.distances(near) <= search_radius)
    if up is not None:
        h = vs.pts @ np.asarray(up, float)
        upper = region & (h >= 0.5 * (h.min() + h.max()))
        region = upper if upper.any() else region
    coarse = region & (((vs.idx[:, 0] | vs.idx[:, 1] | vs.idx[:, 2]) & 1) == 0)
    cand = np.flatnonzero(coarse if coarse.any() else region)
    if cand.size == 0:
        return None
    score, crust = _scores(vs, box, R, cand, rin, rout, rcol)
    # refine around the best coarse candidates at full resolution
    order = np.argsort(-score)[:REFINE_TOP]
    if up is not None:
        close = np.flatnonzero(score >= score.max() - UPRIGHT_MARGIN)
        order = np.concatenate([order, close[np.argsort(-(vs.pts[cand[close]] @ np.asarray(up, float)))[:REFINE_TOP]]])
    # every voxel within 1.8 voxels of a top candidate: its 26-neighbourhood (sqrt(3) < 1.8 < 2)
    top = cand[order]
    near_top = np.concatenate([top, vs.neighbours_of(top, 26).ravel()])
    near_top = np.unique(near_top[near_top >= 0])
    cand = near_top[region[near_top]]
    score, crust = _scores(vs, box, R, cand, rin, rout, rcol)
    best = int(np.argmax(score))
    if up is not None:
        close = np.flatnonzero(score >= score[best] - UPRIGHT_MARGIN)
        best = int(close[np.argmax(vs.pts[cand[close]] @ np.asarray(up, float))])
    centre = vs.pts[cand[best]]
    # head voxels: inside the outer sphere; centre recomputed; sphere re-cut once around it
    r_lab = r_out if label_radius is None else label_radius
    mask = vs.distances(centre) <= r_lab
    centre = vs.pts[mask].mean(axis=0)
    mask = vs.distances(centre) <= r_lab
    if mask.any():
        centre = vs.pts[mask].mean(axis=0)
    border = vs.touching(mask, ~mask)
    neck = _neck(vs.pts[border], centre, neck_up, s, neck_dir) if border.any() else None
    if centre_cuts:
        if neck is not None:
            centre = _centre_above_neck(vs.pts, mask, centre, neck, r_out)
        centre = _centre_free_of_body(vs, box, R, mask, centre, 0.5 * (r_in + r_out), rout, rcol)
    return HeadResult(centre, neck, mask, float(crust[best]), int(score[best]))


def _neck(border: np.ndarray, centre: np.ndarray, up: np.ndarray | None, s: float,
          cone: np.ndarray | None = None) -> np.ndarray:
    """Returns the neck: the mean of the border voxels (B, 3), or with up (3,) of those within
    NECK_TOP_VOXELS voxels of the top along it of the border voxels not above the head's
    centre (3,) (all of them when none is); with cone (3,), a direction, of the border voxels
    seen from the centre within NECK_CONE_DEG of it (all of them when none is) before that."""
    if cone is not None:
        inside = in_cone(border - centre, cone)
        if inside.any():
            border = border[inside]
    if up is None:
        return border.mean(axis=0)
    u = np.asarray(up, float) / np.linalg.norm(up)
    h = border @ u
    below = h <= float(centre @ u)                   # hands on the head touch it from above
    if below.any():
        border, h = border[below], h[below]
    return border[h >= h.max() - NECK_TOP_VOXELS * s].mean(axis=0)


def in_cone(d: np.ndarray, direction: np.ndarray, half_angle_deg: float = NECK_CONE_DEG) -> np.ndarray:
    """Returns (N,) bool: whether each offset d (N, 3) lies within half_angle_deg of direction (3,)."""
    c = np.asarray(direction, float) / np.linalg.norm(direction)
    return d @ c >= np.cos(np.radians(half_angle_deg)) * np.linalg.norm(d, axis=1)


def head_profile(vs: VoxelSet, centre: np.ndarray, neck: np.ndarray,
                 reach: float) -> tuple[float, float] | None:
    """Returns the head's (radius λH0, half-length λH2) in m from its cross-section profile, or
    None when the profile does not show a head on a neck.

    The model's head is an ellipsoid of revolution whose lower end is the neck joint. Along
    its axis (neck → centre) its cross-section area is a parabola whose two roots are its
    ends. The voxels within ``reach`` of the axis are counted in slabs one voxel thick, from
    the top down; the narrowest slab below the centre (within 0.25 m) is the neck, which still
    holds the head's lower tip; a parabola fitted (least squares) to the counts of the slabs
    from the top down to it gives the two ends, to a fraction of a voxel, and at its vertex
    the widest cross-section, π λH0² (slab count x voxel area). (The paper's extent
    from the neck point, the mean of the head sphere's voxels touching the body, is biased by
    a voxel or more: the fixed sphere cuts a large head above its neck joint and reaches a
    small head's shoulders. Measured on the acquisition pose of three Fig. 11 statures x two
    seeds at 20, 25 and 30 mm: mean |error| 12.0 % -> 3.7 %, worst 20.8 % -> 7.0 %, within
    5 % in 2 -> 14 of 18; stopping the fit above the narrowest slab: 3.6 %, worst 10.7 %. The
    radius on the same 18: 0-7 mm over the truth, where sqrt(5/2 mean d⊥²) of the head
    sphere's voxels was 2-16 mm over, most for the small head whose sphere holds shoulders.)
    """
    s = vs.voxel_size
    ax = np.asarray(centre, float) - np.asarray(neck, float)
    n = float(np.linalg.norm(ax))
    if n < 1e-9:
        return None
    ax /= n
    p = vs.pts - centre
    h = p @ ax
    near = np.linalg.norm(p - np.outer(h, ax), axis=1) <= reach
    if not near.any():
        return None
    top = float(h[near].max())
    levels = top - s * np.arange(int((top + 0.3) / s) + 1)
    counts = np.histogram(h[near], bins=np.concatenate([levels[::-1] - s / 2, [top + s / 2]]))[0][::-1]
    below = np.flatnonzero((levels <= 0.0) & (levels >= -0.25))
    if below.size == 0:
        return None
    i_neck = int(below[np.argmin(counts[below])])
    if i_neck < 3:
        return None
    g, b, c = np.polyfit(levels[:i_neck + 1], counts[:i_neck + 1], 2)
    disc = b * b - 4.0 * g * c
    if g >= 0.0 or disc <= 0.0:
        return None
    widest = c - b * b / (4.0 * g)                  # the parabola's vertex, in voxels per slab
    return float(s * np.sqrt(widest / np.pi)), float(np.sqrt(disc) / (2.0 * abs(g)))


def _centre_above_neck(pts: np.ndarray, mask: np.ndarray, centre: np.ndarray, neck: np.ndarray,
                       half_length: float) -> np.ndarray:
    """Returns the head centre recomputed from the head voxels on the head's side of the cut
    plane ``half_length`` from the centre toward the neck (module docstring)."""
    hp = pts[mask]
    for _ in range(NECK_CUT_ITERATIONS):
        u = neck - centre
        n = np.linalg.norm(u)
        if n == 0:
            break
        core = (hp - centre) @ (u / n) <= half_length
        if not core.any():
            break
        centre = hp[core].mean(axis=0)
    return centre


def _state_box(vs: VoxelSet, rcol: float) -> tuple[np.ndarray, int]:
    """Returns (box, R): the voxels' states (0 empty, 1 occupied, 2 surface) in ``vs.lookup``'s
    box padded by R empty voxels on every side (uint8), R the stencil's reach (``_stencil``)."""
    R = int(np.max(np.abs(_stencil(vs.voxel_size, rcol)[0]), initial=0))
    box = np.zeros(tuple(np.array(vs.lookup.shape) + 2 * R), np.uint8)
    box[tuple((vs.local + R).T)] = 1 + vs.surface()
    return box, R


def _scores(vs: VoxelSet, box: np.ndarray, R: int, cand: np.ndarray, rin: float,
            rout: float, rcol: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns (score, crust count) of candidate voxels ``cand`` (see the module docstring).

    Dense stencil: the lattice offsets in the crust (rin, rout] and in the collar (rout, rcol]
    (``_shells``; those inside rin count for nothing) are looked up in the voxels' state box
    (``_state_box``, padded by R), ``SCORE_CHUNK_ELEMENTS`` (candidate, offset) pairs at a time
    (a chunk stays in cache); a hit is a surface voxel in the crust or an occupied one in the
    collar.
    """
    off, min_state, starts, groups, n_crust = _shells(vs.voxel_size, rin, rout, rcol)
    strides = np.array([box.shape[1] * box.shape[2], box.shape[2], 1])
    flat, steps = box.ravel(), off @ strides
    n = len(cand)
    # each candidate's counts are its own, so chunking changes no result, only the memory
    rows = max(1, SCORE_CHUNK_ELEMENTS // max(len(steps), 1))
    crust = np.empty(n, np.int64)
    hit_bins = np.zeros((n, 52), bool)                    # crust bins, then collar bins
    for a in range(0, n, rows):
        c = cand[a:a + rows]
        hit = flat[((vs.local[c] + R) @ strides)[:, None] + steps[None, :]] >= min_state   # (m, K)
        crust[a:a + len(c)] = np.count_nonzero(hit[:, :n_crust], axis=1)
        if len(groups) == 52:
            hit_bins[a:a + len(c)] = np.logical_or.reduceat(hit, starts, axis=1)
        elif len(groups):                                 # a shell too thin for some bins
            hit_bins[a:a + len(c), groups] = np.logical_or.reduceat(hit, starts, axis=1)
    open_bins = np.count_nonzero(hit_bins[:, :26] & ~hit_bins[:, 26:], axis=1).astype(np.int64)
    tie = crust / (crust.max() + 1.0)
    return open_bins + tie, crust


_SHELLS: dict = {}


def _shells(s: float, rin: float, rout: float, rcol: float):
    """Returns (offsets (K, 3) int, the state each must reach to count (K,) uint8, the first
    column of each non-empty (shell, direction bin) group, those groups (of 52: the crust's 26
    bins, then the collar's), how many offsets are the crust's): the stencil's offsets
    (``_stencil``) in the crust (rin, rout] (a hit: a surface voxel, state 2) then in the collar
    (rout, rcol] (a hit: any occupied voxel, state 1), each shell's by direction bin and
    within a bin by address (the look-ups then walk the box in order)."""
    key = (round(s, 9), round(rin, 9), round(rout, 9), round(rcol, 9))
    if key not in _SHELLS:
        off, dist, dbin = _stencil(s, rcol)
        k = np.flatnonzero(dist > rin)
        group = dbin[k] + 26 * (dist[k] > rout)
        order = np.lexsort((off[k, 2], off[k, 1], off[k, 0], group))
        k, group = k[order], group[order]
        groups, starts = np.unique(group, return_index=True)
        _SHELLS[key] = (off[k], np.where(group >= 26, 1, 2).astype(np.uint8), starts, groups,
                        int(np.sum(group < 26)))
    return _SHELLS[key]


_STENCILS: dict = {}


def _stencil(s: float, rcol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (offsets (K, 3) int, distance (K,) m, direction bin (K,)) within rcol."""
    key = (round(s, 9), round(rcol, 9))
    if key not in _STENCILS:
        R = int(np.ceil(rcol / s))
        g = np.arange(-R, R + 1)
        off = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        dist = np.linalg.norm(off, axis=1) * s
        keep = (dist <= rcol) & (dist > 0)
        off, dist = off[keep], dist[keep]
        dbin = np.argmax(off @ _DIRS.T, axis=1)
        _STENCILS[key] = (off, dist, dbin)
    return _STENCILS[key]



def _centre_free_of_body(vs: VoxelSet, box: np.ndarray, R: int, mask: np.ndarray, centre: np.ndarray,
                         cut: float, rout: float, rcol: float) -> np.ndarray:
    """Returns the head centre recomputed from the head voxels within ``cut`` of the centre
    along every closed direction bin (collar occupied: the body continues there), iterated
    ``NECK_CUT_ITERATIONS`` times (module docstring); box, R: the voxels' states (``_state_box``)."""
    off, dist, dbin = _stencil(vs.voxel_size, rcol)
    strides = np.array([box.shape[1] * box.shape[2], box.shape[2], 1])
    flat, step = box.ravel(), off @ strides
    collar = dist > rout
    hp = vs.pts[mask]
    for _ in range(NECK_CUT_ITERATIONS):
        k = vs.nearest(centre)
        nb = flat[(vs.local[k] + R) @ strides + step]
        closed = np.unique(dbin[(nb > 0) & collar])
        if closed.size == 0:
            break
        core = np.all((hp - centre) @ _DIRS[closed].T <= cut, axis=1)
        if not core.any():
            break
        centre = hp[core].mean(axis=0)
    return centre
