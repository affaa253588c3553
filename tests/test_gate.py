"""The regression gate: passes on its own baseline, fails on a worse metric, exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.cli import main
from bench.gate import DEFAULT_TOLERANCES, Tolerance, compare, make_baseline
from bench.scenario import load_sweep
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


def test_compare_directions_and_missing_values():
    tols = {"mpjpe_mm": Tolerance("lower", 1.0, 0.0), "label_accuracy": Tolerance("higher", 0.01, 0.0)}
    base = {"r": {"metrics": {"mpjpe_mm": 20.0, "label_accuracy": 0.9}}}
    ok = {"r": {"status": "ok", "metrics": {"mpjpe_mm": 20.9, "label_accuracy": 0.95}}}
    assert compare(ok, tols, base).exit_code == 0
    worse = {"r": {"status": "ok", "metrics": {"mpjpe_mm": 21.5, "label_accuracy": 0.95}}}
    res = compare(worse, tols, base)
    assert res.exit_code == 1 and [r.metric for r in res.rows if not r.passed] == ["mpjpe_mm"]
    lower_acc = {"r": {"status": "ok", "metrics": {"mpjpe_mm": 20.0, "label_accuracy": 0.88}}}
    assert compare(lower_acc, tols, base).exit_code == 1
    none = {"r": {"status": "ok", "metrics": {"mpjpe_mm": None, "label_accuracy": 0.9}}}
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
    assert b["runs"]["seed=3,voxels.size_mm=30"]["metrics"]["mpjpe_mm"] == pytest.approx(17.5)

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
    b = make_baseline({"r": {"status": "ok", "hash": "h", "metrics": {"mpjpe_mm": 1.0}}}, "x")
    assert set(b["tolerances"]) == set(DEFAULT_TOLERANCES)
    assert b["runs"]["r"]["metrics"]["label_accuracy"] is None
