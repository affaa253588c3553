"""voxbench render end to end: the files it writes, re-carved by the tracker from the files
alone, and the same scenario twice gives the same bytes."""

import json

import cv2
import numpy as np
import pytest

from bench.cli import main
from bench.scenario import VoxelsConfig
from bench.run_folder import frame_file, read_voxel_truth, silhouette_file
from tracker.cameras import read_rig
from tracker.grid import VoxelGrid
from tracker.silhouettes import clean_silhouettes, speck_areas
from tracker.visual_hull import VisualHull, read_occluder_masks


@pytest.mark.slow
def test_render_writes_what_the_tracker_can_recarve(tmp_path):
    scen = tmp_path / "walk.toml"
    scen.write_text('name = "walk"\nseed = 4\n[motion]\nkind = "walk"\n[cameras]\ntranslation_error_mm = 5.0\n')
    out = tmp_path / "out"
    assert main(["render", str(scen), "--out", str(out), "--frames", "3", "--set", "voxels.size_mm=40"]) == 0
    for name in ("truth.parquet", "views.png", "cameras/true/cam5.yml", "cameras/cam5.yml"):
        assert (out / name).is_file(), name
    cams = read_rig(out / "cameras")
    true = read_rig(out / "cameras" / "true")
    # the tracker's cameras carry the asked calibration error, the true ones do not
    for a, b in zip(cams, true):
        assert np.linalg.norm(a.center - b.center) == pytest.approx(0.005, abs=1e-9)
    for frame in range(3):
        sils = np.stack([cv2.imread(str(silhouette_file(out, c, frame)), cv2.IMREAD_UNCHANGED)
                         for c in range(6)])
        assert sils.dtype == np.uint8 and set(np.unique(sils)) <= {0, 255}
        grid = VoxelGrid.load(frame_file(out, "voxels", frame))
        assert grid.voxel_size == pytest.approx(0.04)
        # the carve median-filters the written silhouettes first ([voxels] median_filter)
        kernels = speck_areas(cams, 0.04, VoxelsConfig().bounds)
        again = VisualHull(cams, VoxelsConfig().bounds, 0.04).carve(clean_silhouettes(sils > 0, kernels))
        np.testing.assert_array_equal(again.grid.occupancy, grid.occupancy)
        idx, labels = read_voxel_truth(frame_file(out, "voxel_truth", frame))
        np.testing.assert_array_equal(idx, grid.occupied_indices())
        # most of a 40 mm hull lies inside the body; the rest is the visual hull's excess
        assert 0.4 < np.mean(labels >= 0) < 1.0
    out2 = tmp_path / "out2"
    assert main(["render", str(scen), "--out", str(out2), "--frames", "3", "--set", "voxels.size_mm=40"]) == 0
    for rel in ("cameras/cam0.yml", "silhouettes/cam3/00002.png", "voxels/00001.npz", "voxel_truth/00002.npz"):
        assert (out / rel).read_bytes() == (out2 / rel).read_bytes(), rel


@pytest.mark.slow
def test_sitting_with_occluder_masks_is_labelled_and_recarvable(tmp_path):
    # The seat hides the calves in some cameras. Measured when written (60 frames, 25 mm):
    # label accuracy 0.95, MPJPE 27.5 mm with the occluder masks; 0.51 and 394 mm without
    # (voxels.occluder_masks=false). The bound leaves room below the measured 0.95.
    out = tmp_path / "sit"
    assert main(["run", "scenarios/sitting.toml", "--out", str(out), "--frames", "40"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["label_accuracy"] >= 0.85, metrics["label_accuracy"]
    # the masks are written beside the tracker's cameras and re-carve the written voxels
    cams = read_rig(out / "cameras")
    masks = read_occluder_masks(out / "cameras", cams)
    assert masks is not None and masks.any(axis=(1, 2)).all()
    frame = 20
    sils = np.stack([cv2.imread(str(silhouette_file(out, c, frame)), cv2.IMREAD_UNCHANGED)
                     for c in range(6)]) > 0
    kernels = speck_areas(cams, 0.025, VoxelsConfig().bounds)
    again = VisualHull(cams, VoxelsConfig().bounds, 0.025, occluders=masks).carve(clean_silhouettes(sils, kernels))
    np.testing.assert_array_equal(again.grid.occupancy, VoxelGrid.load(frame_file(out, "voxels", frame)).occupancy)
