"""Lens distortion: the carve's lookups against cv2.projectPoints of the distorted camera, the
distorted render against OpenCV's own undistortion of it, cameras.distortion keys."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from bench.cli import main
from bench.perf.render import walking_poses
from bench.scenario import CamerasConfig, VoxelsConfig
from bench.sensing.cameras import make_rig
from bench.sensing.lens import LensRenderer, undistortion_rays
from bench.sensing.render import Renderer
from tracker.body import PART_NAMES
from tracker.cameras import fold_radius2
from tracker.visual_hull import VisualHull

DIST = (-0.12, 0.03, 0.0008, -0.0005, -0.004)
RIG = dataclasses.replace(CamerasConfig(), distortion=DIST)


def _cv2_pixel(cam, X):
    uv, _ = cv2.projectPoints(np.asarray(X, float).reshape(-1, 3), cam.rvec, cam.t_cam_world, cam.K, cam.dist)
    return uv.reshape(-1, 2)


def test_a_voxel_is_carved_exactly_where_cv2_projects_it_through_the_lens():
    # silhouettes of one pixel per camera: the pixel cv2.projectPoints (the true distorted camera)
    # puts a voxel centre in. The carve (lookups from the calibration handed to it, here the true
    # one) keeps that voxel, and every voxel it keeps projects, by cv2, into those same pixels
    bounds = VoxelsConfig().bounds
    rig = make_rig(RIG, bounds)
    vh = VisualHull(rig, bounds, 0.05)
    rng = np.random.default_rng(3)
    g = vh.template
    tested = 0
    for _ in range(40):
        idx = rng.integers(0, g.shape)
        X = g.centers(idx[None])[0]
        sil = np.zeros((len(rig), rig[0].height, rig[0].width), bool)
        uvs = [_cv2_pixel(cam, X)[0] for cam in rig]
        frac = np.abs((np.array(uvs) + 0.5) % 1.0 - 0.5)
        if np.any(frac > 0.499):          # a centre on a pixel border: either pixel is right
            continue
        for c, uv in enumerate(uvs):
            col, row = np.floor(uv + 0.5).astype(int)
            sil[c, row, col] = True
        occ = vh.carve(sil).grid
        assert occ.occupancy[tuple(idx)]
        for kept in np.argwhere(occ.occupancy):
            Y = g.centers(kept[None])[0]
            for c, cam in enumerate(rig):
                col, row = np.floor(_cv2_pixel(cam, Y)[0] + 0.5).astype(int)
                assert sil[c, row, col]
        tested += 1
    assert tested >= 30


def test_the_carve_lookups_differ_from_a_pinhole_carve():
    # the distortion moves voxels' pixels: carving the same one-pixel silhouettes with the pinhole
    # cameras loses the voxel (so the test above does test the lens)
    bounds = VoxelsConfig().bounds
    rig = make_rig(RIG, bounds)
    pinhole = [dataclasses.replace(c, dist=np.zeros(5)) for c in rig]
    vh = VisualHull(pinhole, bounds, 0.05)
    X = np.array([1.2, 1.2, 0.3])                # near a corner of the volume: far from the image centres
    idx = np.floor((X - vh.template.origin) / 0.05).astype(int)
    X = vh.template.centers(idx[None])[0]
    sil = np.zeros((len(rig), rig[0].height, rig[0].width), bool)
    for c, cam in enumerate(rig):
        col, row = np.floor(_cv2_pixel(cam, X)[0] + 0.5).astype(int)
        sil[c, row, col] = True
    assert not vh.carve(sil).grid.occupancy[tuple(idx)]


def test_the_distorted_render_undistorts_to_the_pinhole_render():
    # an independent route back: OpenCV's initUndistortRectifyMap undistorts the lens render onto
    # the pinhole image, which must match Mitsuba's pinhole render of the same pose (IoU >= 0.97: two
    # nearest-neighbour resamplings move the boundary by up to a pixel); and where cv2.projectPoints
    # puts the head's centre, the lens render sees the head
    bounds = VoxelsConfig().bounds
    rig = make_rig(RIG, bounds)[:3]
    pinhole = [dataclasses.replace(c, dist=np.zeros(5)) for c in rig]
    hum, poses = walking_poses()
    xpos, xmat = poses[len(poses) // 2]
    lens = LensRenderer(rig, rig[0].width, rig[0].height, hum.geoms)
    masks, parts = lens.render(xpos, xmat)
    plain, _ = Renderer(pinhole, rig[0].width, rig[0].height, hum.geoms).render(xpos, xmat)
    head = [i for i, g in enumerate(hum.geoms) if g.part == "head"][0]
    for c, cam in enumerate(rig):
        m1, m2 = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K, (cam.width, cam.height), cv2.CV_32FC1)
        back = cv2.remap(masks[c].view(np.uint8), m1, m2, cv2.INTER_NEAREST) > 0
        iou = (back & plain[c]).sum() / (back | plain[c]).sum()
        assert iou >= 0.97, iou
        assert not np.array_equal(masks[c], plain[c])
        col, row = np.floor(_cv2_pixel(cam, xpos[head])[0] + 0.5).astype(int)
        assert parts[c, row, col] == PART_NAMES.index("head")


def test_undistortion_rays_project_back_onto_their_pixels():
    cam = make_rig(RIG, VoxelsConfig().bounds)[0]
    xy = undistortion_rays(cam).reshape(-1, 2).astype(np.float64)
    X = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
    uv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    cols, rows = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    # float32 rays: 1e-7 of a focal length (4e-5 px) on top of the 1e-6 px iteration
    assert np.abs(uv.reshape(-1, 2) - np.stack([cols.ravel(), rows.ravel()], -1)).max() < 1e-3


def test_a_direction_beyond_the_lens_fold_is_out_of_view():
    # k1 < 0 alone: r (1 + k1 r²) stops growing at r² = -1 / (3 k1)
    assert fold_radius2((-0.2, 0.0, 0.0, 0.0, 0.0)) == pytest.approx(1 / 0.6, rel=1e-3)
    assert fold_radius2((0.0, 0.0, 0.0, 0.0, 0.0)) == np.inf
    cam = dataclasses.replace(make_rig(CamerasConfig(), VoxelsConfig().bounds)[0], dist=np.array([-0.2, 0, 0, 0, 0.0]))
    # a point 70 degrees off the axis: its distorted image folds back into the picture, yet it is not seen
    d = np.array([np.tan(np.radians(70)), 0.0, 1.0])
    X = cam.R_cam_world.T @ (d - cam.t_cam_world)
    assert not cam.pixels(X[None])[2][0]


@pytest.mark.parametrize("value, want", [
    ("[0.1, 0.0]", "cameras.distortion must be 5 numbers"),
    ("[3.0, 0.0, 0.0, 0.0, 0.0]", "|k1|, |k2|, |k3| <= 2.0"),
    ("[-0.9, 0.0, 0.0, 0.0, 0.0]", "folds over inside the image"),
    ("[0.0, 0.0, 0.0, 0.0, nan]", "cameras.distortion[4] must be a finite number"),
])
def test_bad_distortion_is_one_line(value, want, tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["run", "scenarios/walking.toml", "--out", str(out), "--set", f"cameras.distortion={value}"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and want in err, err
    assert "scenarios/walking.toml" in err and not out.exists()
