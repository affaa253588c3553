"""Cylinder templates anchored at a joint: fitting (paper Fig. 5) and growing (Fig. 7).

A template is a cylinder whose base centre is fixed at an *anchor* (the neck for the torso, a
shoulder or hip for an upper limb part, an elbow or knee for a lower one) and whose axis a
points from the anchor into the part. Its cross-section is an ellipse with half-axes
(r_u, r_v) along two directions (u, v) perpendicular to a; a circle when r_u = r_v.

* ``fit``: the axis is aimed through the centroid of the candidate voxels inside the template,
  repeatedly, until it stops moving (paper: "until the template stops moving"). We stop when
  the axis turns by less than ``FIT_TOL_DEG`` = 0.5° or after ``FIT_MAX_ITER`` = 30 steps.
* ``grow``: from a small template, each dimension (length, radius; for an elliptic template
  then also the wider half-axis r_u alone) is in turn grown by one
  voxel and the growth kept while the newly covered volume is mostly occupied; after each step
  the template is re-fitted (re-aimed), as the paper's Fig. 7 does. "Growth starts including
  empty voxels" is read as: fewer than ``GROW_FILL`` = 0.7 of the voxel cells the growth adds
  are occupied (the added volume is computed analytically: π Δ(r_u r_v L) / s³; a threshold
  below 1 tolerates the staircase of voxelised curved surfaces). A body part's ends are
  rounded (a torso narrows to the neck and to the crotch), so growth of the cross-section is
  judged on the middle of the template only (``GROW_BAND`` = 0.2 .. 0.8 of its length), growth
  of the length on the whole slab it adds.
* The cross-section axes (u, v) of an elliptic template are the principal directions of the
  inside voxels projected on the plane perpendicular to a (u the wider one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Template", "inside", "fit", "grow", "cross_section_axes", "perpendicular"]

FIT_TOL_DEG = 0.5
FIT_MAX_ITER = 30
GROW_FILL = 0.7
GROW_BAND = (0.2, 0.8)
GROW_FILL_LIMB_LENGTH = 0.5


@dataclass(frozen=True)
class Template:
    """anchor (3,), axis (3,) unit, u (3,) unit ⟂ axis, length (m), r_u, r_v (m)."""

    anchor: np.ndarray
    axis: np.ndarray
    u: np.ndarray
    length: float
    r_u: float
    r_v: float

    @property
    def v(self) -> np.ndarray:
        return _cross(self.axis, self.u)

    @property
    def end(self) -> np.ndarray:
        """Returns the centre of the template's far base."""
        return self.anchor + self.length * self.axis


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns a × b of two (3,) vectors (np.cross costs ~10 µs a call; this ~1 µs)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


_FALLBACK_HINTS = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))


def perpendicular(a: np.ndarray, hint: np.ndarray | None = None) -> np.ndarray:
    """Returns a unit vector ⟂ a, as close to ``hint`` as possible (any, when hint is None or ∥ a)."""
    a = a / np.linalg.norm(a)
    for h in ((hint,) if hint is not None else ()) + _FALLBACK_HINTS:
        w = h - (h @ a) * a
        n = np.linalg.norm(w)
        if n > 1e-6:
            return w / n
    raise ValueError("no perpendicular found")


def inside(pts: np.ndarray, t: Template) -> np.ndarray:
    """Returns (N,) bool: points inside template t."""
    return _inside(pts - t.anchor, t)[0]


def _inside(d: np.ndarray, t: Template) -> tuple[np.ndarray, np.ndarray]:
    """Returns ((N,) bool inside template t, (N,) the distances along its axis) of the points'
    offsets d (N, 3) from its anchor."""
    s = d @ t.axis
    pu = d @ t.u
    pv = d @ t.v
    return (s >= 0.0) & (s <= t.length) & ((pu / t.r_u) ** 2 + (pv / t.r_v) ** 2 <= 1.0), s


def _aim(pts: np.ndarray, t: Template, mask: np.ndarray, along: np.ndarray, skip: float = 0.0) -> Template:
    """Returns t aimed through the centroid of the points in mask (along: their distances along
    t's axis, ``_inside``) beyond ``skip``."""
    if skip > 0:
        mask = mask & (along >= skip)
        if mask.sum() < 3:
            return t
    c = np.add.reduce(pts[mask], axis=0) / np.count_nonzero(mask)      # bit for bit .mean(axis=0)
    a = c - t.anchor
    n = np.linalg.norm(a)
    if n < 1e-9:
        return t
    a = a / n
    return Template(t.anchor, a, perpendicular(a, t.u), t.length, t.r_u, t.r_v)


def fit(pts: np.ndarray, t: Template, max_iter: int = FIT_MAX_ITER,
        skip: float = 0.0) -> tuple[Template, np.ndarray]:
    """Returns (fitted template, inside mask): the axis re-aimed through the inside centroid.

    skip : the voxels within this distance of the anchor (along the axis) do not steer the
    axis (a limb's joint is wrapped in flesh the torso template left over, which would pull a
    limb template toward the torso's surface); they are still inside the template.
    """
    d = pts - t.anchor                      # the anchor stays: the offsets serve every step
    mask, along = _inside(d, t)
    cos_tol = np.cos(np.radians(FIT_TOL_DEG))
    for _ in range(max_iter):
        if not mask.any():
            break
        t2 = _aim(pts, t, mask, along, skip)
        moved = float(t2.axis @ t.axis) < cos_tol
        t = t2
        mask, along = _inside(d, t)
        if not moved:
            break
    return t, mask


def cross_section_axes(pts: np.ndarray, t: Template, mask: np.ndarray) -> tuple[np.ndarray, float]:
    """Returns (u, elongation): the wider principal direction ⟂ axis of the masked points and
    the ratio of the principal standard deviations (>= 1; 1 when round or too few points)."""
    if mask.sum() < 5:
        return t.u, 1.0
    pm = pts[mask]
    d = pm - pm.mean(axis=0)
    d = d - np.outer(d @ t.axis, t.axis)
    e1, e2 = t.u, t.v
    d1, d2 = d @ e1, d @ e2
    c12 = np.mean(d1 * d2)
    C = np.array([[np.mean(d1 ** 2), c12], [c12, np.mean(d2 ** 2)]])
    w, V = np.linalg.eigh(C)
    u = V[0, 1] * e1 + V[1, 1] * e2
    if u @ t.u < 0:
        u = -u
    ratio = float(np.sqrt(max(w[1], 1e-12) / max(w[0], 1e-12)))
    return u / np.linalg.norm(u), ratio


def grow(pts: np.ndarray, t: Template, voxel_size: float, *, elliptic: bool,
         max_length: float = np.inf, min_length: float = 0.0, max_steps: int = 200,
         length_fill: float = GROW_FILL, skip: float = 0.0, max_r_u: float = np.inf,
         max_r_v: float = np.inf) -> tuple[Template, np.ndarray]:
    """Returns (grown template, inside mask) by the growing procedure of the module docstring.

    elliptic : also grow r_u alone after the round growth (torso), or keep the cross-section
    round (limbs). max_r_u, max_r_v : the largest half-axes growth may reach (the visual hull's
    ghost volume around a torso is as full as flesh, so fill alone does not stop it; the
    acquisition caps growth at a plausible size for the stature). length_fill : the fill threshold of length growth (the limbs use
    ``GROW_FILL_LIMB_LENGTH``: an oblique thin limb's slab is a few voxels, whose count
    fluctuates with the lattice; beyond the limb's end the fill drops to ~0 anyway). min_length:
    length steps up to it are taken whatever their fill (a floor from the stature: the torso's
    waist, narrower than the chest the cross-section grew to, fills its slabs less).
    """
    s = voxel_size
    t, mask = fit(pts, t, skip=skip)
    for _ in range(max_steps):
        grew = False
        dims = ("length", "r", "r_u") if elliptic else ("length", "r")
        for dim in dims:
            if dim == "length":
                if t.length + s > max_length:
                    continue
                trial = Template(t.anchor, t.axis, t.u, t.length + s, t.r_u, t.r_v)
            elif dim == "r":
                if t.r_v + s > max_r_v or t.r_u + s > max_r_u:
                    continue
                trial = Template(t.anchor, t.axis, t.u, t.length, t.r_u + s, t.r_v + s)
            elif dim == "r_u":
                if t.r_u + s > max_r_u:
                    continue
                trial = Template(t.anchor, t.axis, t.u, t.length, t.r_u + s, t.r_v)
            else:
                trial = Template(t.anchor, t.axis, t.u, t.length, t.r_u, t.r_v + s)
            m2 = inside(pts, trial)
            if dim == "length":
                added_vol = np.pi * trial.r_u * trial.r_v * s
                added = int(m2.sum() - mask.sum())
            else:
                sa = (pts - t.anchor) @ t.axis
                band = (sa >= GROW_BAND[0] * t.length) & (sa <= GROW_BAND[1] * t.length)
                frac = GROW_BAND[1] - GROW_BAND[0]
                added_vol = np.pi * (trial.r_u * trial.r_v - t.r_u * t.r_v) * frac * t.length
                added = int((m2 & band).sum() - (mask & band).sum())
            thr = length_fill if dim == "length" else GROW_FILL
            if added >= thr * added_vol / s ** 3 or (dim == "length" and trial.length <= min_length):
                t, mask = trial, m2
                if elliptic and mask.sum() >= 5:
                    u, _ = cross_section_axes(pts, t, mask)
                    t = Template(t.anchor, t.axis, u, t.length, t.r_u, t.r_v)
                t, mask = fit(pts, t, max_iter=3, skip=skip)
                grew = True
        if not grew:
            break
    return t, mask
