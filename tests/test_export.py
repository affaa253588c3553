"""Exports read back: CSV and C3D (through ezc3d) equal the run's points, TRC parses as
OpenSim lays it out (header, two label rows, a blank row, data) in the Y-up frame."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from bench.cli import main
from bench.judge.export import R_OSIM_WORLD, marker_names, run_markers
from tracker.body import POINT_NAMES


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from test_report import make_run
    return make_run(tmp_path_factory.mktemp("exp") / "r", seed=4)


def _truth_and_est(run_dir):
    est = pd.read_parquet(run_dir / "estimates.parquet")
    tru = pd.read_parquet(run_dir / "truth.parquet")
    P = lambda df: np.stack([df[[f"{p}_x", f"{p}_y", f"{p}_z"]].to_numpy() for p in POINT_NAMES], axis=1)
    return P(est), P(tru)


def test_csv_round_trip(run_dir, tmp_path):
    assert main(["export", str(run_dir), "--format", "csv", "--out", str(tmp_path / "p.csv")]) == 0
    df = pd.read_csv(tmp_path / "p.csv")
    est, tru = _truth_and_est(run_dir)
    np.testing.assert_allclose(df["est_l_knee_z"], est[:, POINT_NAMES.index("l_knee"), 2], atol=1e-6)
    np.testing.assert_allclose(df["true_head_c_y"], tru[:, POINT_NAMES.index("head_c"), 1], atol=1e-6)
    assert len(df.columns) == 2 + 46 * 3


def test_c3d_read_back_with_ezc3d(run_dir, tmp_path):
    import ezc3d
    assert main(["export", str(run_dir), "--format", "c3d", "--out", str(tmp_path / "p.c3d")]) == 0
    c = ezc3d.c3d(str(tmp_path / "p.c3d"))
    assert c["parameters"]["POINT"]["LABELS"]["value"] == marker_names()
    assert c["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    assert c["parameters"]["POINT"]["RATE"]["value"][0] == pytest.approx(10.0)   # the scenario's fps
    pts = c["data"]["points"]                       # (4, 46, N), mm
    est, tru = _truth_and_est(run_dir)
    # C3D stores 32-bit floats: agreement to ~1e-4 mm at metre scale
    np.testing.assert_allclose(pts[:3, :23].transpose(2, 1, 0), 1000 * est, atol=1e-3)
    np.testing.assert_allclose(pts[:3, 23:].transpose(2, 1, 0), 1000 * tru, atol=1e-3)


def _read_trc(path):
    lines = path.read_text().split("\n")
    head = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    names = [s for s in lines[3].split("\t")[2:] if s]
    assert lines[3].startswith("Frame#\tTime\t")
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"]
    assert lines[5] == ""                                   # the blank row before the data
    data = np.array([[float(v) for v in ln.split("\t")] for ln in lines[6:] if ln])
    return head, names, data


def test_trc_layout_and_y_up_axes(run_dir, tmp_path):
    out = tmp_path / "p.trc"
    assert main(["export", str(run_dir), "--format", "trc", "--out", str(out)]) == 0
    head, names, data = _read_trc(out)
    n = len(pd.read_parquet(run_dir / "truth.parquet"))
    assert head["NumFrames"] == str(n) and head["NumMarkers"] == "46" and head["Units"] == "m"
    assert float(head["DataRate"]) == 10.0 and head["OrigDataStartFrame"] == "1"
    assert names == marker_names()
    assert data[:, 0].tolist() == list(range(1, n + 1))
    np.testing.assert_allclose(data[:, 1], np.arange(n) / 10.0)
    _, tru = _truth_and_est(run_dir)
    k = 23 + POINT_NAMES.index("head_c")
    xyz = data[:, 2 + 3 * k: 5 + 3 * k]
    # OpenSim Y is the world's z (up); X the world x; Z = -world y
    np.testing.assert_allclose(xyz[:, 1], tru[:, POINT_NAMES.index("head_c"), 2], atol=1e-6)
    np.testing.assert_allclose(xyz[:, 2], -tru[:, POINT_NAMES.index("head_c"), 1], atol=1e-6)
    assert np.linalg.det(R_OSIM_WORLD) == pytest.approx(1.0)     # a rotation, not a mirror


def test_export_bad_input_is_one_line_exit_2(run_dir, tmp_path, capsys):
    assert main(["export", str(tmp_path / "none"), "--format", "csv"]) == 2
    assert main(["export", str(run_dir / "cameras"), "--format", "csv"]) == 2
    with pytest.raises(SystemExit) as e:          # argparse's own one-line error
        main(["export", str(run_dir), "--format", "bvh"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3
    markers, t, fps = run_markers(run_dir)
    assert markers.shape == (len(t), 46, 3) and fps == 10.0
