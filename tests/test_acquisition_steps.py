"""Each step of ``tracker.acquisition.acquire`` alone, against the truth of voxels made
directly from the humanoid's geoms (no renderer): the acquisition pose of a walk, 25 mm voxels.

The tolerances carry a margin over what the steps give on this frame (measured when the steps
were split out, at 30 mm, in each comment; at 25 mm the steps give the same within them). At
30 mm this frame's legs were misfitted from session 7 to 8 (a strict xfail): the torso growth
bounded by the hull's runs (``torso_growth_bound``) leaves the pelvis's sides outside the
torso, the legs part only below them, and the hips were placed there (80 mm off, the thigh
grown through the knee); since session 9 the extension's voxels go back to the legs and the
hips are at the grown torso's end (``legs_from_torso_end``,
``test_at_30_mm_the_legs_are_fitted_too``). The composition test checks that ``acquire`` is
exactly these steps in order."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sensing.geom_voxels import voxelize_geoms
from bench.scenario import MotionConfig, Scenario
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker import acquisition as A
from tracker.body import ANGLES, PART_INDEX, POINT_INDEX, Q, angle_limits
from tracker.ekf import ekf_params
from tracker.kinematics import points as model_points
from tracker.rotations import quat_to_matrix
from tracker.voxels import VoxelSet

VOXEL = 0.025
FULL = TrackerConfig().resolved()
ON_AXIS_OFF = TrackerConfig(joint_on_limb_axis=False).resolved()
_LIMB_PARTS = {"arm": ("upper_arm", "lower_arm"), "leg": ("thigh", "calf")}
_LIMB_JOINTS = {"arm": ("shoulder", "elbow"), "leg": ("hip", "knee")}


@pytest.fixture(scope="module")
def frame():
    """(VoxelSet, true part per occupied voxel, true points (23, 3), true state, true body)."""
    seq = generate_sequence(Scenario(frames=1, fps=10.0, motion=MotionConfig(kind="walk")))
    c = seq.states[0, :3]
    bounds = np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])
    grid, lab = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[0], seq.geom_xmat[0], bounds, VOXEL)
    return (VoxelSet(grid), lab[tuple(grid.occupied_indices().T)], seq.points[0], seq.states[0],
            seq.subject)


@pytest.fixture(scope="module")
def steps(frame):
    """The steps' results in order (each step fed the previous ones' results)."""
    vs = frame[0]
    head = A.find_head_part(vs, FULL.head_min_diameter_m, FULL.head_max_diameter_m, FULL)
    torso = A.fit_torso(vs, head, FULL)
    found, torso_mask = A.find_limbs(vs, head, torso, FULL)
    placed = A.place_joints(vs, found, FULL)
    fitted = [A.fit_limb(vs, L, torso.stature) for L in placed]
    R, sided = A.orient(vs, torso, fitted)
    body, lengths = A.dimensions(head, torso, sided)
    z, meas = A.measured_points(head, torso, sided, body)
    return dict(head=head, torso=torso, found=found, torso_mask=torso_mask, placed=placed, fitted=fitted,
                R=R, sided=sided, body=body, lengths=lengths, z=z, meas=meas)


def _dist(p, truth, name):
    return float(np.linalg.norm(p - truth[POINT_INDEX[name]]))


def test_find_head_part_finds_the_head_and_measures_it(frame, steps):
    _, lab, truth, _, subject = frame
    h = steps["head"]
    # measured: centre 3 mm, neck 5 mm off the sites; axis straight up; mask 97 % head voxels
    # holding every head voxel; half-length 111 mm against the true 110 mm
    assert _dist(h.centre, truth, "head_c") < 0.015 and _dist(h.neck, truth, "neck") < 0.02
    assert h.axis @ [0, 0, 1] > 0.99 and np.isclose(np.linalg.norm(h.axis), 1.0)
    assert np.mean(lab[h.mask] == PART_INDEX["head"]) > 0.9
    assert np.mean(h.mask[lab == PART_INDEX["head"]]) > 0.95
    true_H2 = subject.body.lam[PART_INDEX["head"]][2]
    assert abs(h.H2 - true_H2) < 0.15 * true_H2 and h.H0 <= h.H2


def test_fit_torso_grows_the_torso_and_measures_the_stature(frame, steps):
    vs, lab, truth, _, subject = frame
    t = steps["torso"]
    # measured: up exactly z, centre 11 mm off, stature 1.740 m against 1.750 m, mask 99 % torso
    # voxels, half-length 329 mm against 313 mm
    assert t.up @ [0, 0, 1] > 0.99 and np.allclose(t.up, -t.template.axis)
    assert _dist(t.centre, truth, "torso_c") < 0.03
    assert abs(t.stature - subject.stature_m) <= VOXEL
    assert np.mean(lab[t.mask] == PART_INDEX["torso"]) > 0.95
    assert not (t.mask & steps["head"].mask).any()
    assert list(t.lam) == sorted(t.lam)
    true_T2 = subject.body.lam[PART_INDEX["torso"]][2]
    assert abs(t.lam[2] - true_T2) < 0.1 * true_T2


def test_find_limbs_finds_two_arms_then_two_legs_one_per_side(frame, steps):
    vs, lab, truth, _, _ = frame
    limbs = steps["found"]
    assert [L.kind for L in limbs] == ["arm", "arm", "leg", "leg"]
    assert limbs[0].depth < limbs[2].depth
    for kind, pair in (("arm", limbs[:2]), ("leg", limbs[2:])):
        sides = set()
        for L in pair:
            assert not (L.mask & steps["torso_mask"]).any() and not (L.mask & steps["head"].mask).any()
            # the limb's non-torso voxels all belong to one side's limb (measured: 98 arm voxels
            # of 128, the rest shoulder flesh labeled torso by the truth; legs 374 of 374)
            limb_labels = {f"{s}_{p}" for s in "lr" for p in _LIMB_PARTS[kind]}
            names = {list(PART_INDEX)[k] for k in np.unique(lab[L.mask]) if k >= 0} - {"torso"}
            assert names <= limb_labels and len({n[0] for n in names}) == 1
            sides |= {n[0] for n in names}
            # the border centroid lies near that side's shoulder / hip (measured 52 / 59 mm)
            assert _dist(L.joint, truth, f"{next(iter(names))[0]}_{_LIMB_JOINTS[kind][0]}") < 0.08
        assert sides == {"l", "r"}


def test_place_joints_puts_the_joint_on_the_principal_axis_only_with_the_switch(frame, steps):
    vs = frame[0]
    found = steps["found"]
    off = A.place_joints(vs, found, ON_AXIS_OFF)
    for L, Lp, Lo in zip(found, steps["placed"], off):
        lp = vs.pts[L.mask]
        # the axis is the principal axis (an independent SVD), pointing away from the joint
        v = np.linalg.svd(lp - lp.mean(axis=0), full_matrices=False)[2][0]
        assert abs(abs(Lp.axis @ v) - 1.0) < 1e-9 and Lp.axis @ (lp.mean(axis=0) - L.joint) > 0
        np.testing.assert_array_equal(Lo.joint, L.joint)
        np.testing.assert_array_equal(Lo.axis, Lp.axis)
        # on: the joint on the axis line through the limb's centroid, the border centroid's projection
        d = Lp.joint - lp.mean(axis=0)
        assert np.linalg.norm(d - (d @ Lp.axis) * Lp.axis) < 1e-9
        assert np.isclose((Lp.joint - L.joint) @ Lp.axis, 0.0, atol=1e-9)


def test_fit_limb_measures_the_legs_and_keeps_its_parts_consistent(frame, steps):
    vs, _, truth, _, subject = frame
    body = subject.body
    for L in steps["fitted"]:
        assert np.isclose(np.linalg.norm(L.upper_axis), 1.0) and np.isclose(np.linalg.norm(L.lower_axis), 1.0)
        np.testing.assert_allclose(L.elbow, L.joint + L.upper_length * L.upper_axis, atol=1e-12)
        assert L.upper_radius > 0 and L.lower_radius > 0
        if L.kind == "leg":
            # measured: thigh 402 mm / true 401, calf 404 / 438, knee 60 mm off the site, radii
            # 69 / 70 mm and 50 / 49 mm (the arms' straight-limb split is the network's to refine)
            for part, length, radius in (("thigh", L.upper_length, L.upper_radius),
                                         ("calf", L.lower_length, L.lower_radius)):
                assert abs(length - body.length(f"l_{part}")) < 0.12 * body.length(f"l_{part}")
                true_r = body.lam[PART_INDEX[f"l_{part}"]][0]
                assert abs(radius - true_r) < 0.25 * true_r
            assert min(_dist(L.elbow, truth, k) for k in ("l_knee", "r_knee")) < 0.08


def test_orient_gives_the_true_torso_frame_and_sides(frame, steps):
    _, _, truth, x_true, _ = frame
    R = steps["R"]
    R_true = quat_to_matrix(x_true[Q])
    angle = np.degrees(np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1)))
    assert angle < 5.0                                     # measured 0.0°
    for L in steps["sided"]:
        j = _LIMB_JOINTS[L.kind][0]
        other = "r" if L.side == "l" else "l"
        assert _dist(L.joint, truth, f"{L.side}_{j}") < _dist(L.joint, truth, f"{other}_{j}")


def test_dimensions_are_the_symmetric_means_of_the_limbs(steps):
    body, lengths, limbs = steps["body"], steps["lengths"], steps["sided"]
    for kind, (up, low), (nu, nl) in (("arm", _LIMB_PARTS["arm"], ("UpperArm", "LowerArm")),
                                      ("leg", _LIMB_PARTS["leg"], ("Thigh", "Calf"))):
        Ls = [L for L in limbs if L.kind == kind]
        assert lengths[nu] == pytest.approx(np.mean([L.upper_length for L in Ls]), abs=1e-12)
        assert lengths[nl] == pytest.approx(np.mean([L.lower_length for L in Ls]), abs=1e-12)
        for part in (up, low):
            assert body.lam[PART_INDEX[f"l_{part}"]] == body.lam[PART_INDEX[f"r_{part}"]]
    assert body.lam[PART_INDEX["torso"]] == tuple(float(v) for v in steps["torso"].lam)
    assert lengths["Torso"] == pytest.approx(2 * steps["torso"].lam[2])


def test_measured_points_are_the_steps_points(frame, steps):
    z, meas, limbs = steps["z"], steps["meas"], steps["sided"]
    assert meas.all()                                      # four limbs: all 23 points
    np.testing.assert_array_equal(z[POINT_INDEX["head_c"]], steps["head"].centre)
    for L in limbs:
        j0, j1 = _LIMB_JOINTS[L.kind]
        end = "hand" if L.kind == "arm" else "foot"
        np.testing.assert_array_equal(z[POINT_INDEX[f"{L.side}_{j0}"]], L.joint)
        np.testing.assert_array_equal(z[POINT_INDEX[f"{L.side}_{j1}"]], L.elbow)
        np.testing.assert_allclose(z[POINT_INDEX[f"{L.side}_{end}"]], L.elbow + L.lower_length * L.lower_axis)


def test_initial_pose_is_valid_and_fits_the_measured_points(frame, steps):
    ekf = A.initial_pose(steps["body"], steps["z"], steps["meas"], steps["R"], ekf_params(FULL))
    x = ekf.x
    lo, hi = angle_limits()
    assert np.all(x[ANGLES] >= lo) and np.all(x[ANGLES] <= hi)
    assert np.isclose(np.linalg.norm(x[Q]), 1.0)
    # measured: 36 mm mean from the measured points (the arms' straight split leaves the
    # elbows 146 mm off: the fit compromises), 61 mm from the true sites
    fit = np.linalg.norm(model_points(steps["body"], x) - steps["z"], axis=1)
    assert fit.mean() < 0.05
    assert np.linalg.norm(model_points(steps["body"], x) - frame[2], axis=1).mean() < 0.08


def test_acquire_is_the_steps_in_order(frame, steps):
    vs = frame[0]
    acq = A.acquire(vs, head_min_diameter=FULL.head_min_diameter_m, head_max_diameter=FULL.head_max_diameter_m,
                    ekf_kwargs=ekf_params(FULL), switches=FULL)
    ekf = A.initial_pose(steps["body"], steps["z"], steps["meas"], steps["R"], ekf_params(FULL))
    np.testing.assert_array_equal(acq.x, ekf.x)
    np.testing.assert_array_equal(acq.points, steps["z"])
    assert acq.body == steps["body"] and acq.lengths == steps["lengths"]
    # the stature corrected to standing straight by the fitted legs (``stature_upright``)
    assert acq.stature_m == A.upright_stature(steps["body"], ekf.x, steps["torso"].up, steps["torso"].stature)
    assert acq.height_m == acq.stature_m - steps["body"].length("head")


@pytest.mark.parametrize("on", [True, False])
def test_at_30_mm_the_legs_are_fitted_too(on):
    """The hips within two voxels of the humanoid's and the thighs within 12 % of its length
    with ``legs_from_torso_end``; without it (the bounded torso leaves the pelvis's sides to
    the legs, the torso is extended until they part) the hips are 80 mm off and the thighs grow
    through the knees."""
    seq = generate_sequence(Scenario(frames=1, fps=10.0, motion=MotionConfig(kind="walk")))
    c = seq.states[0, :3]
    bounds = np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])
    grid, _ = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[0], seq.geom_xmat[0], bounds, 0.03)
    vs = VoxelSet(grid)
    cfg = TrackerConfig(legs_from_torso_end=on).resolved()
    head = A.find_head_part(vs, cfg.head_min_diameter_m, cfg.head_max_diameter_m, cfg)
    torso = A.fit_torso(vs, head, cfg)
    found, _ = A.find_limbs(vs, head, torso, cfg)
    legs = [A.fit_limb(vs, L, torso.stature) for L in A.place_joints(vs, found, cfg) if L.kind == "leg"]
    true = seq.subject.body.length("l_thigh")
    hips = np.asarray(seq.points)[0, [POINT_INDEX["l_hip"], POINT_INDEX["r_hip"]]]
    hip_err = [float(np.min(np.linalg.norm(hips - L.joint, axis=1))) for L in legs]
    fitted = len(legs) == 2 and all(abs(L.upper_length - true) < 0.12 * true for L in legs)
    assert fitted == on and (max(hip_err) <= 2 * 0.03) == on
