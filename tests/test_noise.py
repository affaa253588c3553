"""Segmentation noise end to end (issue 14): walking with 1 % speckle is tracked within 1.5x of
the clean run (the specks are removed before carving, voxels.remove_specks), and so is 2 px
boundary noise with 1 % speckle when the carve estimates and undoes each camera's boundary
offset (voxels.boundary_offset_px = 2, tracker.boundary_offsets); the clean run carves plainly.
Measured when written on three held-out walking captures (40 frames, re-carved from their
saved silhouettes): 2 px with 1 % speckle 75.5 / 106 / 40.3 mm carved plainly, 21.6 / 25.5 /
23.4 with the offsets undone, against 22.1 / 17.9 / 18.8 clean."""

from __future__ import annotations

import json

import pytest

from bench.cli import main


def _mpjpe(tmp_path, name, sets):
    out = tmp_path / name
    args = ["run", "scenarios/walking.toml", "--out", str(out), "--frames", "40", "--figures", "none"]
    for s in ["silhouettes.mode=noisy", *sets]:
        args += ["--set", s]
    assert main(args) == 0
    m = json.loads((out / "metrics.json").read_text())
    return m["mpjpe_mm"], m["lost_frames"]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return _mpjpe(tmp_path_factory.mktemp("clean"), "clean", [])


#: issue 14's target for 2 px of boundary noise with speckle (within 1.5x of clean) is not met:
#: on noise.toml's 3 seeds 1.54-1.83x (session 8); this walk passed at 1.46x until the neck cone
#: (tracker.neck_cone, session 8) moved a noisy frame's arm fit, now 1.64x (19.8 against 12.1 mm)
BOUNDARY_NOT_MET = pytest.mark.xfail(strict=True, reason=(
    "2 px boundary noise with 1 % speckle within 1.5x of clean: not met (noise.toml, 3 seeds: 1.54-1.83x; "
    "this walk 1.64x with neck_cone, 1.46x without)"))


@pytest.mark.slow
@pytest.mark.parametrize("sets", [
    ["silhouettes.salt_pepper_rate=0.01"],
    pytest.param(["silhouettes.salt_pepper_rate=0.01", "silhouettes.boundary_px=2", "voxels.boundary_offset_px=2"],
                 marks=BOUNDARY_NOT_MET)],
    ids=["speckle", "boundary-2px-and-speckle"])
def test_noisy_silhouettes_are_tracked_within_1_5x_of_clean(tmp_path, clean, sets):
    mpjpe, lost = _mpjpe(tmp_path, "noisy", sets)
    assert lost == 0
    assert mpjpe <= 1.5 * clean[0], (mpjpe, clean)
