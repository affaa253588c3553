"""The tracker's configuration: one frozen dataclass, filled from a scenario's ``[tracker]``.

Defaults live here and only here. Field metadata ``range`` / ``choices`` is read by the
bench's scenario validator (the tracker itself does not read files).

Profiles and switches
---------------------
``profile = "paper"`` runs only what the paper (Mikić et al.) describes; ``"full"`` (the
default) adds what this tracker does beyond it. Every addition has its own switch, a field
named in ``SWITCHES`` whose default ``None`` means "as the profile says" (``PROFILES``); an
explicit value overrides the profile. ``TrackerConfig.resolved()`` fills the ``None`` switches
in; the tracker only ever runs a resolved config. What stays the same in both profiles is
either the paper or a choice where the paper is silent, documented in the module that makes
it (``acquisition``, ``labeling``, ``head``, ``ekf``, ``tracker``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["TrackerConfig", "PROFILES", "SWITCHES", "BENCH_KEYS"]


@dataclass(frozen=True)
class TrackerConfig:
    """Options of the tracker under test (see tracker/README or the module docs)."""

    # -- which tracker (read by the bench's loader, bench.plugins; this tracker ignores them) --
    #: the tracker the bench runs: unset or "mikic" this one, "fit" the model-to-hull fitting
    #: tracker (tracker.fit), "module:factory" a plug-in importable from Python, or a name an
    #: installed distribution registers under the entry-point group "voxbench.trackers"
    impl: str | None = None
    #: a plug-in's own keys, free-form, handed to its factory as a dict ([tracker.options])
    options: dict[str, Any] | None = None
    #: voxel labeling: the paper's head/torso/limb procedure, or the earlier Mahalanobis one
    labeling: str = field(default="paper", metadata={"choices": ("paper", "mahalanobis")})
    #: "paper": only what the paper describes; "full": with every addition beyond it (each
    #: switch below that is not set explicitly takes its profile's value)
    profile: str = field(default="full", metadata={"choices": ("paper", "full")})
    #: process model of the EKF
    process_model: str = field(default="random_walk",
                               metadata={"choices": ("random_walk", "constant_velocity")})
    #: process noise std per frame: torso position (m), quaternion (unitless), angles (rad)
    q_pos_m: float = field(default=0.05, metadata={"range": (0.0, 10.0)})
    q_quat: float = field(default=0.05, metadata={"range": (0.0, 10.0)})
    q_angle_rad: float = field(default=0.3, metadata={"range": (0.0, 10.0)})
    #: process noise of the shoulders' axial rotation (l/r_shoulder_rot) as a multiple of
    #: q_angle_rad. 1, the paper's one q for every angle, is the default: with ``twist_prior``
    #: on, a third (57 deg/s at 10 fps, on the reasoning that the upper arm turns about its own
    #: axis more slowly than it swings) was measured worse on held-out captures (tracker.ekf:
    #: a twist gone wrong takes longer to come back)
    q_twist_scale: float = field(default=1.0, metadata={"range": (0.01, 10.0)})
    #: spread (deg, 1 sigma) of the weak prior ``twist_prior`` on the shoulders' axial rotation
    #: about its neutral 0 (relaxed arm, elbow bending forward), the most uncertainty the filter
    #: lets the twist keep: one the points determine better (a bent elbow) is left to them, one
    #: they do not (a straight elbow) is held near neutral (``tracker.ekf``); about a fifth of the
    #: joint's +-90 deg
    twist_prior_deg: float = field(default=20.0, metadata={"range": (1.0, 180.0)})
    #: with torso_velocity, the fraction of the torso's turning velocity kept from one frame to
    #: the next (a first-order Gauss-Markov velocity, tracker.ekf)
    torso_velocity_decay: float = field(default=0.7, metadata={"range": (0.0, 1.0)})
    #: measurement noise std of a measured point (m)
    r_point_m: float = field(default=0.03, metadata={"range": (1e-4, 1.0)})
    #: the coarsest voxel edge (mm) the tracker works at: a finer grid is tracked on blocks of
    #: floor(working / edge)³ voxels, a block occupied when half its voxels are, and the labels
    #: handed back per fine voxel (``tracker.pooling``); 0: every grid as it comes. The labeling
    #: costs 1/edge³ and the head search 1/edge⁶: a 10 mm hull took 0.6-2.2 s a step, pooled to
    #: 20 mm 93 ms (a 20 mm carve 51 ms) at about a 20 mm carve's accuracy (``tracker.pooling``)
    working_voxel_mm: float = field(default=20.0, metadata={"range": (0.0, 1000.0)})
    #: smallest / largest head diameter expected at acquisition (m); 0.25 m is about the
    #: chin-to-vertex height of a tall adult (Winter: head 0.130 H; H = 1.9 m)
    head_min_diameter_m: float = field(default=0.14, metadata={"range": (0.05, 0.5)})
    head_max_diameter_m: float = field(default=0.25, metadata={"range": (0.05, 0.6)})
    #: while tracking, the head is searched within this distance of its prediction (m)
    head_search_radius_m: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    #: a voxel farther than this from every predicted limb part (in units of the part's
    #: ellipsoid inflated by one voxel) is left unassigned
    limb_gate: float = field(default=2.5, metadata={"range": (1.0, 100.0)})
    #: length network: relative std of a measured length, std of the Height measurement (m)
    bn_measurement_cv: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    bn_height_sigma_m: float = field(default=0.03, metadata={"range": (0.001, 1.0)})
    #: length network: relative std of the past leaves (the previous frame's posterior), the
    #: same as bn_measurement_cv by default
    bn_past_cv: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    #: length network: relative std of the broad Torso prior (tracker.bayes_net)
    bn_prior_cv: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    #: Bayesian-network refinement stops when every length changes less than this (m)
    refine_tol_m: float = field(default=0.005, metadata={"range": (1e-5, 0.1)})
    #: longest refinement (frames) before it is turned off anyway
    refine_max_frames: int = field(default=40, metadata={"range": (0, 1000)})
    #: with width_refinement: the frames (the acquisition's included) whose measured widths
    #: the body's widths are the median of
    width_frames: int = field(default=10, metadata={"range": (1, 1000)})
    #: with bend_joint_lengths: the bent knees (left and right count apart) the thigh's length is
    #: learned from before the network stops
    bent_frames: int = field(default=8, metadata={"range": (1, 1000)})
    #: declare the track lost when the fraction of voxels the model explains falls below
    lost_explained_fraction: float = field(default=0.5, metadata={"range": (0.0, 1.0)})
    #: ... or when the normalised innovation squared per measured coordinate exceeds this and
    #: the measured points stay off the updated model by more than r_point_m (rms per coordinate)
    lost_nis_per_dof: float = field(default=25.0, metadata={"range": (1.0, 1e6)})

    # -- switches: additions beyond the paper (None = as the profile says) ---------------
    #: beyond the paper: iterations of the EKF update, the iterated EKF (relinearised about
    #: each iterate); the paper's EKF linearises once about the prediction (1)
    ekf_iterations: int | None = field(default=None, metadata={"range": (1, 20)})
    #: beyond the paper: after ekf_iterations (and the acquisition fit's three), the iterated EKF
    #: goes on until its iterate has converged (``tracker.ekf``: a prediction far from the points,
    #: a jump's take-off at 10 fps, needs more than two steps); the paper's EKF linearises once
    ekf_converge: bool | None = None
    #: beyond the paper: after the update, a limb left far from its own measured points is
    #: re-posed by a multi-start fit of its angles alone (``Tracker._repair_limbs``)
    limb_repair: bool | None = None
    #: beyond the paper: a connected piece of limb voxels touching the torso is split among the
    #: limbs whose joints it touches, without the Mahalanobis gate (``labeling._assign_limbs``);
    #: the paper assigns by distance from the moved prediction only
    limb_attachment: bool | None = None
    #: beyond the paper: when the best head centre near the prediction is not head-like, the
    #: head is searched over the whole volume (the paper searches near the prediction only)
    head_fallback: bool | None = None
    #: beyond the paper: when no centre near the prediction is head-like (arms raised round the
    #: head close its directions), the head is searched within its own radius of the prediction,
    #: and the whole volume's (head_fallback) is taken only when its neck lies in the predicted
    #: neck direction (``labeling``, step 1); without it, the best centre within the search
    #: radius, and the whole volume's when it scores more (a shoulder under a raised arm did)
    head_hold: bool | None = None
    #: beyond the paper: the lost-track test (voxels explained, innovation) and re-acquisition
    #: after a lost frame; off, every frame with voxels is tracked from the prediction (an
    #: empty one is lost, prediction only) and only the first model is acquired
    lost_track: bool | None = None
    #: beyond the paper: re-acquisition first tries the head alone (searched everywhere with
    #: the known size, the last posture moved there) before full acquisition; needs lost_track
    cheap_reacquisition: bool | None = None
    #: beyond the paper: the tracking torso template starts from the predicted torso axis; the
    #: paper aims it through the centroid of the non-head voxels
    torso_from_prediction: bool | None = None
    #: beyond the paper: the torso's twist about its axis from the voxels' elongated cross-section
    #: and its voxels inside the elliptic (λT0, λT1) template; the paper's round template gives
    #: no twist (kept from the prediction) and labels the voxels inside it
    torso_elliptic: bool | None = None
    #: beyond the paper (with torso_elliptic): the twist from the cross-section of the shoulder
    #: girdle alone (from the neck down to the shoulder joints' level, as wide as them), measured
    #: again in a crop turned to its axes until they settle; a section elongated by less than
    #: 1.5, or whose twist lies more than 45° from the predicted one, gives way to the whole
    #: torso's (``labeling.torso_twist``); without
    #: it, from the whole torso inside the elliptic template at the predicted twist, which keeps
    #: half of a lagging prediction's error
    twist_from_shoulders: bool | None = None
    #: beyond the paper: the predicted limbs follow the measured torso's position but keep their
    #: predicted world directions (``labeling.limbs_kept_in_world``, step 3); the paper moves them
    #: with the torso, so that a corrected twist swings limbs that were where the prediction had them
    limbs_keep_direction: bool | None = None
    #: beyond the paper: limb voxels outside the upper arm / thigh template and not beyond the
    #: joint (shoulder girdle, pelvis) are labeled torso; the paper labels them lower arm / calf
    joint_flesh_to_torso: bool | None = None
    #: beyond the paper: the upper / lower part template is also fitted from the direction of
    #: the limb's voxels, and the start holding more voxels wins, the restart only when it holds
    #: half the part's flesh (``labeling._fit_part``; the paper: from the prediction)
    part_fit_restart: bool | None = None
    #: beyond the paper: a limb part is measured only when its fitted template holds at least
    #: ``labeling.MIN_FLESH_FRACTION`` (a quarter) of the part's own flesh in voxels; the paper
    #: measures any blob (here ``MIN_VOXELS`` = 3), and a part carved down to a few voxels by an
    #: eroded view put its end anywhere
    part_min_flesh: bool | None = None
    #: beyond the paper: the head centre recomputed from the head proper, the neck and shoulder
    #: voxels of the head sphere cut away (``tracker.head``); the paper: the sphere's mean
    head_centre_cuts: bool | None = None
    #: beyond the paper: while tracking, the neck is the mean of the head's border voxels seen from
    #: its centre within ``head.NECK_CONE_DEG`` of the predicted neck direction (``head.find_head``
    #: ``neck_dir``); the paper: of the whole border, which arms raised beside the head and the
    #: hull's ghost volume between them pull up toward the head's centre
    neck_cone: bool | None = None
    #: beyond the paper: while tracking, the measured neck lies at the head's end: the head's border
    #: mean moved toward its centre to the head's half length λH2 from it, where it lies farther
    #: (``labeling.neck_at_head_end``); the paper: the border's mean itself, up to a voxel beyond
    #: the head's end (the head sphere is cut a voxel wider than the head), and the torso hangs
    #: from it that much low
    neck_at_head_end: bool | None = None
    #: beyond the paper: while tracking, a head centre found below the plane through the predicted
    #: neck across the predicted torso axis is no head (a shoulder under a raised arm); the search
    #: near the prediction is made again without such candidates (``labeling``, step 1); the
    #: paper: the best crust score near the prediction, wherever it lies
    head_above_neck: bool | None = None
    #: beyond the paper: acquisition measures the head's length and radius from its cross-section
    #: profile (``head.head_profile``); the paper: the head voxels' extent from the neck
    head_profile: bool | None = None
    #: beyond the paper: acquisition widens the grown torso to the run of occupied voxels at its
    #: middle, across the body (``acquisition._half_width``, ``_width_axes``); the paper: the
    #: grown template's width
    torso_width_run: bool | None = None
    #: beyond the paper (with torso_width_run): the run of occupied voxels also narrows the grown
    #: torso when it lies within one growth step (a voxel) below the grown width
    #: (``acquisition.fit_torso``): growth measures in whole voxels from a start set by the average
    #: torso, the run in quarter voxels; without it the width is widened only
    torso_width_fine: bool | None = None
    #: beyond the paper: before growth, the runs of occupied voxels at the average torso's middle
    #: bound the grown half-axes (each run + a voxel; then on to the caps; ``acquisition.fit_torso``): arms hanging
    #: against the torso and the hull's ghost volume beside it keep the band full, so the width
    #: grows to the cap, which moves with the average, and a template grown wide at the chest then
    #: stops short at the waist; without it the cap alone bounds the growth
    torso_growth_bound: bool | None = None
    #: beyond the paper: acquisition grows the torso template to at least ``anthropometry.
    #: LENGTH_FLOOR`` of the stature's average length whatever the fill (the waist stopped it)
    torso_length_floor: bool | None = None
    #: beyond the paper: acquisition parts two limbs joined by torso flesh outside the grown
    #: template by giving that flesh to the torso (``acquisition._joined``)
    joined_limbs: bool | None = None
    #: beyond the paper: where the torso had to be extended past its grown length for the legs to
    #: part (the hull's filled crotch), the extension's voxels go back to the legs and the hips
    #: are placed at the grown torso's end (``limb_acquisition._legs_from_torso_end``); the paper:
    #: the hips where the legs part
    legs_from_torso_end: bool | None = None
    #: beyond the paper: acquisition moves each shoulder / hip from the centroid of the limb's
    #: border with the torso (the paper's joint) onto the limb's principal axis
    joint_on_limb_axis: bool | None = None
    #: beyond the paper: acquisition refuses a frame whose legs are too short for its torso and
    #: head (``acquisition.legs_complete``: the hull lost the lower legs, a segmentation that eroded
    #: them in some view); the frame is lost and the next one acquired. The paper: any frame
    #: with a head and a torso is acquired
    complete_legs: bool | None = None
    #: beyond the paper: the stature measured on the acquisition frame is corrected to standing
    #: straight by how much the acquired legs' pose lowers the head (``acquisition.upright_stature``:
    #: the legs apart, 12° at each hip, lower it about 18 mm at 1.75 m); the paper: the hull's extent
    stature_upright: bool | None = None
    #: beyond the paper: the length network learns from its measurements (``bayes_net.
    #: LearningLengthNetwork``: each measured leaf with a persistent and a per-frame error, the
    #: prior applied once, outliers gated) and a straight limb is measured too (its extent to
    #: the extremity, a sum of its lengths); the paper feeds the posterior back as past leaves
    #: and measures bent limbs only
    length_error_model: bool | None = None
    #: beyond the paper: the widths (torso half-width, limb radii; the depth stays as acquired)
    #: are measured again in each of the first width_frames frames, as acquisition measures
    #: them, and the body's widths are set once to their median (``Tracker._refine_widths``);
    #: the paper: the acquisition's, from one frame
    width_refinement: bool | None = None
    #: beyond the paper: the head's radius and half-length are measured again in each of the first
    #: width_frames frames, as acquisition measures them (its cross-section profile), and set once
    #: to their median (``Tracker._refine_widths``); the paper: the acquisition's, from one frame
    #: ("not refined later", paper 4.2)
    head_refinement: bool | None = None
    #: beyond the paper (with length_error_model): the learning network's prior makes each length
    #: a proportion of a hidden stature (``bayes_net._stature_prior_nodes``); the paper's network
    #: (as read here) makes every limb a proportion of the torso
    stature_prior: bool | None = None
    #: beyond the paper (with length_error_model): once the lengths have settled, a leg bent by
    #: 40-110° measures its thigh, the hip to the knee where the lines through the middles of
    #: thigh and calf meet (``tracker.body_measures.bent_joint``), and the network keeps learning from
    #: those alone until ``bent_frames`` knees have been measured; the paper: refinement stops
    #: once the lengths stop changing
    bend_joint_lengths: bool | None = None
    #: beyond the paper (with bend_joint_lengths): while the thighs are learned, an arm bent by
    #: 40-60° measures its upper arm too, the shoulder to the elbow where the lines through the
    #: middles of upper arm and forearm meet (``tracker.body_measures.ARM_FOLD_DEG``); off: the
    #: upper arms keep the lengths the straight arms' totals gave
    bend_joint_arms: bool | None = None
    #: beyond the paper: a weak prior on the shoulders' axial rotation, a pseudo-measurement of
    #: its neutral 0 after the EKF's update wherever the points leave the twist more uncertain
    #: than ``twist_prior_deg`` (``tracker.ekf``): it holds a twist the points do not determine
    #: (elbow straight) and leaves one they do alone
    twist_prior: bool | None = None
    #: beyond the paper: the torso's orientation carries a velocity in the EKF's process model,
    #: its position and the angles random-walk (``tracker.ekf``; with process_model random_walk)
    torso_velocity: bool | None = None
    #: beyond the paper, off in both profiles (issue 14, the bowed head; not a switch: it costs
    #: held-out dance and jump captures 3-9 mm): the neck is the top of the head's border below its
    #: centre along the predicted torso axis (``head.find_head`` ``neck_up``); false: the whole
    #: border's mean, which a chin on the chest drags forward and down
    neck_border_top: bool = False

    def resolved(self) -> TrackerConfig:
        """Returns a copy with every switch left at None set to its profile's value."""
        prof = PROFILES[self.profile]
        return dataclasses.replace(self, **{k: prof[k] for k in SWITCHES if getattr(self, k) is None})


#: the fields the bench's tracker loader reads (bench.plugins: which tracker, a plug-in's
#: options); None there means the default tracker and no options, not "as the profile says"
BENCH_KEYS: tuple[str, ...] = ("impl", "options")
#: the switch fields: the additions beyond the paper, in the order of the dataclass
SWITCHES: tuple[str, ...] = ("ekf_iterations", "ekf_converge", "limb_repair", "limb_attachment", "head_fallback", "head_hold", "lost_track",
                             "cheap_reacquisition", "torso_from_prediction", "torso_elliptic", "twist_from_shoulders", "limbs_keep_direction",
                             "joint_flesh_to_torso", "part_fit_restart", "part_min_flesh", "head_centre_cuts", "neck_cone", "neck_at_head_end", "head_above_neck", "head_profile",
                             "torso_width_run", "torso_width_fine", "torso_growth_bound", "torso_length_floor", "joined_limbs", "legs_from_torso_end", "joint_on_limb_axis", "complete_legs", "stature_upright",
                             "length_error_model", "width_refinement", "head_refinement", "stature_prior", "bend_joint_lengths", "bend_joint_arms", "twist_prior",
                             "torso_velocity")
#: each switch's value per profile: "paper" turns every addition off, "full" turns it on
PROFILES: dict[str, dict[str, object]] = {
    "paper": {"ekf_iterations": 1, **{k: False for k in SWITCHES[1:]}},
    "full": {"ekf_iterations": 2, **{k: True for k in SWITCHES[1:]}},
}
