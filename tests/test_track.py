"""voxbench track: the tracker run again on a finished run's capture. With the same tracker it
gives the run's own results (an independent path through the tracker and the scoring: the
capture from files instead of from the renderer); with another it gives another run folder,
whose scenario.toml says which tracker ran; anything but tracker keys is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.cli import main
from bench.runner import retrack_run, run_scenario
from bench.scenario import load_scenario
from bench.sweep import retrack_sweep, run_sweep
from bench.sweep_file import load_sweep


def _results(d):
    m = json.loads((d / "metrics.json").read_text())
    m.pop("timing_ms")
    est = pd.read_parquet(d / "estimates.parquet")
    return m, est[[c for c in est.columns if not c.startswith("ms_") or c in ("ms_simulate", "ms_render", "ms_carve")]]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("track") / "src"
    s = load_scenario("scenarios/walking.toml", ["frames=6", "voxels.size_mm=40"])
    run_scenario(s, d, figures="none")
    return d


def test_the_same_tracker_on_the_capture_gives_the_runs_results(source, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in source.iterdir()}
    retrack_run(source, tmp_path / "again", figures="none")
    m0, e0 = _results(source)
    m1, e1 = _results(tmp_path / "again")
    assert m1 == m0
    pd.testing.assert_frame_equal(e1, e0, check_exact=True)
    assert {p.name: p.stat().st_mtime_ns for p in source.iterdir()} == before      # the source untouched


def test_another_tracker_gives_its_own_run_folder(source, tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["track", str(source), "--out", str(out), "--set", "tracker.profile=paper", "--figures", "none"]) == 0
    assert load_scenario(out / "scenario.toml").tracker.profile == "paper"
    assert (out / "finished.json").is_file()
    m0, _ = _results(source)
    m1, _ = _results(out)
    assert m1["mpjpe_mm"] != m0["mpjpe_mm"]
    # the capture is the source's: same truth, same voxels
    assert (out / "truth.parquet").read_bytes() == (source / "truth.parquet").read_bytes()
    assert sorted(p.name for p in (out / "voxels").iterdir()) == sorted(p.name for p in (source / "voxels").iterdir())
    assert "MPJPE" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--set", "voxels.size_mm=30"], "tracker.* keys only"),
    (["--set", "tracker.q_pos_m=-1"], "q_pos_m"),
])
def test_bad_input_is_one_line_and_exit_2(source, tmp_path, capsys, args, message):
    assert main(["track", str(source), "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_an_unfinished_or_missing_run_is_refused(tmp_path, capsys):
    assert main(["track", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert "expected a run folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def source_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("track_sweep")
    sw = d / "two.toml"
    sw.write_text(f'name = "two"\nbase = "{Path("scenarios/walking.toml").resolve()}"\nseeds = 2\n'
                  '[grid]\n"frames" = [6]\n"voxels.size_mm" = [40.0]\n')
    run_sweep(load_sweep(sw), d / "src", workers=1, figures="none")
    return d / "src"


def test_a_sweep_retracked_with_the_same_tracker_gives_its_results_row_by_row(source_sweep, tmp_path):
    # retrack_sweep drives retrack_run per run (through the sweep's task machinery); the table
    # must be the source's run by run: same names, same metrics (timings aside)
    df = retrack_sweep(source_sweep, tmp_path / "again", [], workers=1, figures="none")
    src = pd.read_parquet(source_sweep / "results.parquet")
    metric = [c for c in src.columns if c.startswith(("mpjpe_mm", "angle_mae_deg", "size_"))]
    assert metric and list(df["label"]) == list(src["label"]) and list(df["run_dir"]) == list(src["run_dir"])
    pd.testing.assert_frame_equal(df[metric], src[metric], check_exact=True)
    man = json.loads((tmp_path / "again" / "sweep.json").read_text())
    assert man["retracked_from"] == str(source_sweep.resolve()) and man["sets"] == []


def test_a_sweep_retracked_with_another_tracker_says_so(source_sweep, tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["track", str(source_sweep), "--out", str(out), "--set", "tracker.profile=paper",
                 "--workers", "1", "--figures", "none"]) == 0
    df = pd.read_parquet(out / "results.parquet")
    src = pd.read_parquet(source_sweep / "results.parquet")
    assert (df["status"] == "ok").all() and len(df) == len(src) == 2
    assert all("profile=paper" in pt["tracker"] for pt in json.loads((out / "sweep.json").read_text())["points"])
    assert not np.allclose(df["mpjpe_mm"], src["mpjpe_mm"])
    for run_dir in df["run_dir"]:
        assert load_scenario(out / run_dir / "scenario.toml").tracker.profile == "paper"
    assert "2 runs re-tracked (2 ok" in capsys.readouterr().out
    # the same folder again without --resume is refused in one line
    assert main(["track", str(source_sweep), "--out", str(out), "--workers", "1"]) == 2
    assert "--resume" in capsys.readouterr().err
