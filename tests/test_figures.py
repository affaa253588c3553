"""--figures all | summary | none: the report draws what was asked, says what it left out,
changes no result, and ``voxbench report`` draws every figure later."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from bench.cli import main
from bench.errors import InputError
from bench.judge.report._run_figures import FIGURES, SUMMARY_FIGURES
from bench.runner import run_scenario
from bench.scenario import load_scenario

ALL = set(FIGURES) | {"fig_camera.png", "fig_voxels.png"}


def _scenario():
    return load_scenario("scenarios/static.toml", ["frames=3", "voxels.size_mm=40", "scoring.acquisition_head=false"])


def _figs(d):
    return {p.name for p in d.glob("fig_*.png")}


def _results(d):
    m = json.loads((d / "metrics.json").read_text())
    m.pop("timing_ms")
    est = pd.read_parquet(d / "estimates.parquet")
    return m, est[[c for c in est.columns if not c.startswith("ms_")]]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("figures")
    for figures in ("all", "summary", "none"):
        run_scenario(_scenario(), root / figures, figures=figures)
    return root


def test_the_report_draws_what_was_asked_and_says_what_it_left_out(runs):
    assert _figs(runs / "all") == ALL
    assert _figs(runs / "summary") == set(SUMMARY_FIGURES)
    assert _figs(runs / "none") == set()
    # the truth and camera plots are figures too: only --figures all draws them
    assert {"angles.png", "poses.png", "views.png"} <= {p.name for p in (runs / "all").glob("*.png")}
    assert not list((runs / "none").glob("*.png")) and not list((runs / "summary").glob("[!f]*.png"))
    for figures in ("summary", "none"):
        html = (runs / figures / "report.html").read_text()
        assert f"--figures {figures}" in html and "draws every figure" in html
        assert (runs / figures / "finished.json").is_file()
    assert "--figures" not in (runs / "all" / "report.html").read_text()


def test_figures_change_no_result(runs):
    m_all, e_all = _results(runs / "all")
    for figures in ("summary", "none"):
        m, e = _results(runs / figures)
        assert m == m_all
        pd.testing.assert_frame_equal(e, e_all, check_exact=True)


def test_voxbench_report_draws_every_figure_later(runs, capsys):
    assert main(["report", str(runs / "none")]) == 0
    assert _figs(runs / "none") == ALL
    assert "--figures" not in (runs / "none" / "report.html").read_text()


def test_an_unknown_figures_value_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(InputError, match="--figures must be one of all, summary, none"):
        run_scenario(_scenario(), tmp_path / "x", figures="some")
    assert not (tmp_path / "x").exists()
