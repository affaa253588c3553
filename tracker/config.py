"""The tracker's configuration: one frozen dataclass, filled from a scenario's ``[tracker]``.

Defaults live here and only here. Field metadata ``range`` / ``choices`` is read by the
bench's scenario validator (the tracker itself does not read files).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["TrackerConfig"]


@dataclass(frozen=True)
class TrackerConfig:
    """Options of the tracker under test (see tracker/README or the module docs)."""

    #: voxel labeling: the paper's head/torso/limb procedure, or the earlier Mahalanobis one
    labeling: str = field(default="paper", metadata={"choices": ("paper", "mahalanobis")})
    #: process model of the EKF
    process_model: str = field(default="random_walk",
                               metadata={"choices": ("random_walk", "constant_velocity")})
    #: process noise std per frame: torso position (m), quaternion (unitless), angles (rad)
    q_pos_m: float = field(default=0.05, metadata={"range": (0.0, 10.0)})
    q_quat: float = field(default=0.05, metadata={"range": (0.0, 10.0)})
    q_angle_rad: float = field(default=0.3, metadata={"range": (0.0, 10.0)})
    #: measurement noise std of a measured point (m)
    r_point_m: float = field(default=0.03, metadata={"range": (1e-4, 1.0)})
    #: smallest / largest head diameter expected at acquisition (m); 0.25 m is about the
    #: chin-to-vertex height of a tall adult (Winter: head 0.130 H; H = 1.9 m)
    head_min_diameter_m: float = field(default=0.14, metadata={"range": (0.05, 0.5)})
    head_max_diameter_m: float = field(default=0.25, metadata={"range": (0.05, 0.6)})
    #: while tracking, the head is searched within this distance of its prediction (m)
    head_search_radius_m: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    #: a voxel farther than this from every predicted limb part (in units of the part's
    #: ellipsoid inflated by one voxel) is left unassigned
    limb_gate: float = field(default=2.5, metadata={"range": (1.0, 100.0)})
    #: iterations of the EKF update (1 = the plain EKF of the paper; more = iterated EKF)
    ekf_iterations: int = field(default=2, metadata={"range": (1, 20)})
    #: length network: relative std of a measured length, std of the Height measurement (m)
    bn_measurement_cv: float = field(default=0.2, metadata={"range": (0.01, 2.0)})
    bn_height_sigma_m: float = field(default=0.03, metadata={"range": (0.001, 1.0)})
    #: Bayesian-network refinement stops when every length changes less than this (m)
    refine_tol_m: float = field(default=0.005, metadata={"range": (1e-5, 0.1)})
    #: longest refinement (frames) before it is turned off anyway
    refine_max_frames: int = field(default=40, metadata={"range": (0, 1000)})
    #: declare the track lost when the fraction of voxels the model explains falls below
    lost_explained_fraction: float = field(default=0.5, metadata={"range": (0.0, 1.0)})
    #: ... or when the normalised innovation squared per measured coordinate exceeds this
    lost_nis_per_dof: float = field(default=25.0, metadata={"range": (1.0, 1e6)})
