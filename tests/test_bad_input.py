"""Bad input is one line and exit 2, before anything runs, naming the file and the key; never a
traceback or an internal error (issue 11). Ends with a bounded hypothesis fuzz of the CLI."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pytest

from bench.cli import main
from conftest import REPO, needs_clips

CLIP = REPO / ".." / "shared" / "mocap" / "cmu_131_01_walk.bvh"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    from test_report import make_run
    return make_run(tmp_path_factory.mktemp("bad") / "r")


@pytest.fixture
def run_copy(finished_run, tmp_path):
    d = tmp_path / "r"
    shutil.copytree(finished_run, d)
    return d


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    from bench.sweep_file import load_sweep
    from bench.sweep import run_sweep
    from test_sweep import _write_sweep, fake_run
    t = tmp_path_factory.mktemp("sweep")
    sw = _write_sweep(t, seeds=(0, 1, 3))
    run_sweep(load_sweep(sw), t / "out", workers=1, run_fn=fake_run)
    return t


def one_line(capsys, command: str, rc: int, want: int = 2) -> str:
    """Returns the single stderr line of a CLI call that must have exited with want."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == want, err
    assert len(lines) == 1 and lines[0].startswith(f"voxbench {command}: error:"), err
    assert "Traceback" not in err and "internal error" not in err
    return lines[0]


# ----------------------------------------------------------------------------- damaged run files

DAMAGE = {
    "truncated": lambda b: b[: len(b) // 2],
    "empty": lambda b: b"",
    "binary": lambda b: bytes(range(256)) * 4,
}


@pytest.mark.parametrize("how", sorted(DAMAGE) + ["array", "a string value", "no breakdown"])
def test_report_and_gate_on_a_damaged_metrics_json(run_copy, capsys, how, tmp_path):
    p = run_copy / "metrics.json"
    if how in DAMAGE:
        p.write_bytes(DAMAGE[how](p.read_bytes()))
    else:
        m = json.loads(p.read_text())
        if how == "array":
            m = [m]
        elif how == "a string value":
            m["mpjpe_mm"] = "high"
        else:
            del m["joint_rotation_error_deg"]
        p.write_text(json.dumps(m))
    line = one_line(capsys, "report", main(["report", str(run_copy)]))
    assert str(p) in line
    line = one_line(capsys, "gate", main(["gate", str(run_copy), "--baseline", str(tmp_path / "b.json")]))
    assert str(p) in line


@pytest.mark.parametrize("name", ["estimates.parquet", "frames.parquet", "truth.parquet"])
@pytest.mark.parametrize("how", ["truncated", "garbage", "missing column", "short"])
def test_report_on_a_damaged_table(run_copy, capsys, name, how):
    import pandas as pd
    p = run_copy / name
    if how == "truncated":
        p.write_bytes(p.read_bytes()[:-200])
    elif how == "garbage":
        p.write_bytes(b"PAR1" + bytes(range(256)) * 8 + b"PAR1")
    else:
        df = pd.read_parquet(p)
        df = df.drop(columns=["mpjpe_mm" if name == "frames.parquet" else "head_c_x"]) if how == "missing column" \
            else df.iloc[:-2]
        df.to_parquet(p)
    line = one_line(capsys, "report", main(["report", str(run_copy)]))
    assert name in line
    if name != "frames.parquet":
        assert name in one_line(capsys, "export", main(["export", str(run_copy), "--format", "csv"]))
    assert not (run_copy / "points.csv").exists()


def test_score_run_on_a_damaged_label_file(run_copy):
    from bench.errors import InputError
    from bench.runner import score_run
    (run_copy / "voxel_truth" / "00003.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match="00003.npz"):
        score_run(run_copy)


@pytest.mark.parametrize("content, want", [("[1, 2]", "must hold a JSON"), ('{"acquisition_frames": -3}', "acquisition_frames"),
                                           ('{"acquisition_frames": "ten"}', "acquisition_frames"), ("{not json", "checks.json")])
def test_score_run_and_track_on_a_damaged_checks_json(run_copy, tmp_path, capsys, content, want):
    from bench.errors import InputError
    from bench.runner import score_run
    (run_copy / "checks.json").write_text(content)
    with pytest.raises(InputError, match=want):
        score_run(run_copy)
    line = one_line(capsys, "track", main(["track", str(run_copy), "--out", str(tmp_path / "t")]))
    assert "checks.json" in line or "checks file" in line
    assert not (tmp_path / "t" / "finished.json").exists()


# ----------------------------------------------------------------------------- the gate

def test_gate_refuses_a_binary_baseline_a_word_for_a_number_and_no_tolerances(finished_run, tmp_path, capsys):
    b = tmp_path / "b.json"
    assert main(["gate", str(finished_run), "--baseline", str(b), "--update"]) == 0
    capsys.readouterr()
    good = json.loads(b.read_text())
    b.write_bytes(bytes(range(256)))
    assert str(b) in one_line(capsys, "gate", main(["gate", str(finished_run), "--baseline", str(b)]))
    bad = json.loads(json.dumps(good))
    run = next(iter(bad["runs"]))
    bad["runs"][run]["metrics"]["mpjpe_mm"]["mean"] = "high"
    b.write_text(json.dumps(bad))
    assert "finite number" in one_line(capsys, "gate", main(["gate", str(finished_run), "--baseline", str(b)]))
    b.write_text(json.dumps(good).replace('"mean": ' + json.dumps(good["runs"][run]["metrics"]["mpjpe_mm"]["mean"]),
                                          '"mean": NaN', 1))
    assert "finite number" in one_line(capsys, "gate", main(["gate", str(finished_run), "--baseline", str(b)]))
    b.write_text(json.dumps({**good, "tolerances": {}}))
    assert "no tolerances" in one_line(capsys, "gate", main(["gate", str(finished_run), "--baseline", str(b)]))
    b.write_text(json.dumps({**good, "format": "voxbench-baseline/1"}))
    assert "regenerate" in one_line(capsys, "gate", main(["gate", str(finished_run), "--baseline", str(b)]))


def test_a_sweep_with_a_failed_run_exits_1(tmp_path, capsys, monkeypatch):
    # fake_run fails seed 2; the CLI's sweep must say so with its exit status
    import bench.sweep
    from test_sweep import _write_sweep, fake_run
    real = bench.sweep.run_sweep
    monkeypatch.setattr(bench.sweep, "run_sweep", lambda *a, **k: real(*a, **k, run_fn=fake_run))
    sw = _write_sweep(tmp_path, seeds=(1, 2))
    assert main(["sweep", str(sw), "--out", str(tmp_path / "o"), "--workers", "1"]) == 1
    assert "failed seed=2" in capsys.readouterr().out.replace(",voxels.size_mm=30", "")


def test_show_refuses_set_on_a_sweep(capsys):
    line = one_line(capsys, "show", main(["show", "scenarios/sweeps/ci.toml", "--set", "bogus"]))
    assert "sweep" in line


# ----------------------------------------------------------------------------- damaged sweep files

@pytest.mark.parametrize("name", ["sweep.json", "results.parquet", "record"])
def test_report_and_resume_on_a_damaged_sweep(sweep_folder, tmp_path, capsys, name):
    out = tmp_path / "out"
    shutil.copytree(sweep_folder / "out", out)
    p = next((out / "results").glob("*.json")) if name == "record" else out / name
    p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])
    rc = main(["report", str(out)])
    if name == "record":                 # the report reads results.parquet alone: the right result
        assert rc == 0
        capsys.readouterr()
    else:
        assert p.name in one_line(capsys, "report", rc)
    rc = main(["sweep", str(sweep_folder / "s.toml"), "--out", str(out), "--resume"])
    if name == "results.parquet":        # the table is made again from the records: the right result
        assert rc == 0 and "3 runs (3 ok, 0 failed)" in capsys.readouterr().out
    else:
        assert p.name in one_line(capsys, "sweep", rc)


# ----------------------------------------------------------------------------- commands' own options

def test_humanoid_negative_seed_and_a_scheduler_that_is_no_address(capsys, tmp_path):
    assert "--seed" in one_line(capsys, "humanoid", main(["humanoid", "--height-mm", "1700", "--seed", "-1",
                                                          "--out", str(tmp_path / "h")]))
    line = one_line(capsys, "sweep", main(["sweep", "scenarios/sweeps/ci.toml", "--executor", "dask",
                                           "--scheduler", "notaurl", "--out", str(tmp_path / "s")]))
    assert "--scheduler" in line
    assert not (tmp_path / "h").exists() and not (tmp_path / "s").exists()


# ----------------------------------------------------------------------------- validated before anything runs

EARLY = {
    "drop_part": (["silhouettes.mode=\"noisy\"", "silhouettes.drop_part=\"tentacle\""], "silhouettes.drop_part"),
    "drop_camera": (["silhouettes.mode=\"noisy\"", "silhouettes.drop_part=\"head\"", "silhouettes.drop_camera=9"],
                    "silhouettes.drop_camera"),
    "position is target": (["cameras.layout=\"list\"", "cameras.count=2",
                            "cameras.positions=[[4.0, 0.0, 2.0], [0.0, 4.0, 2.0]]",
                            "cameras.targets=[[0.0, 0.0, 1.0], [0.0, 4.0, 2.0]]"], r"cameras.targets\[1\]"),
    "nan position": (["cameras.layout=\"list\"", "cameras.count=1", "cameras.positions=[[nan, 0.0, 2.0]]",
                      "cameras.targets=[[0.0, 0.0, 1.0]]"], r"cameras.positions\[0\]\[0\]"),
    "nan bounds": (["voxels.bounds=[[-1.5, -1.5, 0.0], [1.5, nan, 2.4]]"], r"voxels.bounds\[1\]\[1\]"),
    "negative thigh": (["subject.length_mm={thigh = -300}"], "subject.length_mm.thigh"),
    "tentacle": (["subject.length_mm={tentacle = 300}"], "subject.length_mm.tentacle"),
    "nan thigh": (["subject.length_mm={thigh = nan}"], "subject.length_mm.thigh"),
    "camera inside the volume": (["cameras.radius_m=0.5"], "camera 0 stands inside the capture volume"),
    "volume behind a camera": (["cameras.layout=\"list\"", "cameras.count=1", "cameras.positions=[[4.0, 0.0, 1.0]]",
                                "cameras.targets=[[8.0, 0.0, 1.0]]"], "behind it"),
    "nul in name": (["name=\"a\\u0000b\""], "control characters"),
    "long name": ([f"name=\"{'n' * 300}\""], "1 to 120 characters"),
}


@pytest.mark.parametrize("case", sorted(EARLY))
def test_bad_keys_are_refused_before_anything_runs_naming_file_and_key(case, tmp_path, capsys):
    import re
    sets, key = EARLY[case]
    out = tmp_path / "out"
    argv = ["run", "scenarios/walking.toml", "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    line = one_line(capsys, "run", main(argv))
    assert re.search(key, line), line
    assert "scenarios/walking.toml" in line
    assert not out.exists()          # refused before anything was written


def test_a_camera_that_sees_only_part_of_the_volume_is_said(tmp_path):
    from bench.sensing.cameras import rig_view, rig_view_warning
    from bench.scenario import load_scenario
    s = load_scenario("scenarios/walking.toml", ["cameras.focal_px=900"])
    view = rig_view(s.cameras, s.voxels.bounds)
    assert view["partial_cameras"] == list(range(6)) and view["min_margin_px"] < 0
    assert "only part of the capture volume" in rig_view_warning(view)
    ok = load_scenario("scenarios/walking.toml")
    assert rig_view_warning(rig_view(ok.cameras, ok.voxels.bounds)) is None


def test_the_report_warns_of_a_partial_rig(run_copy):
    (run_copy / "checks.json").write_text(json.dumps({"camera_view": {
        "whole_volume_in_view": False, "partial_cameras": [2], "min_margin_px": -40.0}}))
    from bench.judge.report import write_run_report
    write_run_report(run_copy)
    assert "camera 2 sees only part of the capture volume" in (run_copy / "report.html").read_text()


# ----------------------------------------------------------------------------- BVH

def _short_clip(tmp_path: Path, frames: int = 30, frame_time: str = "0.0083333", value: str | None = None) -> Path:
    text = CLIP.read_text()
    head, _, body = text.partition("MOTION")
    rows = body.strip().splitlines()[2:2 + frames]
    if value is not None:
        vals = rows[3].split()
        vals[7] = value
        rows[3] = " ".join(vals)
    p = tmp_path / "clip.bvh"
    p.write_text(f"{head}MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n" + "\n".join(rows) + "\n")
    return p


@needs_clips
@pytest.mark.parametrize("case", ["inf frame time", "nan value", "huge value", "start past the end"])
def test_a_bvh_that_would_hold_one_frame_or_overflow_is_refused(tmp_path, capsys, case):
    kw = {"inf frame time": {"frame_time": "inf"}, "nan value": {"value": "nan"},
          "huge value": {"value": "1e308"}, "start past the end": {}}[case]
    _short_clip(tmp_path, **kw)
    scen = tmp_path / "s.toml"
    start = "\nstart_s = 1.0" if case == "start past the end" else ""
    scen.write_text(f'name = "b"\nframes = 2\n[motion]\nkind = "bvh"\nclip = "clip.bvh"{start}\n')
    line = one_line(capsys, "simulate", main(["simulate", str(scen), "--out", str(tmp_path / "o")]))
    assert "clip.bvh" in line
    assert {"inf frame time": "Frame Time", "nan value": "finite", "huge value": "finite",
            "start past the end": "motion.start_s"}[case] in line
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- item 11: report.md

def test_report_md_escapes_a_script_name(finished_run):
    # make_run names its scenario "<script>alert(1)</script>"
    md = (finished_run / "report.md").read_text()
    assert "<script>" not in md and "&lt;script&gt;alert(1)&lt;/script&gt;" in md


# ----------------------------------------------------------------------------- the fuzz

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

#: bounded for CI: derandomized, a fixed number of examples per target (about 30 s in all on 2 cores)
FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

KEYS = ["name", "frames", "fps", "seed", "description", "subject.height_mm", "subject.variation",
        "subject.length_mm", "motion.kind", "motion.speed_mps", "motion.acquisition_s", "cameras.count",
        "cameras.layout", "cameras.radius_m", "cameras.height_m", "cameras.positions", "cameras.targets",
        "cameras.focal_px", "silhouettes.mode", "silhouettes.drop_part", "silhouettes.drop_camera",
        "voxels.size_mm", "voxels.bounds", "voxels.min_views", "tracker.labeling", "tracker.profile",
        "tracker.head_min_diameter_m", "scoring.from_frame", "bogus", "cameras.bogus"]
scalars = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans(), st.text(max_size=12), st.sampled_from(["walk", "ring", "list", "noisy", "head",
                                                                          "paper", "bvh", "\x00", "../x"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
    st.sampled_from(["thigh", "kind", "x", "tentacle"]), inner, max_size=2), max_leaves=6)


def _toml(sets: dict) -> str:
    from bench.toml_schema import toml_value
    lines = []
    for k, v in sets.items():
        try:
            lines.append(f"{k} = {toml_value(v)}")
        except TypeError:
            pass
    return "\n".join(lines) + "\n"


def _assert_clean(rc: int, err: str, ok=(0, 2)):
    assert rc in ok, err
    assert "Traceback" not in err and "internal error" not in err, err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err


@FUZZ
@given(sets=st.dictionaries(st.sampled_from(KEYS), values, max_size=4))
def test_fuzz_generated_scenarios(sets, capsys):
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "s.toml"
        # dotted keys are TOML's own: "cameras.count = 3" sets [cameras] count
        p.write_text(_toml(sets), encoding="utf-8")
        rc = main(["show", str(p)])
        _assert_clean(rc, capsys.readouterr().err)


def _mutate_json(draw, obj):
    how = draw(st.sampled_from(["delete", "replace", "truncate", "bytes"]))
    text = json.dumps(obj)
    if how == "truncate":
        return text[: draw(st.integers(0, len(text)))].encode()
    if how == "bytes":
        return draw(st.binary(max_size=64))
    keys = list(obj)
    k = draw(st.sampled_from(keys))
    if how == "delete":
        obj = {kk: v for kk, v in obj.items() if kk != k}
    else:
        obj = {**obj, k: draw(values)}
    return json.dumps(obj, allow_nan=True).encode()


@FUZZ
@given(data=st.data())
def test_fuzz_mutated_metrics_json_to_the_gate(finished_run, data, capsys):
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "r"
        shutil.copytree(finished_run, d)
        b = Path(t) / "b.json"
        assert main(["gate", str(d), "--baseline", str(b), "--update"]) == 0
        m = json.loads((d / "metrics.json").read_text())
        (d / "metrics.json").write_bytes(_mutate_json(data.draw, m))
        capsys.readouterr()
        rc = main(["gate", str(d), "--baseline", str(b)])
        _assert_clean(rc, capsys.readouterr().err, ok=(0, 1, 2))


def _mutate_bytes(draw, raw: bytes) -> bytes:
    how = draw(st.sampled_from(["truncate", "flip", "splice"]))
    if how == "truncate":
        return raw[: draw(st.integers(0, len(raw) - 1))]
    i = draw(st.integers(0, len(raw) - 1))
    if how == "flip":
        return raw[:i] + bytes([raw[i] ^ draw(st.integers(1, 255))]) + raw[i + 1:]
    return raw[:i] + draw(st.binary(min_size=1, max_size=32)) + raw[i + 8:]


def _run_on_mutated_copy(finished_run, data, name, argv, capsys) -> None:
    """Runs the CLI (argv, the run folder appended after the command) on a copy of the finished
    run whose file name is mutated; asserts a clean exit."""
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "r"
        shutil.copytree(finished_run, d)
        (d / name).write_bytes(_mutate_bytes(data.draw, (d / name).read_bytes()))
        rc = main([argv[0], str(d), *argv[1:]])
        _assert_clean(rc, capsys.readouterr().err)


@settings(FUZZ, max_examples=30)
@given(data=st.data(), name=st.sampled_from(["estimates.parquet", "truth.parquet", "scenario.toml"]))
def test_fuzz_mutated_tables_to_export(finished_run, data, name, capsys):
    _run_on_mutated_copy(finished_run, data, name, ["export", "--format", "csv"], capsys)


@settings(FUZZ, max_examples=10)
@given(data=st.data(), name=st.sampled_from(["frames.parquet", "metrics.json", "body.json"]))
def test_fuzz_mutated_files_to_the_report(finished_run, data, name, capsys):
    _run_on_mutated_copy(finished_run, data, name, ["report"], capsys)


@needs_clips
@settings(FUZZ, max_examples=20)
@given(token=st.sampled_from(["nan", "inf", "-inf", "1e308", "x", "", "1e5", "0x10"]),
       where=st.sampled_from(["value", "offset", "frame time", "frames", "cut"]))
def test_fuzz_mutated_bvh_to_simulate(token, where, capsys):
    with tempfile.TemporaryDirectory() as t:
        t = Path(t)
        clip = _short_clip(t, frames=12)
        text = clip.read_text()
        if where == "value":
            lines = text.splitlines()
            vals = lines[-3].split()
            vals[5] = token or "-"
            lines[-3] = " ".join(vals)
            text = "\n".join(lines) + "\n"
        elif where == "offset":
            text = text.replace("OFFSET 2.49329", f"OFFSET {token}", 1)
        elif where == "frame time":
            text = text.replace("Frame Time: 0.0083333", f"Frame Time: {token}")
        elif where == "frames":
            text = text.replace("Frames: 12", f"Frames: {token}")
        else:
            text = text[: len(text) // 3]
        clip.write_text(text)
        (t / "s.toml").write_text('name = "b"\nframes = 1\nscoring.from_frame = 0\n[motion]\nkind = "bvh"\n'
                                  'clip = "clip.bvh"\n')
        rc = main(["simulate", str(t / "s.toml"), "--out", str(t / "o")])
        _assert_clean(rc, capsys.readouterr().err)
