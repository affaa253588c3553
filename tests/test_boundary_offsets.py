"""Carving with per-camera boundary offsets undone (tracker.boundary_offsets, issue 14): a ball,
a trunk and a forearm-thin capsule (round shapes, as a body is: a flat face against the voxel
grid biases the estimate by up to half a voxel's footprint, see the module) rendered by the default rig, each camera's silhouette then
eroded or dilated by a known number of pixels with OpenCV's morphology (not the signed distances
the estimate uses). The estimate recovers the offsets to well under a pixel, finds none in the
rendered silhouettes, and its carve keeps the thin capsule that the plain carve cuts apart and
lies within the estimate's error (under a pixel) of the clean hull on either side."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.sensing.render import Renderer
from tracker.boundary_offsets import carve_with_boundary_offsets, signed_distance
from tracker.visual_hull import VisualHull

from test_visual_hull import BOUNDS, RIG

#: the offset each of the six cameras' silhouettes gets (px; zero-mean, as the estimate assumes)
OFFSETS = np.array([2, -2, 1, -1, -2, 2])


@pytest.fixture(scope="module")
def scene():
    geoms = [SimpleNamespace(name="ball", part="head", type="sphere", size=(0.12, 0, 0)),
             SimpleNamespace(name="trunk", part="torso", type="capsule", size=(0.15, 0.25, 0)),
             SimpleNamespace(name="forearm", part="r_lower_arm", type="capsule", size=(0.035, 0.14, 0))]
    xpos = np.array([[0.1, -0.1, 1.55], [0.0, 0.0, 1.0], [0.35, 0.1, 1.1]])
    xmat = np.stack([np.eye(3), Rotation.from_euler("zyx", [30, 10, 5], degrees=True).as_matrix(),
                     Rotation.from_euler("y", 70, degrees=True).as_matrix()])
    masks, parts = Renderer(RIG, 640, 480, geoms).render(xpos, xmat)
    hull = VisualHull(RIG, BOUNDS, 0.025)
    return masks, parts, hull, (xpos, xmat)


def _offset(masks, offsets):
    out = []
    for m, k in zip(masks, offsets):
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(k) + 1, 2 * abs(k) + 1))
        op = cv2.dilate if k > 0 else cv2.erode
        out.append(op(m.astype(np.uint8), disc).astype(bool) if k else m.copy())
    return np.stack(out)


def test_signed_distance_is_half_a_pixel_past_the_outermost_pixels():
    m = np.zeros((9, 9), bool)
    m[2:7, 2:7] = True
    d = signed_distance(m)
    assert d[4, 4] == pytest.approx(2.5, abs=0.05) and d[2, 4] == pytest.approx(0.5, abs=0.05)
    assert d[1, 4] == pytest.approx(-0.5, abs=0.05) and d[0, 4] == pytest.approx(-1.5, abs=0.05)


def test_the_offsets_are_recovered_and_none_found_in_clean_silhouettes(scene):
    masks, _, hull, _ = scene
    clean = carve_with_boundary_offsets(hull, masks, 2)
    assert np.abs(clean.offsets_px).max() <= 0.6, clean.offsets_px
    noisy = carve_with_boundary_offsets(hull, _offset(masks, OFFSETS), 2)
    err = noisy.offsets_px - OFFSETS
    assert np.abs(err).max() <= 0.8 and np.sqrt(np.mean(err ** 2)) <= 0.5, noisy.offsets_px


def test_the_carve_keeps_the_thin_part_and_lies_within_a_pixel_of_the_clean_hull(scene):
    masks, hull, (xpos, xmat) = scene[0], scene[2], scene[3]
    g = hull.carve(masks).grid
    clean = g.occupancy
    noisy = _offset(masks, OFFSETS)
    plain = hull.carve(noisy).grid.occupancy
    undone = carve_with_boundary_offsets(hull, noisy, 2).hull.grid.occupancy
    # the thin part: the clean hull's voxels whose centres lie inside the capsule
    idx = g.occupied_indices()
    local = (g.centers(idx) - xpos[2]) @ xmat[2]                 # the capsule's axis is its local z
    axis_gap = np.maximum(np.abs(local[:, 2]) - 0.14, 0.0)
    arm_hull = np.zeros_like(clean)
    arm_hull[tuple(idx[np.hypot(np.hypot(local[:, 0], local[:, 1]), axis_gap) <= 0.035].T)] = True
    assert arm_hull.sum() >= 15
    assert (plain & arm_hull).sum() <= 0.5 * arm_hull.sum()     # the eroded cameras cut it apart
    assert (undone & arm_hull).sum() >= 0.9 * arm_hull.sum()
    # the offsets are recovered to under a pixel (the test above), so the carve lies between the
    # clean silhouettes eroded and dilated by one pixel, carved the plain way
    narrow = hull.carve(_offset(masks, [-1] * len(masks))).grid.occupancy
    wide = hull.carve(_offset(masks, [1] * len(masks))).grid.occupancy
    assert narrow.sum() < clean.sum() < wide.sum()
    assert not (narrow & ~undone).any()
    assert not (undone & ~wide).any()


def test_a_bound_must_be_positive(scene):
    masks, _, hull, _ = scene
    with pytest.raises(ValueError, match="bound_px"):
        carve_with_boundary_offsets(hull, masks, 0)


def test_rendered_silhouettes_are_carved_as_they_are(scene):
    masks, _, hull, _ = scene
    plain = hull.carve(masks).grid.occupancy
    undone = carve_with_boundary_offsets(hull, masks, 2).hull.grid.occupancy
    assert (undone ^ plain).sum() <= 0.02 * plain.sum()         # no offset found: almost no change
