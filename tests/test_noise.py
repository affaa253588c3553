"""Segmentation noise end to end (issue 14): walking with 1 % speckle is tracked within 1.5x of
the clean run (the specks are removed before carving, voxels.remove_specks); 2 px boundary
noise with speckle, which the issue asks the same of, is not (xfail, strict: it must fail
until it is fixed). Measured when written on held-out captures: speckle 1 % 17.6 mm against
17.3 clean; 2 px boundary noise with 1 % speckle 76 mm."""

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


@pytest.mark.slow
@pytest.mark.parametrize("sets", [
    ["silhouettes.salt_pepper_rate=0.01"],
    pytest.param(["silhouettes.salt_pepper_rate=0.01", "silhouettes.boundary_px=2"],
                 marks=pytest.mark.xfail(strict=True, reason="issue 14: 2 px of boundary noise erodes the hull by "
                                                             "half its voxels; no clean-up undoes a shifted boundary"))],
    ids=["speckle", "boundary-2px-and-speckle"])
def test_noisy_silhouettes_are_tracked_within_1_5x_of_clean(tmp_path, clean, sets):
    mpjpe, lost = _mpjpe(tmp_path, "noisy", sets)
    assert lost == 0
    assert mpjpe <= 1.5 * clean[0], (mpjpe, clean)
