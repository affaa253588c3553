"""The tracker end to end on voxels made directly from the humanoid's geoms (no renderer):
acquisition labels, head localisation on every motion kind, tracking a walk, and honest
reports on empty, noise-only and limbs-touching frames."""

from __future__ import annotations

import numpy as np
import pytest

from bench.sensing.geom_voxels import voxelize_geoms
from conftest import needs_clips
from bench.world.humanoid import build_humanoid
from bench.world.motions import motion_kinds
from bench.scenario import MotionConfig, Scenario, SubjectConfig
from bench.world.sequence import generate_sequence
from bench.world.subject import make_subject
from tracker import Estimate, Tracker, TrackerConfig
from tracker.body import ANGLES, POINT_NAMES, Q, angle_index, angle_limits, zero_state
from tracker.grid import VoxelGrid
from tracker.kinematics import points

HEAD = POINT_NAMES.index("head_c")


def _bounds(centre):
    c = np.asarray(centre)
    return np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])


def _frames(seq, voxel_size, n=None):
    """Yields (grid, true labels of the occupied voxels, true points (23, 3)) per frame."""
    for i in range(len(seq.states) if n is None else n):
        grid, lab = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i],
                                   _bounds(seq.states[i, :3]), voxel_size)
        yield grid, lab[tuple(grid.occupied_indices().T)], seq.points[i]


def _model_error(est: Estimate, truth: np.ndarray) -> float:
    return float(np.linalg.norm(points(est.body, est.x) - truth, axis=1).mean())


@pytest.fixture(scope="module")
def walk_seq():
    return generate_sequence(Scenario(frames=100, fps=10.0, motion=MotionConfig(kind="walk")))


@pytest.mark.parametrize("voxel_size", [0.02, 0.025, 0.03])
def test_acquisition_labels_ninety_percent(voxel_size):
    seq = generate_sequence(Scenario(frames=1, fps=10.0))
    grid, truth, pts = next(_frames(seq, voxel_size))
    est = Tracker(TrackerConfig()).step(grid)
    assert est.mode == "acquiring"
    assert est.labels.shape == truth.shape and est.labels.dtype == np.int8
    accuracy = float(np.mean(est.labels == truth))
    assert accuracy >= 0.90, accuracy
    assert np.linalg.norm(est.points[HEAD] - pts[HEAD]) < 0.02


@pytest.mark.slow
def test_walk_tracked_for_100_frames(walk_seq):
    tr = Tracker(TrackerConfig())
    lo, hi = angle_limits()
    errors, modes = [], []
    for grid, _, truth in _frames(walk_seq, 0.025):
        est = tr.step(grid)
        modes.append(est.mode)
        errors.append(_model_error(est, truth))
        assert np.all(est.x[ANGLES] >= lo - 1e-9) and np.all(est.x[ANGLES] <= hi + 1e-9)
        assert abs(np.linalg.norm(est.x[Q]) - 1) < 1e-9
    assert "lost" not in modes
    assert modes[0] == "acquiring" and modes[-1] == "tracking"
    # measured 27.5 mm at the first commit, 31.2 mm after the visual-hull changes, 24.8 mm with
    # the torso half-width from the run of voxels at its middle (issue: <= 30 mm)
    assert np.mean(errors) <= 0.030, np.mean(errors)


# Was xfail on the CMU clip (48/50, misses 22 and 29 mm: neck and shoulder voxels inside the
# outer sphere pulled the head centre); the centre cuts of tracker.head bring every kind to
# 50/50 at 25 mm (measured max error 18 mm, bvh).
@pytest.mark.slow
@pytest.mark.parametrize("kind", [pytest.param(k, marks=needs_clips) if k == "bvh" else k
                                  for k in sorted(motion_kinds())])
def test_head_within_two_cm_on_every_motion_kind(kind):
    seq = generate_sequence(Scenario(frames=50, fps=10.0, motion=MotionConfig(kind=kind)))
    tr = Tracker(TrackerConfig())
    ok = []
    for grid, _, truth in _frames(seq, 0.025):
        est = tr.step(grid)
        ok.append(bool(est.measured[HEAD]) and np.linalg.norm(est.points[HEAD] - truth[HEAD]) <= 0.02)
    assert np.mean(ok) >= 0.99, np.flatnonzero(~np.array(ok))


def test_empty_frame_is_lost_and_tracking_resumes(walk_seq):
    tr = Tracker(TrackerConfig())
    frames = list(_frames(walk_seq, 0.03, n=4))
    for grid, _, _ in frames[:2]:
        tr.step(grid)
    empty = VoxelGrid(np.zeros((10, 10, 10), bool), np.zeros(3), 0.03)
    est = tr.step(empty)
    assert est.mode == "lost" and est.labels.shape == (0,)
    assert not est.measured.any() and not est.head_found
    modes = [tr.step(g).mode for g, _, _ in frames[2:]]
    assert modes[0] == "acquiring" and modes[-1] in ("tracking", "refining")
    # an empty first frame: nothing known at all, still no crash
    first = Tracker(TrackerConfig()).step(empty)
    assert first.mode == "lost" and np.all(np.isnan(first.x))


def test_noise_only_frame_is_reported_lost():
    rng = np.random.default_rng(20)
    occ = rng.random((80, 80, 76)) < 0.01
    grid = VoxelGrid(occ, np.array([-1.2, -1.2, 0.0]), 0.03)
    est = Tracker(TrackerConfig()).step(grid)
    assert est.mode == "lost"
    assert est.labels.shape == (int(occ.sum()),)
    assert not est.measured.any()


def test_limbs_touching_the_body_are_reported_honestly():
    # Arms hanging against the torso's sides and the legs together: acquisition cannot part the
    # limbs. Whatever the tracker reports must be true: every point it claims to have measured
    # lies near its true place, or the frame is reported lost.
    subject = make_subject(SubjectConfig(), seed=0)
    hum = build_humanoid(subject)
    x = zero_state((0.0, 0.0, subject.standing_tz()))
    for name, deg in (("l_shoulder_abd", -88), ("r_shoulder_abd", -88)):
        x[angle_index(name)] = np.radians(deg)
    hum.set_state(x)
    xpos, xmat = hum.geom_poses()
    grid, _ = voxelize_geoms(hum.geoms, xpos, xmat, _bounds(x[:3]), 0.025)
    truth = hum.site_positions()
    est = Tracker(TrackerConfig()).step(grid)
    assert est.labels.shape == (len(grid.occupied_indices()),)
    if est.mode != "lost":
        err = np.linalg.norm(est.points - truth, axis=1)[est.measured]
        assert est.measured[HEAD]
        assert np.median(err) < 0.10, dict(zip(np.array(POINT_NAMES)[est.measured], err.round(3)))


def test_same_input_gives_identical_estimates(walk_seq):
    frames = [g for g, _, _ in _frames(walk_seq, 0.03, n=15)]
    a, b = Tracker(TrackerConfig()), Tracker(TrackerConfig())
    for g in frames:
        ea, eb = a.step(g), b.step(g)
        np.testing.assert_array_equal(ea.x, eb.x)
        np.testing.assert_array_equal(ea.labels, eb.labels)


def test_mahalanobis_baseline_runs_and_labels():
    seq = generate_sequence(Scenario(frames=14, fps=10.0))
    tr = Tracker(TrackerConfig(labeling="mahalanobis"))
    for grid, truth, pts in _frames(seq, 0.03):
        est = tr.step(grid)
        assert est.labels.shape == truth.shape
    assert est.mode in ("tracking", "refining")
    assert np.mean(est.labels == truth) > 0.5


def _head_on_shoulders(voxel_size, H2, Hr, offset):
    # an upright head ellipsoid (half-length H2, radius Hr) whose lower end is the neck joint
    # at z0, on a 3 cm neck cylinder down into a torso ellipsoid: occupancy of voxel centres
    n = int(np.ceil(1.0 / voxel_size))
    g = (np.arange(n) + 0.5) * voxel_size
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    cx, cy, z0 = 0.5 + offset[0], 0.5 + offset[1], 0.45 + offset[2]
    head = ((X - cx) ** 2 + (Y - cy) ** 2) / Hr ** 2 + ((Z - z0 - H2) / H2) ** 2 <= 1
    neck = ((X - cx) ** 2 + (Y - cy) ** 2 <= 0.03 ** 2) & (Z >= z0 - 0.06) & (Z <= z0 + 0.01)
    torso = ((X - cx) / 0.12) ** 2 + ((Y - cy) / 0.19) ** 2 + ((Z - (z0 - 0.34)) / 0.3) ** 2 <= 1
    return VoxelGrid(head | neck | torso, np.zeros(3), voxel_size), np.array([cx, cy, z0 + H2])


@pytest.mark.parametrize("voxel_size", [0.02, 0.025])
def test_head_half_length_from_the_profile_of_a_voxelised_head(voxel_size):
    # analytic heads (half-length 8, 10, 12 cm) on a neck and a torso, voxelised at random
    # sub-voxel offsets, the head's axis known: the profile fit's mean error against the
    # paper's extent from the neck point (the mean of the head sphere's voxels that touch the
    # rest). Measured when written, mean |error| profile / extent: 4.7 / 9.1 % at 20 mm,
    # 5.4 / 8.0 % at 25 mm; single heads are off by up to 20 %, so the bound is on the mean.
    # The radius, from the parabola's vertex, is within 2.1 mm (3.1 mm at 30 mm) of every head.
    # Not at 30 mm: there the two are on par on this exact voxelisation (10.2 / 9.8 %; a small
    # head is five slabs tall), though on the rendered hulls of the ci sweep the profile's
    # head errors were 3.0-9.6 % (mean 5.3) against the extent's 5.8-8.3 % (mean 7.0).
    from tracker.head import head_profile
    from tracker.voxels import VoxelSet
    rng = np.random.default_rng(11)
    prof, ext = [], []
    for H2, Hr in ((0.08, 0.055), (0.10, 0.07), (0.12, 0.08)):
        for _ in range(4):
            grid, centre = _head_on_shoulders(voxel_size, H2, Hr, rng.uniform(0, voxel_size, 3))
            vs = VoxelSet(grid)
            axis_point = centre - [0.0, 0.0, H2]                  # the neck joint, on the axis
            radius, half_length = head_profile(vs, centre, axis_point, 0.125)
            prof.append(half_length / H2 - 1)
            assert abs(radius - Hr) <= 0.004            # the widest section (measured <= 2.1 mm)
            head = np.linalg.norm(vs.pts - centre, axis=1) <= 0.125
            neck = vs.pts[vs.touching(head, ~head)].mean(axis=0)
            ext.append(0.5 * ((vs.pts[head] - neck)[:, 2].max() + 0.5 * voxel_size) / H2 - 1)
    assert np.mean(np.abs(prof)) <= 0.08
    assert np.mean(np.abs(prof)) < np.mean(np.abs(ext))


@pytest.mark.parametrize("voxel_size", [0.02, 0.025, 0.03])
def test_torso_half_width_of_a_voxelised_ellipsoid(voxel_size):
    # A solid ellipsoid voxelised by centre occupancy at a random sub-voxel offset: the run of
    # voxels at its middle gives its half-width within half a voxel, where a cylinder grown by
    # fill (templates.grow) stops well inside it (the bias _half_width corrects).
    from tracker.acquisition import _half_width
    from tracker.voxels import VoxelSet
    rng = np.random.default_rng(7)
    a = np.array([0.12, 0.17, 0.31])
    for _ in range(3):
        c = rng.uniform(0, voxel_size, 3) + 0.5
        origin = np.zeros(3)
        n = int(np.ceil(1.0 / voxel_size))
        g = (np.arange(n) + 0.5) * voxel_size
        X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
        occ = ((X - c[0]) / a[0]) ** 2 + ((Y - c[1]) / a[1]) ** 2 + ((Z - c[2]) / a[2]) ** 2 <= 1
        vs = VoxelSet(VoxelGrid(occ, origin, voxel_size))
        w = _half_width(vs, c, np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]))
        assert abs(w - a[1]) <= 0.5 * voxel_size, (w, a[1])
