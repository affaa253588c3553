"""voxbench track: the tracker run again on a finished run's capture. With the same tracker it
gives the run's own results (an independent path through the tracker and the scoring: the
capture from files instead of from the renderer); with another it gives another run folder,
whose scenario.toml says which tracker ran; anything but tracker keys is refused."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from bench.cli import main
from bench.runner import retrack_run, run_scenario
from bench.scenario import load_scenario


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
