"""The bench decides what is scored: runs with the real pipeline and a tracker that lies about
its mode or says nothing for some frames, re-scored by hand from the run's files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from bench.runner import run_scenario
from bench.scenario import load_scenario
from tracker import Tracker
from tracker.body import POINT_NAMES

pytestmark = pytest.mark.slow


class _AlwaysRefining:
    """The real tracker, reporting ``refining`` on every frame."""

    def __init__(self, config):
        self.inner = Tracker(config)

    def step(self, grid):
        est = self.inner.step(grid)
        return dataclasses.replace(est, mode="refining")


class _SilentFrames:
    """The real tracker, returning nothing for frames 5-9 (it still sees them)."""

    def __init__(self, config):
        self.inner, self.frame = Tracker(config), -1

    def step(self, grid):
        self.frame += 1
        est = self.inner.step(grid)
        return None if 5 <= self.frame <= 9 else est


def _points(df) -> np.ndarray:
    return np.stack([df[[f"{p}_x", f"{p}_y", f"{p}_z"]].to_numpy(float) for p in POINT_NAMES], axis=1)


@pytest.fixture(scope="module")
def scenario():
    s = load_scenario("scenarios/walking.toml", ["frames=14", "voxels.size_mm=30.0", "scoring.from_frame=2"])
    return s


@pytest.fixture(scope="module")
def runs(tmp_path_factory, scenario):
    d = tmp_path_factory.mktemp("scoring")
    out = {}
    for name, factory in (("refining", _AlwaysRefining), ("silent", _SilentFrames)):
        out[name] = (d / name, run_scenario(scenario, d / name, tracker_factory=factory))
    return out


def test_a_tracker_that_never_reports_tracking_is_scored_on_every_frame_from_from_frame(runs):
    d, m = runs["refining"]
    est, truth = pd.read_parquet(d / "estimates.parquet"), pd.read_parquet(d / "truth.parquet")
    assert set(est["mode"]) == {"refining"}
    assert m["scored_frames"] == 12 and m["first_scored_frame"] == 2 and m["first_tracking_frame"] is None
    # MPJPE recomputed from the two parquet files over frames >= from_frame
    err = 1000 * np.linalg.norm(_points(est)[2:] - _points(truth)[2:], axis=2)
    assert m["mpjpe_mm"] == pytest.approx(float(err.mean()), rel=1e-9)
    assert json.loads((d / "metrics.json").read_text())["mpjpe_mm"] == m["mpjpe_mm"]
    # the acquisition phase is the bench's too: the frames the subject holds the acquisition pose
    # (checks.json) and frame 0, not the frames the tracker calls refining (all of them here)
    k = max(1, json.loads((d / "checks.json").read_text())["acquisition_frames"])
    err_all = 1000 * np.linalg.norm(_points(est) - _points(truth), axis=2)
    assert m["acquisition_frames"] == k < len(est)
    assert m["acquisition_mpjpe_mm"] == pytest.approx(float(err_all[:k].mean()), rel=1e-9)


def test_frames_without_an_estimate_are_scored_with_the_last_one(runs):
    d, m = runs["silent"]
    est, truth = pd.read_parquet(d / "estimates.parquet"), pd.read_parquet(d / "truth.parquet")
    frames = pd.read_parquet(d / "frames.parquet")
    assert np.isnan(est.loc[5:9, "tx"]).all() and (est.loc[5:9, "mode"] == "lost").all()
    assert frames["held"].tolist() == [f in range(5, 10) for f in range(14)]
    assert m["held_frames"] == 5 and m["unestimated_frames"] == 0 and m["scored_frames"] == 12
    p_est = _points(est)
    p_est[5:10] = p_est[4]                          # the frame-4 estimate, by hand
    err = 1000 * np.linalg.norm(p_est - _points(truth), axis=2)
    np.testing.assert_allclose(frames["mpjpe_mm"].to_numpy()[5:10], err[5:10].mean(axis=1), rtol=1e-9)
    assert m["mpjpe_mm"] == pytest.approx(float(err[2:].mean()), rel=1e-9)


def test_the_acquisition_head_finder_is_scored_on_every_scored_frame(runs):
    d, m = runs["refining"]
    hf = pd.read_parquet(d / "head_finder.parquet")
    truth = pd.read_parquet(d / "truth.parquet")
    err = np.linalg.norm(hf[["head_acq_x", "head_acq_y", "head_acq_z"]].to_numpy() -
                         truth[["head_c_x", "head_c_y", "head_c_z"]].to_numpy(), axis=1)
    assert len(hf) == 14
    assert m["head_found_rate_acquisition"] == pytest.approx(float(np.mean(err[2:] <= 0.05)))
