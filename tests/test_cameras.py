"""Cameras: OpenCV YAML round trip through cv2.FileStorage, projection vs cv2.projectPoints,
seeded calibration error, the default rig's view of the volume, bad camera files."""

import dataclasses

import cv2
import numpy as np
import pytest

from bench.sensing.cameras import look_at_camera, make_rig, perturb_rig, read_rig_files, volume_margin_px
from bench.errors import InputError
from bench.scenario import CamerasConfig, VoxelsConfig
from tracker.cameras import Camera, read_camera, read_rig, write_camera, write_rig
from tracker.errors import TrackerInputError


def _random_camera(rng, dist=True) -> Camera:
    R = cv2.Rodrigues(rng.normal(size=3))[0]
    K = np.array([[rng.uniform(300, 900), 0.0, rng.uniform(300, 340)],
                  [0.0, rng.uniform(300, 900), rng.uniform(220, 260)], [0.0, 0.0, 1.0]])
    d = rng.normal(scale=[0.1, 0.05, 1e-3, 1e-3, 0.01]) if dist else np.zeros(5)
    return Camera(K=K, dist=d, R_cam_world=R, t_cam_world=rng.normal(size=3) + [0, 0, 5], width=640, height=480)


def test_yaml_round_trip_through_cv2_filestorage(tmp_path):
    rng = np.random.default_rng(1)
    cam = _random_camera(rng)
    path = tmp_path / "cam0.yml"
    write_camera(cam, path)
    # read with OpenCV directly: the keys and values a calibration tool would see
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert int(fs.getNode("image_width").real()) == 640 and int(fs.getNode("image_height").real()) == 480
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), cam.K)
    np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(), cam.dist)
    np.testing.assert_allclose(cv2.Rodrigues(fs.getNode("rvec").mat())[0], cam.R_cam_world, atol=1e-12)
    np.testing.assert_array_equal(fs.getNode("tvec").mat().ravel(), cam.t_cam_world)
    fs.release()
    back = read_camera(path)
    X = rng.normal(size=(50, 3))
    np.testing.assert_allclose(back.project(X)[0], cam.project(X)[0], atol=1e-9)


def test_reads_a_file_written_by_opencv_itself(tmp_path):
    path = tmp_path / "cam0.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.zeros((5, 1)))
    fs.write("rvec", np.array([[0.1], [0.2], [0.3]]))
    fs.write("tvec", np.array([[0.0], [0.0], [4.0]]))
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.release()
    cam = read_camera(path)
    np.testing.assert_array_equal(cam.K, K)
    np.testing.assert_allclose(cam.rvec, [0.1, 0.2, 0.3], atol=1e-12)


def test_projection_matches_cv2_projectpoints_with_distortion():
    rng = np.random.default_rng(2)
    for _ in range(5):
        cam = _random_camera(rng)
        X = rng.uniform(-1, 1, size=(200, 3))
        uv, z = cam.project(X)
        ref, _ = cv2.projectPoints(X, cam.rvec, cam.t_cam_world, cam.K, cam.dist)
        assert np.all(z > 0)
        np.testing.assert_allclose(uv, ref[:, 0], atol=1e-7)


def test_rig_write_read_gives_the_same_cameras(tmp_path):
    rig = make_rig(CamerasConfig(), VoxelsConfig().bounds)
    write_rig(rig, tmp_path)
    back = read_rig(tmp_path)
    assert len(back) == len(rig) == 6
    for a, b in zip(rig, back):
        np.testing.assert_allclose(b.R_cam_world, a.R_cam_world, atol=1e-12)
        np.testing.assert_allclose(b.t_cam_world, a.t_cam_world, atol=1e-12)
        np.testing.assert_array_equal(b.K, a.K)


def test_default_ring_sees_the_whole_capture_volume():
    bounds = VoxelsConfig().bounds
    rig = make_rig(CamerasConfig(), bounds)
    # every corner of the 3 x 3 x 2.2 m volume lies inside every image: a person standing
    # anywhere in it is fully in view (the projected box contains the person's image)
    assert min(volume_margin_px(c, bounds) for c in rig) > 0
    centre = np.mean(np.asarray(bounds), axis=0)
    for c in rig:
        uv, _ = c.project(centre[None])
        np.testing.assert_allclose(uv[0], [(c.width - 1) / 2, (c.height - 1) / 2], atol=1e-9)
        assert abs(np.linalg.norm(c.center[:2] - centre[:2]) - CamerasConfig().radius_m) < 1e-9


def test_list_layout_and_look_at():
    cfg = dataclasses.replace(CamerasConfig(), layout="list", count=2, positions=((3.0, 0, 1.0), (0, -3.0, 4.0)),
                              targets=((0, 0, 1.0), (0, 0, 0.0)))
    rig = make_rig(cfg, VoxelsConfig().bounds)
    for cam, p, t in zip(rig, cfg.positions, cfg.targets):
        np.testing.assert_allclose(cam.center, p, atol=1e-12)
        uv, z = cam.project(np.array([t]))
        np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
        # world up projects upwards in the image (v decreases)
        uv_up, _ = cam.project(np.array([np.add(t, (0, 0, 0.1))]))
        assert uv_up[0, 1] < uv[0, 1]


def test_calibration_error_has_the_asked_magnitude_and_is_seeded():
    rig = make_rig(CamerasConfig(), VoxelsConfig().bounds)
    a = perturb_rig(rig, 1.5, 20.0, np.random.default_rng(7))
    b = perturb_rig(rig, 1.5, 20.0, np.random.default_rng(7))
    for t, p, q in zip(rig, a, b):
        dR = p.R_cam_world @ t.R_cam_world.T
        angle = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
        assert angle == pytest.approx(1.5, abs=1e-9)
        assert np.linalg.norm(p.center - t.center) == pytest.approx(0.020, abs=1e-12)
        np.testing.assert_array_equal(p.R_cam_world, q.R_cam_world)
    zero = perturb_rig(rig, 0.0, 0.0, np.random.default_rng(0))
    for t, z in zip(rig, zero):
        np.testing.assert_allclose(z.R_cam_world, t.R_cam_world, atol=1e-15)
        np.testing.assert_allclose(z.t_cam_world, t.t_cam_world, atol=1e-12)


def test_bad_camera_files(tmp_path):
    with pytest.raises(TrackerInputError, match="not found"):
        read_camera(tmp_path / "cam0.yml")
    bad = tmp_path / "cam0.yml"
    bad.write_text("%YAML 1.2\n---\ncamera_matrix: [1, 2\n")
    with pytest.raises(TrackerInputError, match="cam0.yml"):
        read_camera(bad)
    write_camera(look_at_camera((4, 0, 2), (0, 0, 1), 420, 640, 480), bad)
    text = bad.read_text().replace("tvec", "tvecs")
    bad.write_text(text)
    with pytest.raises(TrackerInputError, match="tvec must be"):
        read_camera(bad)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(TrackerInputError, match="found none"):
        read_rig(empty)
    with pytest.raises(InputError, match="found none"):       # the bench's one-line error
        read_rig_files(empty)
    gap = tmp_path / "gap"
    write_rig(make_rig(CamerasConfig(), VoxelsConfig().bounds)[:3], gap)
    (gap / "cam1.yml").unlink()
    with pytest.raises(TrackerInputError, match="cam1.yml is missing"):
        read_rig(gap)
