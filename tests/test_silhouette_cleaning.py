"""Silhouette clean-up before carving (tracker.silhouettes, issue 14 item 2): specks are
components under one voxel's footprint in each camera; the clean-up leaves rendered silhouettes (a sphere and a box) and narrow gaps exactly as they are, and the carve of speckled silhouettes,
cleaned, is the carve of the clean ones but for a few voxels, where uncleaned speckle cuts
lines of sight through the shapes."""

import numpy as np
import pytest
from scipy import ndimage

from bench.sensing.cameras import make_rig
from bench.scenario import CamerasConfig
from tracker.silhouettes import clean_silhouettes, remove_specks, speck_areas
from tracker.visual_hull import VisualHull

from test_visual_hull import BOUNDS, RIG, rendered  # noqa: F401  (the rendered sphere and box)


def _footprint_px(cam, size, centre):
    """One voxel's extent in pixels, measured by projecting its two ends sideways to the view."""
    side = np.cross(cam.center - centre, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    uv, _ = cam.project(np.stack([centre - 0.5 * size * side, centre + 0.5 * size * side]))
    return float(np.linalg.norm(uv[1] - uv[0]))


@pytest.mark.parametrize("size_mm", [10.0, 25.0, 60.0])
def test_the_speck_area_is_the_voxel_footprint_squared(size_mm):
    b = np.asarray(BOUNDS, float)
    centre = 0.5 * (b[0] + b[1])
    rig = make_rig(CamerasConfig(focal_px=600.0, radius_m=3.5), BOUNDS)
    for cam, area in zip(rig, speck_areas(rig, size_mm * 1e-3, BOUNDS)):
        fp = _footprint_px(cam, size_mm * 1e-3, centre)
        assert abs(area - max(2.0, fp * fp)) <= 1.0 + 0.02 * fp * fp, (area, fp)   # rounded up


def test_specks_go_and_everything_else_stays():
    img = np.zeros((40, 60), bool)
    img[5:35, 5:20] = True                  # a body part
    img[5:35, 21:30] = True                 # another, a 1 px gap beside it (open to the outside)
    img[15, 10] = False                     # a one-pixel hole inside
    img[20:22, 25:27] = False               # a 4 px hole inside
    img[34, 12] = False                     # a notch in the bottom edge, open to the outside
    img[2, 50] = img[30, 45] = True         # two specks outside
    img[30:33, 50:53] = True                # a 9 px blob outside
    out = remove_specks(img, 5)
    assert out[15, 10] and out[20:22, 25:27].all()              # holes under 5 px filled
    assert not out[34, 12]                                      # a notch is outline, not a hole
    assert not out[2, 50] and not out[30, 45]                   # specks cleared
    assert out[30:33, 50:53].all()                              # a blob of 9 px is kept
    assert not out[5:35, 20].any()                              # the gap stays open
    expect = img.copy()
    expect[15, 10] = True
    expect[20:22, 25:27] = True
    expect[2, 50] = expect[30, 45] = False
    np.testing.assert_array_equal(out, expect)


def test_rendered_silhouettes_pass_unchanged(rendered):  # noqa: F811
    _, _, _, masks = rendered
    np.testing.assert_array_equal(clean_silhouettes(masks, speck_areas(RIG, 0.025, BOUNDS)), masks)


def test_cleaned_speckle_carves_what_the_clean_silhouettes_carve(rendered):  # noqa: F811
    _, _, _, masks = rendered
    rng = np.random.default_rng(21)
    speckled = masks ^ (rng.random(masks.shape) < 0.01)     # 1 % of the pixels flipped, in and out
    vh = VisualHull(RIG, BOUNDS, 0.025)
    clean = vh.carve(masks).grid.occupancy
    raw = vh.carve(speckled).grid.occupancy
    cleaned = vh.carve(clean_silhouettes(speckled, speck_areas(RIG, 0.025, BOUNDS))).grid.occupancy
    n = clean.sum()
    # uncleaned: each hole of the speckle carves a line of sight through the shapes
    assert (clean & ~raw).sum() > 0.03 * n          # measured: 6.5 % of the voxels
    # cleaned: only specks touching the outline are left, and they move a few voxels
    assert (clean ^ cleaned).sum() < 0.01 * n, ((clean ^ cleaned).sum(), n)
    assert (cleaned & ~clean).sum() < 0.002 * n


def _remove_specks_by_scipy(img: np.ndarray, area: int) -> np.ndarray:
    # the definition on the whole image, with scipy's labelling: foreground components
    # (8-connected) under area px cleared, then background components (4-connected) under
    # area px that do not touch the image's border filled
    out = img.copy()
    lab, _ = ndimage.label(out, structure=np.ones((3, 3)))
    sizes = np.bincount(lab.ravel())
    out[(sizes[lab] < area) & (lab > 0)] = False
    lab, _ = ndimage.label(~out)
    sizes = np.bincount(lab.ravel())
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    small = (sizes < area)
    small[0] = False
    small[border] = False
    out[small[lab]] = True
    return out


@pytest.mark.parametrize("seed", range(6))
def test_specks_are_those_of_the_whole_image(seed):
    # remove_specks searches only the foreground's bounding box; the whole image must agree,
    # blobs near the border, specks far from the person, and an empty image included
    rng = np.random.default_rng(seed)
    img = np.zeros((60, 80), bool)
    for _ in range(rng.integers(0, 4)):
        r, c = rng.integers(0, 60), rng.integers(0, 80)
        img[r:r + rng.integers(3, 25), c:c + rng.integers(3, 25)] = True
    img ^= rng.random(img.shape) < rng.choice([0.0, 0.01, 0.05])
    for area in (2, 5, 12):
        np.testing.assert_array_equal(remove_specks(img, area), _remove_specks_by_scipy(img, area))
