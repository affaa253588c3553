"""The visual hull: carving a rendered sphere and box recovers them, agrees voxel for voxel
with a brute-force projection of every voxel centre, and rejects bad input. With a static
occluder (a box hiding part of a sphere from some cameras) and its masks, the occluder-aware
carve keeps what the occluder hides and none of the occluder itself."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial.transform import Rotation

from bench.sensing.cameras import make_rig
from bench.sensing.render import Renderer
from bench.scenario import CamerasConfig, VoxelsConfig
from tracker.errors import TrackerInputError
from tracker.visual_hull import VisualHull, read_occluder_masks, write_occluder_masks

BOUNDS = VoxelsConfig().bounds
RIG = make_rig(CamerasConfig(), BOUNDS)


def brute_force(cameras, grid, sils, min_views, occluders=None):
    """Returns the occupancy of every voxel centre projected by the plain pinhole formula; with
    occluders, a camera votes for a centre in its silhouette or its occluder mask, and centres
    the occluder masks alone vote for (>= min_views) are empty."""
    idx = np.argwhere(np.ones(grid.shape, bool))
    X = grid.centers(idx)
    votes = np.zeros(len(X), int)
    occ_votes = np.zeros(len(X), int)
    for c, cam in enumerate(cameras):
        Xc = X @ cam.R_cam_world.T + cam.t_cam_world
        u = cam.K[0, 0] * Xc[:, 0] / Xc[:, 2] + cam.K[0, 2]
        v = cam.K[1, 1] * Xc[:, 1] / Xc[:, 2] + cam.K[1, 2]
        col, row = np.floor(u + 0.5).astype(int), np.floor(v + 0.5).astype(int)
        ok = (Xc[:, 2] > 0) & (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
        hit = sils[c][row[ok], col[ok]]
        if occluders is not None:
            hit = hit | occluders[c][row[ok], col[ok]]
            occ_votes[ok] += occluders[c][row[ok], col[ok]]
        votes[ok] += hit
    occupied = votes >= min_views
    if occluders is not None:
        occupied &= occ_votes < min_views
    return occupied.reshape(grid.shape)


@pytest.fixture(scope="module")
def rendered():
    """A sphere and a box, rendered by the default rig."""
    geoms = [SimpleNamespace(name="ball", part="head", type="sphere", size=(0.15, 0, 0)),
             SimpleNamespace(name="brick", part="torso", type="box", size=(0.12, 0.2, 0.3))]
    xpos = np.array([[0.4, -0.3, 1.6], [-0.2, 0.3, 0.7]])
    xmat = np.stack([np.eye(3), Rotation.from_euler("zyx", [30, 10, 5], degrees=True).as_matrix()])
    masks, _ = Renderer(RIG, 640, 480, geoms).render(xpos, xmat)
    return geoms, xpos, xmat, masks


def _inside_depth(X, geoms, xpos, xmat):
    """Returns how deep (m) each point lies inside the sphere or the box (negative outside)."""
    d_ball = geoms[0].size[0] - np.linalg.norm(X - xpos[0], axis=1)
    local = (X - xpos[1]) @ xmat[1]
    d_box = np.min(np.asarray(geoms[1].size) - np.abs(local), axis=1)
    return np.maximum(d_ball, d_box)


@pytest.mark.parametrize("size_mm", [25.0, 40.0])
def test_carving_recovers_sphere_and_box(rendered, size_mm):
    geoms, xpos, xmat, masks = rendered
    vh = VisualHull(RIG, BOUNDS, size_mm * 1e-3)
    res = vh.carve(masks)
    g = res.grid
    np.testing.assert_array_equal(g.occupancy, brute_force(RIG, g, masks, 6))
    X = g.centers(np.argwhere(np.ones(g.shape, bool)))
    depth = _inside_depth(X, geoms, xpos, xmat).reshape(g.shape)
    # every voxel whose centre is inside the shapes by more than the image's quantisation is
    # occupied: half a pixel's diagonal (0.71 px) back-projected at the farthest camera depth
    # (<= 6.5 m here, f = 420 px) is 11 mm; shallower centres may fall in a pixel whose centre
    # misses the shape
    quantum = 0.71 * 6.5 / 420
    assert g.occupancy[depth > quantum].all()
    assert g.occupancy[depth > 0].mean() > 0.95
    # the excess is what this rig's visual hull allows: each occupied centre projects inside the
    # convex outline of the shapes' projection (within a pixel) in every camera
    occ = X[g.occupancy.ravel()]
    rng = np.random.default_rng(4)
    for c, cam in enumerate(RIG):
        outside = np.ones(len(occ), bool)
        for gi, geom in enumerate(geoms):
            if geom.type == "sphere":
                u = rng.normal(size=(4000, 3))
                surf = u / np.linalg.norm(u, axis=1, keepdims=True) * geom.size[0]
            else:
                surf = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * geom.size
            outline = cv2.convexHull(cam.project(surf @ xmat[gi].T + xpos[gi])[0].astype(np.float32))
            uv = cam.project(occ)[0]
            dist = np.array([cv2.pointPolygonTest(outline, (float(a), float(b)), True) for a, b in uv])
            outside &= dist < -1.0
        assert not outside.any(), f"camera {c}: voxels outside the shapes' outline"


def test_surface_voxels_are_the_occupied_ones_with_an_empty_neighbour(rendered):
    _, _, _, masks = rendered
    res = VisualHull(RIG, BOUNDS, 0.025).carve(masks)
    occ = res.grid.occupancy
    ref = occ & ~ndimage.binary_erosion(occ, border_value=0)
    got = np.zeros_like(occ)
    got[tuple(res.surface.T)] = True
    np.testing.assert_array_equal(got, ref)


def test_min_views_and_noisy_silhouettes_match_brute_force(rendered):
    _, _, _, masks = rendered
    rng = np.random.default_rng(8)
    noisy = masks ^ (rng.random(masks.shape) < 0.02)        # salt and pepper everywhere
    for m in (4, 6):
        vh = VisualHull(RIG, BOUNDS, 0.05, min_views=m)
        g = vh.carve(noisy).grid
        np.testing.assert_array_equal(g.occupancy, brute_force(RIG, g, noisy, m))
    # bounds that are not a multiple of the voxel size (a padded grid)
    vh = VisualHull(RIG, ((-1.0, -1.1, 0.0), (1.03, 1.0, 2.07)), 0.03, min_views=5)
    g = vh.carve(masks).grid
    assert g.shape == (68, 70, 69)
    np.testing.assert_array_equal(g.occupancy, brute_force(RIG, g, masks, 5))


def test_empty_silhouettes_give_an_empty_hull():
    res = VisualHull(RIG, BOUNDS, 0.05).carve(np.zeros((6, 480, 640), bool))
    assert not res.grid.occupancy.any() and res.surface.shape == (0, 3)


def test_bad_input():
    vh = VisualHull(RIG, BOUNDS, 0.1)
    with pytest.raises(TrackerInputError, match=r"shape \(6, 480, 640\)"):
        vh.carve(np.zeros((6, 240, 320), bool))
    with pytest.raises(TrackerInputError, match=r"shape \(6, 480, 640\)"):
        vh.carve(np.zeros((5, 480, 640), bool))
    with pytest.raises(TrackerInputError, match="at least one camera"):
        VisualHull([], BOUNDS, 0.1)
    with pytest.raises(TrackerInputError, match="min_views"):
        VisualHull(RIG, BOUNDS, 0.1, min_views=7)
    with pytest.raises(TrackerInputError, match="bounds"):
        VisualHull(RIG, ((0, 0, 0), (1, -1, 1)), 0.1)
    with pytest.raises(TrackerInputError, match="voxel_size"):
        VisualHull(RIG, BOUNDS, 0.0)


@pytest.fixture(scope="module")
def occluded():
    """A sphere with a box between it and cameras 0 and 1 (on +x and at 60°): the sphere's
    silhouettes alone, with the box in the scene (box pixels are not silhouette), and the
    box's own masks (the empty scene)."""
    geoms = [SimpleNamespace(name="ball", part="head", type="sphere", size=(0.25, 0, 0)),
             SimpleNamespace(name="seat", part="seat", type="box", size=(0.1, 0.35, 0.3))]
    xpos = np.array([[0.0, 0.0, 1.0], [0.55, 0.2, 0.8]])
    xmat = np.stack([np.eye(3), Rotation.from_euler("z", 15, degrees=True).as_matrix()])
    alone, _ = Renderer(RIG, 640, 480, geoms, visible=[True, False]).render(xpos, xmat)
    hidden, _ = Renderer(RIG, 640, 480, geoms).render(xpos, xmat)
    plate = Renderer(RIG, 640, 480, geoms, visible=[False, True]).render_occluders(xpos, xmat)
    return geoms, xpos, xmat, alone, hidden, plate


def test_occluder_masks_keep_what_the_occluder_hides_and_drop_the_occluder(occluded):
    geoms, xpos, xmat, alone, hidden, plate = occluded
    # the box hides part of the sphere in some cameras (622 and 193 pixels in cameras 0 and 1
    # when written), and the masks cover those pixels
    assert (alone & ~hidden).sum() > 500
    assert plate[alone & ~hidden].all()
    plain = VisualHull(RIG, BOUNDS, 0.025).carve(alone).grid
    naive = VisualHull(RIG, BOUNDS, 0.025).carve(hidden).grid
    aware = VisualHull(RIG, BOUNDS, 0.025, occluders=plate).carve(hidden).grid
    X = plain.centers(np.argwhere(np.ones(plain.shape, bool)))
    in_ball = (np.linalg.norm(X - xpos[0], axis=1) < geoms[0].size[0]).reshape(plain.shape)
    local = (X - xpos[1]) @ xmat[1]
    in_box = np.all(np.abs(local) < np.asarray(geoms[1].size), axis=1).reshape(plain.shape)
    kept = plain.occupancy & in_ball
    # measured when written: 4192 voxels kept without the box, 2583 by the naive carve
    assert (naive.occupancy & in_ball).sum() < 0.8 * kept.sum()
    assert aware.occupancy[kept].all()
    assert in_box.sum() > 100 and not aware.occupancy[in_box].any()
    # occluded pixels can only add voxels to the naive carve
    assert not (naive.occupancy & ~aware.occupancy).any()


def test_occluder_carve_matches_brute_force(occluded):
    _, _, _, _, hidden, plate = occluded
    rng = np.random.default_rng(11)
    noisy = hidden ^ (rng.random(hidden.shape) < 0.02)
    for m, size in ((6, 0.025), (4, 0.05), (5, 0.03)):
        vh = VisualHull(RIG, BOUNDS, size, min_views=m, occluders=plate)
        res = vh.carve(noisy)
        np.testing.assert_array_equal(res.grid.occupancy, brute_force(RIG, res.grid, noisy, m, plate))
        ref = res.grid.occupancy & ~ndimage.binary_erosion(res.grid.occupancy, border_value=0)
        got = np.zeros_like(ref)
        got[tuple(res.surface.T)] = True
        np.testing.assert_array_equal(got, ref)
    # all-empty masks are no occluder: the plain carve, bit for bit
    plain = VisualHull(RIG, BOUNDS, 0.05).carve(noisy).grid.occupancy
    empty = VisualHull(RIG, BOUNDS, 0.05, occluders=np.zeros_like(plate)).carve(noisy).grid.occupancy
    np.testing.assert_array_equal(empty, plain)


def test_occluder_mask_files_round_trip_and_bad_input(occluded, tmp_path):
    plate = occluded[-1]
    assert read_occluder_masks(tmp_path, RIG) is None        # no folder: no occluder
    write_occluder_masks(plate, tmp_path)
    np.testing.assert_array_equal(read_occluder_masks(tmp_path, RIG), plate)
    cv2.imwrite(str(tmp_path / "occluders" / "cam2.png"), np.zeros((240, 320), np.uint8))
    with pytest.raises(TrackerInputError, match="cam2.png must be 8-bit 640x480"):
        read_occluder_masks(tmp_path, RIG)
    (tmp_path / "occluders" / "cam2.png").unlink()
    with pytest.raises(TrackerInputError, match="cam2.png for camera 2"):
        read_occluder_masks(tmp_path, RIG)
    with pytest.raises(TrackerInputError, match=r"occluders must have shape \(6, 480, 640\)"):
        VisualHull(RIG, BOUNDS, 0.1, occluders=plate[:5])
