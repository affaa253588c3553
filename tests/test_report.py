"""Run reports from a synthetic run folder: scoring from files, HTML that parses, every image
present, scenario strings escaped, and `voxbench report` regenerating it from the files alone."""

from __future__ import annotations

import dataclasses
import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from bench.run_folder import frame_file, silhouette_file, write_labels
from bench.runner import EstimateLog, finish_run
from tracker.body import PART_NAMES, POINT_NAMES, STATE_NAMES, BodyModel, zero_state
from tracker.kinematics import points

#: an adult-sized body (half-dimensions, m)
BODY = BodyModel(lam=((0.1, 0.15, 0.3), (0.09, 0.09, 0.12),
                      (0.05, 0.05, 0.15), (0.05, 0.05, 0.15), (0.04, 0.04, 0.13), (0.04, 0.04, 0.13),
                      (0.07, 0.07, 0.22), (0.07, 0.07, 0.22), (0.05, 0.05, 0.22), (0.05, 0.05, 0.22)))
SHIFT_M = 0.01          # the estimate's error on every scored frame: 10 mm along x
N = 8
MODES = ["acquiring", "refining", "tracking", "tracking", "lost", "tracking", "tracking", "tracking"]


def make_run(d: Path, seed: int = 0) -> Path:
    """Writes a synthetic finished run into d: truth from the kinematics, an estimate shifted
    by SHIFT_M from frame 2 on, cameras, silhouettes, voxels and labels; returns d."""
    import cv2
    import pandas as pd
    from bench.sensing.cameras import make_rig
    from bench.scenario import Scenario, ScoringConfig, scenario_to_toml
    from tracker.cameras import write_rig
    from tracker.grid import VoxelGrid

    rng = np.random.default_rng(seed)
    d.mkdir(parents=True, exist_ok=True)
    # scored from frame 2 on (the shifted estimate); the acquisition head finder needs real voxels
    scen = dataclasses.replace(Scenario(), name="<script>alert(1)</script>", description="a & b", frames=N,
                               scoring=ScoringConfig(from_frame=2, acquisition_head=False))
    from bench.scenario import scenario_from_dict
    import tomllib
    scen = scenario_from_dict(tomllib.loads(scenario_to_toml(scen)))
    (d / "scenario.toml").write_text(scenario_to_toml(scen))
    (d / "body.json").write_text(json.dumps(BODY.to_dict()))

    x = np.tile(zero_state((0.0, 0.0, 1.0)), (N, 1))
    x[:, 7 + 3] = x[:, 7 + 6] = np.radians(-80)          # arms down
    x[:, 7:] += rng.uniform(-0.1, 0.1, size=(N, 16))
    x[:, 7 + 8:7 + 10] = np.abs(x[:, 7 + 8:7 + 10])       # elbows and knees bend the right way
    x[:, 7 + 14:] = np.abs(x[:, 7 + 14:])
    p = np.array([points(BODY, xi) for xi in x])
    times = np.arange(N) / scen.fps
    cols = {"frame": np.arange(N), "time_s": times}
    cols.update({n: x[:, j] for j, n in enumerate(STATE_NAMES)})
    for j, name in enumerate(POINT_NAMES):
        for c, ax in enumerate("xyz"):
            cols[f"{name}_{ax}"] = p[:, j, c]
    pd.DataFrame(cols).to_parquet(d / "truth.parquet")

    cams = make_rig(scen.cameras, scen.voxels.bounds)
    write_rig(cams, d / "cameras")
    log = EstimateLog()
    lengths = np.array([BODY.length(q) for q in PART_NAMES])
    for f in range(N):
        sil = np.zeros((cams[0].height, cams[0].width), np.uint8)
        uv, _ = cams[0].project(p[f])
        for u, v in uv:
            cv2.circle(sil, (int(u), int(v)), 12, 255, -1)
        (d / "silhouettes" / "cam0").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(silhouette_file(d, 0, f)), sil)
        grid = VoxelGrid.empty_like((-1.5, -1.5, 0.0), (1.5, 1.5, 2.2), 0.05)
        idx = np.floor((p[f] - grid.origin) / grid.voxel_size).astype(int)
        occ = grid.occupancy.copy()
        occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        (d / "voxels").mkdir(exist_ok=True)
        VoxelGrid(occ, grid.origin, grid.voxel_size).save(frame_file(d, "voxels", f))
        m = int(occ.sum())
        true_l = rng.integers(0, 10, size=m)
        est_l = true_l.copy()
        est_l[: m // 4] = -1                                  # a quarter unlabeled: 75% accuracy
        write_labels(frame_file(d, "voxel_truth", f), true_l)
        write_labels(frame_file(d, "tracker_labels", f), est_l)
        shift = np.array([SHIFT_M, 0.0, 0.0]) if f >= 2 else np.array([0.2, 0.0, 0.0])
        xe = x[f].copy()
        xe[:3] += shift
        scale = 1.2 if f < 3 else 1.01
        lam = BODY.lam_array
        lam[:, 2] *= scale
        log.append(x=xe, points=p[f] + shift, lengths=lengths * scale, lam=lam, mode=MODES[f],
                   head_found=True, head_meas=p[f, 1] + shift, n_voxels=m,
                   ms={"render": 30.0, "carve": 4.0, "ekf": 2.0 + f})
    finish_run(d, log, times)
    return d


class _Parser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.text, self.open = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.imgs.append(dict(attrs)["src"])
        elif tag not in ("meta", "br", "img"):
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, f"unbalanced </{tag}>"
        self.open.pop()

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("run") / "r")


def test_metrics_from_the_files_match_the_synthetic_errors(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["frames"] == N and m["scored_frames"] == N - 2     # from scoring.from_frame = 2
    assert m["mpjpe_mm"] == pytest.approx(1000 * SHIFT_M)
    assert m["torso_position_error_mm"] == pytest.approx(1000 * SHIFT_M)
    assert m["joint_angle_mae_deg"] == 0.0
    assert m["size_error_pct_max"] == pytest.approx(1.0)        # lengths 1% long at the end
    assert m["size_accurate_frame"] == 3 and m["size_stable_frame"] == 3
    assert m["dimension_error_pct_max"] == pytest.approx(1.0)   # only λ2 is off
    assert m["head_found_rate_acquisition"] is None              # not run: said so, not invented
    assert m["label_accuracy"] == pytest.approx(0.75, abs=0.05)
    assert m["lost_frames"] == 1 and m["reacquisitions"] == 1
    assert m["timing_ms"]["ekf"] == pytest.approx(2.0 + (N - 1) / 2)
    # the head is 10 mm off on the scored frames (from frame 2 on: hits, < 50 mm)
    assert m["head_found_rate"] == 1.0


def test_report_html_parses_every_image_exists_and_strings_are_escaped(run_dir):
    html = (run_dir / "report.html").read_text()
    p = _Parser()
    p.feed(html)
    p.close()
    assert not p.open
    assert len(p.imgs) == 7
    for src in p.imgs:
        assert not src.startswith(("/", "http")) and (run_dir / src).is_file()
    assert "<script>" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "a &amp; b" in html
    text = " ".join(p.text)
    assert "Scored frames" in text
    md = (run_dir / "report.md").read_text()
    for src in p.imgs:
        assert f"]({src})" in md


def test_report_command_regenerates_from_files(run_dir, capsys):
    from bench.cli import main
    (run_dir / "report.html").unlink()
    for f in run_dir.glob("fig_*.png"):
        f.unlink()
    assert main(["report", str(run_dir)]) == 0
    assert (run_dir / "report.html").is_file() and len(list(run_dir.glob("fig_*.png"))) == 7
    assert main(["report", str(run_dir / "nowhere")]) == 2
    assert main(["report", str(run_dir / "cameras")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("voxbench report: error:") for e in err)
