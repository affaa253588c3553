"""The regression gate: passes on its own baseline, fails on a worse metric, exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main
from bench.judge.gate import DEFAULT_TOLERANCES, Tolerance, compare, make_baseline
from bench.sweep_file import load_sweep
from bench.sweep import run_sweep


def _sweep_folder(tmp_path: Path) -> Path:
    from test_sweep import _write_sweep, fake_run
    out = tmp_path / "out"
    run_sweep(load_sweep(_write_sweep(tmp_path, seeds=(0, 1, 3))), out, workers=2, run_fn=fake_run)
    return out


def _edit_record(out: Path, seed: int, **metrics) -> None:
    for p in (out / "results").glob("*.json"):
        rec = json.loads(p.read_text())
        if rec["grid"]["seed"] == seed:
            rec["metrics"].update(metrics)
            p.write_text(json.dumps(rec))


def test_tolerance_limits_by_hand():
    t = Tolerance("lower", 5.0, 0.1)
    assert t.limit(20.0) == 25.0            # abs wins: max(5, 2)
    assert t.limit(100.0) == 110.0          # rel wins: max(5, 10)
    assert Tolerance("higher", 0.03, 0.0).limit(0.9) == pytest.approx(0.87)


def _means(**metrics) -> dict:
    """Returns one-seed summaries {metric: {"mean", "std", "n"}} of plain values."""
    return {k: {"mean": v, "std": None, "n": 0 if v is None else 1} for k, v in metrics.items()}


def test_compare_directions_and_missing_values():
    tols = {"mpjpe_mm": Tolerance("lower", 1.0, 0.0), "label_accuracy": Tolerance("higher", 0.01, 0.0)}
    base = {"r": {"metrics": _means(mpjpe_mm=20.0, label_accuracy=0.9)}}
    ok = {"r": {"status": "ok", "metrics": _means(mpjpe_mm=20.9, label_accuracy=0.95)}}
    assert compare(ok, tols, base).exit_code == 0
    worse = {"r": {"status": "ok", "metrics": _means(mpjpe_mm=21.5, label_accuracy=0.95)}}
    res = compare(worse, tols, base)
    assert res.exit_code == 1 and [r.metric for r in res.rows if not r.passed] == ["mpjpe_mm"]
    lower_acc = {"r": {"status": "ok", "metrics": _means(mpjpe_mm=20.0, label_accuracy=0.88)}}
    assert compare(lower_acc, tols, base).exit_code == 1
    none = {"r": {"status": "ok", "metrics": _means(mpjpe_mm=None, label_accuracy=0.9)}}
    assert compare(none, tols, base).exit_code == 1
    failed = {"r": {"status": "failed", "error": "boom", "metrics": {}}}
    assert compare(failed, tols, base).exit_code == 1
    assert compare({}, tols, base).exit_code == 2


def test_gate_passes_on_its_own_baseline_and_fails_when_a_metric_gets_worse(tmp_path, capsys):
    out = _sweep_folder(tmp_path)
    baseline = tmp_path / "baseline.json"
    assert main(["gate", str(out), "--baseline", str(baseline), "--update"]) == 0
    b = json.loads(baseline.read_text())
    assert set(b["runs"]) == {"seed=0,voxels.size_mm=30", "seed=1,voxels.size_mm=30", "seed=3,voxels.size_mm=30"}
    assert b["runs"]["seed=3,voxels.size_mm=30"]["metrics"]["mpjpe_mm"] == {"mean": pytest.approx(17.5), "std": None,
                                                                          "n": 1}

    assert main(["gate", str(out), "--baseline", str(baseline)]) == 0
    assert "gate: pass" in capsys.readouterr().out

    # Within tolerance (5 mm absolute) still passes, beyond it fails.
    _edit_record(out, 3, mpjpe_mm=17.5 + 4.0)
    assert main(["gate", str(out), "--baseline", str(baseline)]) == 0
    _edit_record(out, 3, mpjpe_mm=17.5 + 6.0)
    assert main(["gate", str(out), "--baseline", str(baseline)]) == 1
    text = capsys.readouterr().out
    assert "FAIL" in text and "REGRESSION" in text
    _edit_record(out, 3, mpjpe_mm=17.5, head_found_rate=0.5)
    assert main(["gate", str(out), "--baseline", str(baseline)]) == 1


def test_gate_bad_input_exits_2(tmp_path, capsys):
    out = _sweep_folder(tmp_path)
    baseline = tmp_path / "baseline.json"
    main(["gate", str(out), "--baseline", str(baseline), "--update"])
    # a run of the baseline missing from the results
    rec = next(p for p in (out / "results").glob("*.json"))
    rec.unlink()
    assert main(["gate", str(out), "--baseline", str(baseline)]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["gate", str(tmp_path / "nowhere"), "--baseline", str(baseline)]) == 2
    assert main(["gate", str(out), "--baseline", str(tmp_path / "none.json")]) == 2
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["gate", str(out), "--baseline", str(tmp_path / "bad.json")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["gate", str(tmp_path / "empty"), "--baseline", str(baseline)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("voxbench gate: error:") for line in err)


def test_update_refuses_failed_runs(tmp_path):
    from bench.errors import InputError
    with pytest.raises(InputError, match="failed"):
        make_baseline({"r": {"status": "failed", "metrics": {}}}, "x")
    b = make_baseline({"r": {"status": "ok", "hashes": ["h"], "metrics": _means(mpjpe_mm=1.0)}}, "x")
    assert set(b["tolerances"]) == set(DEFAULT_TOLERANCES)
    assert b["runs"]["r"]["metrics"]["label_accuracy"] == {"mean": None, "std": None, "n": 0}
    assert b["runs"]["r"]["metrics"]["mpjpe_mm"] == {"mean": 1.0, "std": None, "n": 1}


def _baseline_file(tmp_path, **over) -> Path:
    d = {"format": "voxbench-baseline/2", "tolerances": {"mpjpe_mm": {"better": "lower", "abs": 1.0, "rel": 0.0}},
         "runs": {"r": {"metrics": {"mpjpe_mm": {"mean": 20.0, "std": None, "n": 1}}}}}
    d.update(over)
    p = tmp_path / "b.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("over, message", [
    ({"tolerances": {}}, "no tolerances"),
    ({"runs": {"r": {"metrics": {"mpjpe_mm": {"mean": float("nan"), "std": None, "n": 1}}}}}, "finite number"),
    ({"runs": {"r": {"metrics": {"mpjpe_mm": {"mean": "high", "std": None, "n": 1}}}}}, "finite number"),
    ({"format": "voxbench-baseline/1"}, "regenerate"),
])
def test_a_baseline_that_would_check_nothing_or_holds_no_number_is_refused(tmp_path, over, message):
    from bench.errors import InputError
    from bench.judge.gate import load_baseline
    with pytest.raises(InputError, match=message):
        load_baseline(_baseline_file(tmp_path, **over))


def test_the_gate_compares_the_mean_over_seeds(tmp_path):
    from bench.judge.gate import load_results
    from test_sweep import fake_run
    from bench.sweep import run_sweep as rs
    sw = tmp_path / "sw.toml"
    (tmp_path / "base.toml").write_text('name = "b"\nframes = 5\n[motion]\nkind = "static"\n')
    sw.write_text('name = "s"\nbase = "base.toml"\nseeds = 2\n[grid]\n"voxels.size_mm" = [30.0]\n')
    rs(load_sweep(sw), tmp_path / "o", workers=1, run_fn=fake_run)
    res = load_results(tmp_path / "o")
    # fake_run: 10 + 1.5 seed + 3 for seeds 0 and 1
    assert list(res) == ["voxels.size_mm=30"]
    s = res["voxels.size_mm=30"]["metrics"]["mpjpe_mm"]
    assert s["mean"] == pytest.approx(13.75) and s["n"] == 2 and s["std"] == pytest.approx(1.5 / 2 ** 0.5)
