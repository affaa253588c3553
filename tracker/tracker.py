"""The tracker: acquisition, Bayesian-network refinement and EKF tracking, one frame at a time.

``Tracker(config).step(grid) -> Estimate``. Modes (``Estimate.mode``):

* ``acquiring`` : this frame ran model acquisition (paper 4.1, ``tracker.acquisition``), the
  first frame and the first non-empty frame after a loss.
* ``refining`` : tracking with the length network in the loop (paper 4.2,
  ``tracker.bayes_net``): each frame the labeling's length measurements and the first frame's
  Height update the five lengths, the model is changed and the EKF fits it. Refinement is turned
  off when, in a frame that measured at least one length, no length changed by more than
  ``refine_tol_m``, or after ``refine_max_frames`` frames (a frame where every limb is
  straight measures nothing, and "not changing" would then mean nothing).
* ``tracking`` : labeling (paper section 3, ``tracker.labeling``) and the EKF (``tracker.ekf``).
* ``lost`` : the frame could not be explained (criteria below; an acquisition whose model
  explains too few voxels is also lost, and forgotten if it was the first). The next
  non-empty frame is
  re-acquired: first by the cheap route (the head searched over the whole volume with the known
  head size, the last state moved there and tracked with an inflated covariance), and if that
  frame does not pass the lost-track test either, by full acquisition. Body dimensions already
  refined are kept through a loss.

Profiles (``tracker.config``): the tracker runs ``config.resolved()``. Beyond the paper, each
with its switch: the iterated EKF (``ekf_iterations``, to convergence: ``ekf_converge``), limb repair (``limb_repair``), the
lost-track test and re-acquisition (``lost_track``), the cheap route (``cheap_reacquisition``),
and the labeling's and acquisition's own (``labeling``, ``acquisition``). With ``lost_track``
off (the paper) no frame with voxels is lost: it is tracked from the prediction; an empty frame
is lost (the prediction, nothing measured, as a Kalman filter without a measurement) and the
next one is tracked again; only the sequence's first model is acquired (tried again on every
frame until one is found). ``explained`` and ``nis`` are still computed and reported.

Choices where the paper is silent (the same in both profiles): the length measurements below;
``refine_max_frames`` (the paper stops when the lengths stop changing; a run of straight-limbed
frames measures nothing, so a cap is needed for "stop changing" to be decided); the
acquisition's model fitted to its points by three rounds of three-iteration updates (the paper:
"adjusted to the data using the EKF", from a zero-angle start that one linearisation cannot
reach); with ``ekf_converge`` (beyond the paper) each round is iterated to convergence: on a
held-out walk the three rounds left a hand 180 mm from its acquired point (measured within
45 mm), and the first tracked frame then labeled the arm from there.

Length measurements during refinement (the paper leaves them to the labeling): for each limb
whose fitted lower axis is bent by more than ``BENT_DEG`` = 20° from its upper axis (a straight
limb shows no border between its parts, paper 4.2), the upper length is the extent of the limb's
voxels along the fitted upper axis from the shoulder / hip (slab-by-slab growth, fill >= 0.5),
and the lower length the extent of the remaining limb voxels along the lower axis from the
elbow / knee, scaled by forearm / (forearm + hand) or calf / (calf + ankle height) for the hand
or foot the model does not have (``anthropometry``). Left and right are averaged. The upper
extent's cylinder has the part's own radius (at least one voxel): with the radius plus a voxel
the slabs of a 35 mm upper arm were never half full and the "measurement" was 0-50 mm.

Beyond the paper (switch ``length_error_model``): the length network learns from its
measurements (``bayes_net.LearningLengthNetwork``), each side's measurement is its own, a
straight limb is measured too (its extent to the fingertips / sole, a sum of its lengths) and
the acquisition frame is measured the same way from the acquired model's labeling
(``body_measures.length_measurements``, with the error model it documents).

Bent knees (beyond the paper, switch ``bend_joint_lengths``, with ``length_error_model``): a
straight leg's voxels give only its total, so the acquisition's split of it between thigh and
calf is the table's (and every motion holds its limbs straight for its first 13 frames or more).
Until the lengths first settle (the ``refining`` frames) the network is fed as without the
switch; after, in ``tracking`` mode, a leg bent by at least ``BEND_JOINT_DEG`` = 40° (and at
most ``FOLD_DEG`` = 110°) measures its thigh, the distance from the hip to the knee where the
lines through the thigh's and the calf's middles meet (``body_measures.bent_joint``), until ``bent_frames``
knees have been measured and the lengths settle again. With ``bend_joint_arms`` (session 11)
an arm bent by 40° to ``body_measures.ARM_FOLD_DEG`` = 60° measures its upper arm the same way
in those frames (with the legs' 110° an upper arm went 6 -> 10 % off on the folded-elbow
posture, whose held elbow then missed its 10° by 1.2°). Left out: the lower
length of a bent limb (its extent to the hand / foot moved held-out calves 4-5 % off) and the
straight limbs' totals on every frame (they pulled held-out walkers' arms from 3 to 6-10 % off:
their persistent error is larger than the error model's σ_b). Measured (session 10, saved
voxels re-tracked): paper_cap MPJPE mean 16.5 -> 15.8 mm, knee MAE 3.13 -> 2.78°, the worst
length error at the last frame median 7.7 -> 6.2 %; held-out captures 16.6 -> 16.2 and 12.7 ->
12.6 mm; noise.toml's 2 px rows unchanged at 1.44 / 1.58 / 1.59x of clean.

Width refinement (beyond the paper, switch ``width_refinement``, ``Tracker._refine_widths``):
each of the first ``width_frames`` frames (the acquisition's included) measures the torso's
half-width and the limb radii as acquisition does, and once the last is measured the body's
widths become their median (applied once: each change of the body perturbs the filter). The
torso's depth stays as acquired (its run ran into the hull's ghost volume in front of and behind
a walker). Measured (session 9): paper_cap widths 6.9 -> 5.3 %, noise.toml 2 px rows
1.49 / 1.63 / 1.67x -> 1.44 / 1.58 / 1.59x of clean. With ``head_refinement`` (beyond the paper,
session 11) the head's radius and half-length are measured the same way on the same frames
(``body_measures.measure_head``: acquisition's cross-section profile, about the labeling's
measured head centre and neck) and set to their median with the widths; without it the head
keeps the acquisition's one frame.

Limb repair (beyond the paper, switch ``limb_repair``, ``Tracker._repair_limbs``): after the update, a limb whose
measured points lie on average more than ``REPAIR_SIGMAS`` = 2.5 r_point from the model is
re-posed by a multi-start fit of that limb's angles alone (the EKF's local minimum on a limb
predicted on the wrong side of its joint).

Lost-track test (beyond the paper, switch ``lost_track``; documented criteria): after the update, a frame is lost when
the model explains fewer than ``lost_explained_fraction`` of the occupied voxels (a voxel is
explained when it lies within ``EXPLAIN_GATE`` = 1.5 of some part, in units of the part
inflated by one voxel), or when the normalised innovation squared per measured coordinate
exceeds ``lost_nis_per_dof`` and the measured points stay off the updated model by more than
their noise (mean squared residual per coordinate above ``r_point_m``²: a large innovation that
the update explains is a prediction that lagged a fast motion, not a loss; session 9: a jump's
take-off at NIS 29 per dof, its points 0.56 r_point from the updated model on average, had been
declared lost), or when fewer than ``MIN_MEASURED`` points were measured. An
empty grid is ``lost`` at once, and nothing is invented: the estimate is the prediction with
no measured points.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .acquisition import BENT_DEG, UP, acquire
from .bayes_net import LearningLengthNetwork, length_network
from .body_measures import (HEAD_WIDTH_KEYS, length_measurements, measure_head, measure_lengths, measure_widths,
                            widths_of, with_widths)
from .body import N_POINTS, N_STATE, PART_INDEX, POINT_INDEX, T, BodyModel, angle_index, angle_limits
from .config import TrackerConfig
from .ekf import EKF, ekf_params
from .estimate import Estimate
from .geometry import near_some_part
from .grid import VoxelGrid
from .head import find_head
from .kinematics import fit_angles
from .kinematics import points as model_points
from .labeling import LIMBS, FrameLabels, label_paper
from .labeling_mahalanobis import label_mahalanobis
from .pooling import fine_labels, pool, pool_factor
from .voxels import VoxelSet

__all__ = ["Tracker", "Estimate", "EXPLAIN_GATE", "BENT_DEG", "MIN_MEASURED", "REPAIR_SIGMAS"]

EXPLAIN_GATE = 1.5
EXPLAIN_STRIDE = 4
MIN_MEASURED = 4
REPAIR_SIGMAS = 2.5
REPAIR_SUPPORT = 0.75


class Tracker:
    """The voxel tracker under test (see the module docstring for the modes)."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = (config or TrackerConfig()).resolved()
        c = self.config
        self._ekf_kwargs = ekf_params(c)
        self.body: BodyModel | None = None
        self.ekf: EKF | None = None
        self.network = length_network(c)
        self.height_m: float | None = None
        self.refining = False
        self.refine_frames = 0
        #: with bend_joint_lengths: whether the paper's refinement is over and the network learns
        #: from bent knees (in tracking mode), whether that is done, and the knees measured so far
        self._joints_phase = self._joints_done = False
        self._knees = 0
        #: with width_refinement, each frame's measured widths so far (``_refine_widths``)
        self._widths: list[dict] | None = None
        self.lost = True
        self.frame = 0

    # -- public ----------------------------------------------------------------------
    def step(self, grid: VoxelGrid) -> Estimate:
        """Returns the estimate of one new frame (a grid finer than ``working_voxel_mm`` is
        tracked on its pooled blocks, ``tracker.pooling``; the labels are the fine grid's)."""
        f = pool_factor(grid.voxel_size, 1e-3 * self.config.working_voxel_mm)
        if f == 1:
            return self._step(grid)
        t = time.perf_counter()
        coarse, member = pool(grid, f)
        pooling_ms = 1e3 * (time.perf_counter() - t)
        est = self._step(coarse)
        t = time.perf_counter()
        labels = fine_labels(member, est.labels)
        timings = dict(est.timings_ms)
        timings["label"] = timings.get("label", 0.0) + pooling_ms + 1e3 * (time.perf_counter() - t)
        return dataclasses.replace(est, labels=labels, timings_ms=timings)

    def _step(self, grid: VoxelGrid) -> Estimate:
        self.frame += 1
        t0 = time.perf_counter()
        vs = VoxelSet(grid)
        timings = {"acquire": 0.0, "label": 0.0, "ekf": 0.0, "refine": 0.0}
        if vs.M == 0:
            return self._lost_estimate(vs, timings)
        if self.ekf is None or (self.lost and self.config.lost_track):
            return self._acquire_or_recover(vs, timings, t0)
        return self._track(vs, timings)

    # -- stages ----------------------------------------------------------------------
    def _label(self, vs: VoxelSet, x_pred: np.ndarray, head_search: float | None = None) -> FrameLabels:
        c = self.config
        if c.labeling == "mahalanobis":
            return label_mahalanobis(vs, self.body, x_pred, limb_gate=c.limb_gate)
        return label_paper(vs, self.body, x_pred, head_search_radius=head_search or c.head_search_radius_m,
                           limb_gate=c.limb_gate, switches=c)

    def _track(self, vs: VoxelSet, timings: dict, mode_override: str | None = None) -> Estimate:
        c = self.config
        t = time.perf_counter()
        x_pred = self.ekf.predict()
        fl = self._label(vs, x_pred)
        timings["label"] = 1e3 * (time.perf_counter() - t)
        t = time.perf_counter()
        x = self.ekf.update(self.body, fl.points, fl.measured, iterations=c.ekf_iterations,
                            converge=c.ekf_converge)
        if c.limb_repair:
            x = self._repair_limbs(x, fl.points, fl.measured, vs)
        timings["ekf"] = 1e3 * (time.perf_counter() - t)
        if (c.width_refinement or c.head_refinement) and self._widths is not None \
                and len(self._widths) < c.width_frames:
            t = time.perf_counter()
            self._refine_widths(vs, fl, x)
            timings["refine"] = timings.get("refine", 0.0) + 1e3 * (time.perf_counter() - t)
        mode = "tracking"
        if self.refining or (self._joints_phase and not self._joints_done):
            t = time.perf_counter()
            self._refine(vs, fl)
            timings["refine"] = 1e3 * (time.perf_counter() - t)
            mode = "refining" if self.refining else "tracking"
        explained = self._explained(vs, x)
        nis = self.ekf.last_nis
        if c.lost_track and self._is_lost(fl, explained, nis, x):
            self.lost = True
            mode = "lost"
        return Estimate(x=x, P=self.ekf.P, body=self.body, labels=fl.labels, points=fl.points,
                        measured=fl.measured, mode=mode_override if mode != "lost" and mode_override else mode,
                        timings_ms=timings, head_found=fl.head_found, explained=explained, nis=nis)

    def _acquire_or_recover(self, vs: VoxelSet, timings: dict, t0: float) -> Estimate:
        c = self.config
        if c.cheap_reacquisition and self.ekf is not None and self.body is not None:
            # cheap re-acquisition: head anywhere, last posture moved there
            t = time.perf_counter()
            lam_head = self.body.lam_array[PART_INDEX["head"]]
            r_out = max(lam_head[0], lam_head[2])
            head = find_head(vs, lam_head[0], r_out, label_radius=r_out + vs.voxel_size, up=UP,
                             centre_cuts=c.head_centre_cuts)
            if head is not None:
                x = self.ekf.x
                x[T] += head.centre - model_points(self.body, x)[POINT_INDEX["head_c"]]
                self.ekf.reset(x, self._broad_P())
                timings["acquire"] = 1e3 * (time.perf_counter() - t)
                est = self._track(vs, timings)
                if est.mode != "lost":
                    self.lost = False
                    return Estimate(**{**est.__dict__, "mode": "acquiring"})
        t = time.perf_counter()
        acq = acquire(vs, head_min_diameter=c.head_min_diameter_m, head_max_diameter=c.head_max_diameter_m,
                      ekf_kwargs=self._ekf_kwargs, switches=c)
        if acq is None:
            timings["acquire"] = 1e3 * (time.perf_counter() - t)
            return self._lost_estimate(vs, timings)
        first = self.body is None or self.refining
        if first:
            self.body = acq.body
            self.height_m = acq.height_m
            self._widths = [self._refined_widths(widths_of(acq.body))]
            self.network.reset()
            self._knees = 0
            self._joints_phase = self._joints_done = False
            self.refining = c.refine_max_frames > 0
            self.refine_frames = 0
            if self.refining:
                # the paper's network takes the acquisition's lengths as its first measurement;
                # the learning one starts from the prior and Height, and measures this frame
                # from the labeling below (the acquisition splits a straight limb by the table)
                self._apply_lengths(self.network.update([] if self._learning else acq.lengths, self.height_m))
        self.ekf = EKF(acq.x, acq.P, **self._ekf_kwargs)
        # fit the (possibly refined) model to the acquisition's points
        for _ in range(3):
            self.ekf.update(self.body, acq.points, acq.measured, iterations=3, converge=c.ekf_converge)
        timings["acquire"] = 1e3 * (time.perf_counter() - t)
        x = self.ekf.x
        t = time.perf_counter()
        fl = self._label(vs, x)
        timings["label"] = 1e3 * (time.perf_counter() - t)
        if first and self.refining and self._learning:
            # the learning network's first frame: the acquired model's labeling measured as
            # in tracking (the acquisition's straight-limb split is the table's, no measurement)
            meas = length_measurements(vs, fl, self.body, self.height_m)
            self._apply_lengths(self.network.update(meas, self.height_m))
            for _ in range(3):
                self.ekf.update(self.body, acq.points, acq.measured, iterations=3, converge=c.ekf_converge)
            x = self.ekf.x
        explained = self._explained(vs, x)
        if c.lost_track and explained < c.lost_explained_fraction:
            # the acquired model does not explain the voxels (noise, a partial person)
            est = self._lost_estimate(vs, timings)
            if first:
                self.body, self.ekf = None, None
            return est
        self.lost = False
        return Estimate(x=x, P=self.ekf.P, body=self.body, labels=fl.labels, points=acq.points.copy(),
                        measured=acq.measured.copy(), mode="acquiring", timings_ms=timings,
                        head_found=True, explained=explained, nis=self.ekf.last_nis)

    def _lost_estimate(self, vs: VoxelSet, timings: dict) -> Estimate:
        self.lost = True
        if self.ekf is not None:
            x, P = self.ekf.predict(), self.ekf.P
        else:
            x, P = np.full(N_STATE, np.nan), np.full((N_STATE, N_STATE), np.nan)
        return Estimate(x=x, P=P, body=self.body, labels=np.full(vs.M, -1, np.int8),
                        points=np.zeros((N_POINTS, 3)), measured=np.zeros(N_POINTS, bool), mode="lost",
                        timings_ms=timings, head_found=False)

    # -- limb repair -----------------------------------------------------------------
    def _repair_limbs(self, x: np.ndarray, z: np.ndarray, measured: np.ndarray, vs: VoxelSet) -> np.ndarray:
        """Returns x with any limb the EKF left far from its own measured points re-posed.

        The EKF linearises about the prediction; a limb predicted on the wrong side of its
        joint, or pinned at an angle limit, stays in that local minimum although its points
        are measured well (seen on visual hulls at acquisition). A limb whose measured points
        lie on average more than ``REPAIR_SIGMAS`` · r_point from the model's is re-posed by a
        multi-start, limit-respecting Gauss-Newton fit of that limb's angles alone
        (``REPAIR_SEEDS``); the best fit replaces the limb's angles when it explains the
        points better, and the filter's variance of those angles is reset to the process
        variance (the repaired pose is a fresh measurement-driven guess). A re-posed limb must
        also lie on the voxels: at least ``REPAIR_SUPPORT`` of the points sampled along its
        model axis (``_limb_support``) within a voxel of an occupied one; the measured points
        themselves can be wrong (an arm given voxels of the leg or of the hull's ghost volume, and
        the fit to them swinging the arm over the head into empty space).
        """
        pm = model_points(self.body, x)
        res = np.linalg.norm(pm - z, axis=1)
        out = x
        for limb, (pidx, aidx) in _LIMB_INDEX.items():
            m = measured[pidx]
            if m.sum() < 2 or float(np.mean(res[pidx][m])) <= REPAIR_SIGMAS * self.config.r_point_m:
                continue
            pi = pidx[m]
            best_x, best_c = out, float(np.sum(res[pi] ** 2))
            for seed in _REPAIR_SEEDS[limb]:
                xs = out.copy()
                xs[aidx] = seed
                xs, cost = _limb_fit(self.body, xs, z, pi, aidx)
                if cost < best_c - 1e-9 and _limb_support(self.body, xs, pidx, vs) >= REPAIR_SUPPORT:
                    best_x, best_c = xs, cost
            if best_x is not out:
                out = best_x
                self.ekf.xa[aidx] = out[aidx]
                P = self.ekf.Pa
                P[aidx, :] = 0.0
                P[:, aidx] = 0.0
                P[aidx, aidx] = self.config.q_angle_rad ** 2
        return out

    # -- refinement ------------------------------------------------------------------
    @property
    def _learning(self) -> bool:
        return isinstance(self.network, LearningLengthNetwork)

    def _refine(self, vs: VoxelSet, fl: FrameLabels) -> None:
        c = self.config
        if self._learning:
            meas = length_measurements(vs, fl, self.body, self.height_m, joints_only=self._joints_phase,
                                       arms=c.bend_joint_arms)
            measured_any = bool(meas)
        else:
            meas = measure_lengths(vs, fl, self.body)
            measured_any = any(v is not None for v in meas.values())
        old = self._lengths()
        new = self.network.update(meas, self.height_m)
        self._apply_lengths(new)
        self.refine_frames += 1
        change = max(abs(new[k] - old[k]) for k in new)
        settled = measured_any and change < c.refine_tol_m
        if self._joints_phase:
            # the thigh is determined only once the knees bend: it is learned until it has
            # bent_frames knees (however long that takes: a dance's knees bend at frame 62)
            self._knees += sum(m.leaf == "ThM" for m in meas)
            self._joints_done = settled and self._knees >= c.bent_frames
        elif settled or self.refine_frames >= c.refine_max_frames:
            self.refining = False
            # with bend_joint_lengths the network goes on learning from bent joints, in tracking
            self._joints_phase = self._learning and bool(c.bend_joint_lengths)

    def _lengths(self) -> dict[str, float]:
        b = self.body
        return {"Torso": b.length("torso"), "Thigh": b.length("l_thigh"), "Calf": b.length("l_calf"),
                "UpperArm": b.length("l_upper_arm"), "LowerArm": b.length("l_lower_arm")}

    def _apply_lengths(self, L: dict[str, float]) -> None:
        parts = {"torso": L["Torso"]}
        for side in "lr":
            parts.update({f"{side}_thigh": L["Thigh"], f"{side}_calf": L["Calf"],
                          f"{side}_upper_arm": L["UpperArm"], f"{side}_lower_arm": L["LowerArm"]})
        self.body = self.body.with_lengths(parts)

    # -- widths (beyond the paper, switch width_refinement) -----------------------------
    def _refine_widths(self, vs: VoxelSet, fl: FrameLabels, x: np.ndarray) -> None:
        """Measures this frame's widths (``body_measures.measure_widths``, with head_refinement
        ``measure_head`` too); after ``width_frames`` frames sets the body's to the median of
        every frame's, the acquisition's included.

        The acquisition measures the widths on one frame; a silhouette dilated or eroded in
        that frame (segmentation noise) makes every width of the run wrong (paper.toml's noisy
        walks with 2 px: limb radii +30 %, torso width +17 %). The median over the first
        ``width_frames`` frames takes each width where most frames put it; the body is changed
        once, when the last of them is measured (changed every frame, paper.toml's MPJPE was the
        same and a held-out jump lost a frame)."""
        c = self.config
        w = measure_widths(vs, fl, self.body, self.height_m, x) if c.width_refinement else {}
        if c.head_refinement:
            w.update(measure_head(vs, fl, c.head_min_diameter_m, c.head_max_diameter_m))
        self._widths.append(w)
        if len(self._widths) < c.width_frames:
            return
        med = {}
        for key in self._widths[0]:
            vals = [w[key] for w in self._widths if w.get(key) is not None]
            med[key] = float(np.median(vals))
        self.body = with_widths(self.body, med)

    def _refined_widths(self, widths: dict) -> dict:
        """Returns those of widths (``widths_of``'s form) that the switches refine: the torso's
        and the limbs' with width_refinement, the head's with head_refinement."""
        c = self.config
        return {k: v for k, v in widths.items() if (k in HEAD_WIDTH_KEYS and c.head_refinement)
                or (k not in HEAD_WIDTH_KEYS and c.width_refinement)}

    # -- lost-track test -------------------------------------------------------------
    def _explained(self, vs: VoxelSet, x: np.ndarray) -> float:
        if vs.M == 0 or self.body is None:
            return 0.0
        pts = vs.pts[::EXPLAIN_STRIDE]            # a fraction needs no more than a sample
        return float(np.mean(near_some_part(pts, self.body, x, vs.voxel_size, EXPLAIN_GATE)))

    def _is_lost(self, fl: FrameLabels, explained: float, nis: float, x: np.ndarray) -> bool:
        c = self.config
        if fl.measured.sum() < MIN_MEASURED or explained < c.lost_explained_fraction:
            return True
        dof = max(self.ekf.last_dof, 1)
        if not (np.isfinite(nis) and nis / dof > c.lost_nis_per_dof):
            return False
        # a large innovation the update explained (the prediction lagged a fast motion) is no
        # loss: lost only if the measured points also stay off the updated model by more than
        # their own noise (r_point per coordinate)
        r = (model_points(self.body, x) - fl.points)[fl.measured]
        return bool(np.mean(r ** 2) > c.r_point_m ** 2)

    def _broad_P(self) -> np.ndarray:
        return np.diag(np.concatenate([np.full(3, 0.1 ** 2), np.full(4, 0.2 ** 2), np.full(16, 0.5 ** 2)]))


def _limb_support(body: BodyModel, x: np.ndarray, pidx: np.ndarray, vs: VoxelSet, n: int = 4) -> float:
    """Returns the fraction of points sampled along a limb's model axis (``n`` per segment
    between its points ``pidx``: upper centre, middle joint, lower centre, end) that lie within
    a voxel of an occupied one."""
    p = model_points(body, x)[pidx]
    t = (np.arange(n) + 0.5) / n
    samples = (p[:-1, None, :] + t[None, :, None] * (p[1:] - p[:-1])[:, None, :]).reshape(-1, 3)
    return float(np.mean(vs.occupied_near(samples)))


def _limb_fit(body: BodyModel, x: np.ndarray, z: np.ndarray, pi: np.ndarray, aidx: np.ndarray,
              iterations: int = 8) -> tuple[np.ndarray, float]:
    """Returns (x, cost): Gauss-Newton on the angles ``aidx`` alone, each step within 0.5 rad
    and the angles clamped to their limits after it (``kinematics.fit_angles``), minimising
    Σ |point - z|² over points ``pi``."""
    x = fit_angles(body, x, z, pi, aidx, iterations, max_step=0.5)
    p = model_points(body, x)
    return x, float(np.sum((p[pi] - z[pi]) ** 2))


def _limb_tables():
    lo, hi = angle_limits()
    idx, seeds = {}, {}
    for limb, (up, low, j0, j1, j2) in LIMBS.items():
        side = limb[0]
        pts = np.array([POINT_INDEX[n] for n in (f"{up}_c", j1, f"{low}_c", j2)])
        if "arm" in limb:
            names = [f"{side}_shoulder_flex", f"{side}_shoulder_abd", f"{side}_shoulder_rot", f"{side}_elbow_flex"]
            grid = [(f, a, 0.0, e) for f in (-1.0, 0.0, 1.0) for a in (-1.2, -0.4, 0.4, 1.2) for e in (0.2, 1.4)]
        else:
            names = [f"{side}_hip_flex", f"{side}_hip_abd", f"{side}_knee_flex"]
            grid = [(f, a, k) for f in (-0.4, 0.4, 1.4) for a in (-0.2, 0.3) for k in (0.2, 1.4)]
        a = np.array([angle_index(n) for n in names])
        idx[limb] = (pts, a)
        seeds[limb] = [np.clip(np.array(g), lo[a - 7], hi[a - 7]) for g in grid]
    return idx, seeds


_LIMB_INDEX, _REPAIR_SEEDS = _limb_tables()
