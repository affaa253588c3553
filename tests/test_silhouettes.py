"""Silhouette models: exact is the render; noisy is seeded, bounded by its parameters, and
drops exactly the chosen part in the chosen camera; voxel truth agrees with the geoms."""

import dataclasses

import cv2
import numpy as np
import pytest

from bench.errors import InputError
from bench.scenario import SilhouettesConfig
from bench.sensing.silhouettes import RenderedView, make_silhouette_model
from tracker.body import PART_NAMES


def _view(rng) -> RenderedView:
    """Two cameras of 120 x 160 with a few discs labelled as parts."""
    part_ids = np.full((2, 120, 160), -1, np.int8)
    for c in range(2):
        img = part_ids[c]
        for p in range(4):
            cv2.circle(img, (int(rng.integers(30, 130)), int(rng.integers(30, 90))), int(rng.integers(8, 20)), p, -1)
    return RenderedView(part_ids >= 0, part_ids)


def test_exact_is_the_rendered_mask():
    view = _view(np.random.default_rng(0))
    out = make_silhouette_model(SilhouettesConfig(), 0, 2)(0, view)
    np.testing.assert_array_equal(out, view.masks)
    assert out is not view.masks


def test_noisy_is_seeded_per_frame():
    view = _view(np.random.default_rng(1))
    cfg = SilhouettesConfig(mode="noisy", boundary_px=2, salt_pepper_rate=0.01, holes=2, hole_radius_px=3)
    a = make_silhouette_model(cfg, 5, 2)
    b = make_silhouette_model(cfg, 5, 2)
    np.testing.assert_array_equal(a(3, view), b(3, view))
    b(2, view)                                     # order of frames does not matter
    np.testing.assert_array_equal(a(4, view), b(4, view))
    assert not np.array_equal(a(3, view), a(4, view))
    assert not np.array_equal(a(3, view), make_silhouette_model(cfg, 6, 2)(3, view))


def test_boundary_noise_stays_between_erosion_and_dilation():
    view = _view(np.random.default_rng(2))
    N = 3
    cfg = SilhouettesConfig(mode="noisy", boundary_px=N)
    model = make_silhouette_model(cfg, 0, 2)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * N + 1, 2 * N + 1))
    changed = False
    for frame in range(6):
        out = model(frame, view)
        for c in range(2):
            m = view.masks[c].view(np.uint8)
            lo, hi = cv2.erode(m, disc).astype(bool), cv2.dilate(m, disc).astype(bool)
            assert np.all(out[c] >= lo) and np.all(out[c] <= hi)
            changed |= not np.array_equal(out[c], view.masks[c])
    assert changed


def test_salt_and_pepper_rate():
    view = _view(np.random.default_rng(3))
    out = make_silhouette_model(SilhouettesConfig(mode="noisy", salt_pepper_rate=0.05), 0, 2)(0, view)
    rate = np.mean(out != view.masks)
    assert rate == pytest.approx(0.05, abs=0.005)   # 38400 pixels: binomial std 0.0011


def test_holes_only_remove_pixels():
    view = _view(np.random.default_rng(4))
    out = make_silhouette_model(SilhouettesConfig(mode="noisy", holes=3, hole_radius_px=4), 0, 2)(0, view)
    assert np.all(out <= view.masks) and out.sum() < view.masks.sum()


def test_drop_part_in_one_camera():
    view = _view(np.random.default_rng(5))
    cfg = SilhouettesConfig(mode="noisy", drop_part=PART_NAMES[2], drop_camera=1)
    out = make_silhouette_model(cfg, 0, 2)(0, view)
    np.testing.assert_array_equal(out[0], view.masks[0])
    np.testing.assert_array_equal(out[1], view.masks[1] & (view.part_ids[1] != 2))
    with pytest.raises(InputError, match="drop_part"):
        make_silhouette_model(dataclasses.replace(cfg, drop_part="tail"), 0, 2)
    with pytest.raises(InputError, match="drop_camera"):
        make_silhouette_model(dataclasses.replace(cfg, drop_camera=2), 0, 2)


def test_voxel_truth_agrees_with_the_exact_geom_voxels():
    from types import SimpleNamespace

    from bench.sensing.geom_voxels import voxelize_geoms
    from bench.sensing.voxel_truth import voxel_truth
    from tracker.grid import VoxelGrid

    geoms = [SimpleNamespace(name="a", part="head", type="sphere", size=(0.1, 0, 0)),
             SimpleNamespace(name="b", part="l_thigh", type="capsule", size=(0.05, 0.2, 0))]
    xpos = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 0.5]])
    xmat = np.stack([np.eye(3)] * 2)
    bounds = ((-0.5, -0.5, 0.0), (0.5, 0.5, 1.5))
    exact, labels = voxelize_geoms(geoms, xpos, xmat, bounds, 0.02)
    # a "hull" with excess: the exact voxels dilated by one voxel
    from scipy import ndimage
    hull = VoxelGrid(ndimage.binary_dilation(exact.occupancy), exact.origin, exact.voxel_size)
    truth = voxel_truth(hull, geoms, xpos, xmat)
    idx = hull.occupied_indices()
    np.testing.assert_array_equal(truth, labels[tuple(idx.T)])
    assert (truth == -1).sum() == hull.occupancy.sum() - exact.occupancy.sum()


def test_voxel_truth_of_the_posed_humanoid_is_its_geom_voxels_in_any_point_order():
    # the geoms of the real humanoid (capsules, ellipsoids, spheres), posed: the labels of a dilated hull's voxels (geom_labels, each geom's box a
    # slice of the points by x) against the dense voxelisation (voxelize_geoms), and the
    # same points shuffled
    from scipy import ndimage

    from bench.scenario import SubjectConfig
    from bench.sensing.geom_voxels import geom_labels, voxelize_geoms
    from bench.sensing.voxel_truth import voxel_truth
    from bench.world.humanoid import build_humanoid
    from bench.world.subject import make_subject
    from tracker.body import ANGLES, ANGLE_NAMES, zero_state
    from tracker.grid import VoxelGrid

    subject = make_subject(SubjectConfig(), seed=5)
    hum = build_humanoid(subject)
    x = zero_state((0.2, -0.1, subject.standing_tz()))
    x[ANGLES] = np.random.default_rng(5).uniform(-0.6, 0.6, len(ANGLE_NAMES))
    hum.set_state(x)
    xpos, xmat = hum.geom_poses()
    assert {g.type for g in hum.geoms} >= {"capsule", "ellipsoid"}
    exact, labels = voxelize_geoms(hum.geoms, xpos, xmat, ((-1.5, -1.5, 0.0), (1.5, 1.5, 2.4)), 0.025)
    hull = VoxelGrid(ndimage.binary_dilation(exact.occupancy), exact.origin, exact.voxel_size)
    truth = voxel_truth(hull, hum.geoms, xpos, xmat)
    np.testing.assert_array_equal(truth, labels[tuple(hull.occupied_indices().T)])
    pts = hull.occupied_points()
    perm = np.random.default_rng(1).permutation(len(pts))
    np.testing.assert_array_equal(geom_labels(pts[perm], hum.geoms, xpos, xmat), truth[perm])
