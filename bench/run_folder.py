"""A run folder: what a run writes into it, when it is finished, and its name.

* **Finished.** ``finished.json`` (``FINISHED``) is written last, after ``metrics.json`` and
  the report, by ``bench.runner.finish_run``; a run is finished exactly when it is there.
  Every reader of a run's results (``voxbench report``, ``gate``, ``export``,
  ``bench.runner.score_run``) refuses a folder without it (``require_finished``), so a run
  stopped anywhere (Ctrl-C after ``metrics.json``, a rerun stopped halfway, whose new truth
  files lie beside the old estimates) is never read as a result. It holds the resolved
  scenario's hash and the number of frames (no time stamp: the same scenario gives the same
  files).
* **Owned.** A run writes only into a folder that is absent, empty, or a voxbench folder
  (``prepare``): one holding nothing but what a run, ``render`` or ``simulate`` writes
  (``RUN_FILES``, ``RUN_FOLDERS``, ``RUN_PATTERNS``; hidden temporary files of an interrupted
  write). Anything else in it is refused with one line, and before the new run writes, the
  previous one's files are deleted, the completion marker first, so nothing of a longer
  earlier run (frames past the new count, a camera the new rig has not) stays behind.
* **Laid out in one place.** Every file name and the readers and writers of the per-frame
  files live here: ``frame_file`` (``<folder>/<frame:05d>.npz``, ``silhouettes/cam<i>/<frame:05d>.png``),
  ``write_labels`` / ``read_labels`` (``voxel_truth/``, ``tracker_labels/``), ``points_of`` /
  ``point_columns`` (the ``<point>_x/_y/_z`` columns of ``truth.parquet`` and
  ``estimates.parquet``), ``write_body_files`` (``humanoid.xml``, ``body.json``), and the sweep
  folder's names (``SWEEP_MANIFEST``, ``RESULTS_DIR``, ``RESULTS_TABLE``) with ``read_manifest`` and
  ``read_records`` (each run's record, ``results/<hash>.json``).
* **Named safely.** ``safe_name`` turns a scenario name into one folder name (no separator,
  no leading dot, no control character, at most ``MAX_NAME`` characters).
"""

from __future__ import annotations

import fnmatch
import json
import math
import re
import shutil
import zipfile
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from bench.errors import InputError
from bench.fileio import atomic_path, atomic_write_text, check_out_dir, read_json, read_parquet, write_json_atomic
from bench.judge.metrics import TRACKER_STAGES
from tracker.body import PART_NAMES, POINT_NAMES
from tracker.grid import VoxelGrid

__all__ = ["read_voxel_grid", "read_metrics", "METRIC_TABLES", "FINISHED", "RUN_FILES", "RUN_FOLDERS", "RUN_PATTERNS", "MAX_NAME", "is_finished",
           "require_finished", "mark_finished", "prepare", "safe_name", "foreign_entries", "frame_file",
           "silhouette_file", "image_file", "SILHOUETTE_SCORES", "read_silhouettes", "write_labels", "read_labels", "read_labels_checked", "write_voxel_truth", "read_voxel_truth", "point_columns", "points_of",
           "point_table", "write_body_files", "SWEEP_MANIFEST", "RESULTS_DIR", "RESULTS_TABLE", "RESULTS_COLUMNS",
           "read_manifest", "read_records", "stage_seconds", "format_value", "FIGURE_CHOICES",
           "check_figures", "HEAD_FINDER_TABLE"]

#: the completion marker, written last
FINISHED = "finished.json"
#: per frame the acquisition head finder's centre and time (``bench.runner``)
HEAD_FINDER_TABLE = "head_finder.parquet"
#: the files a run (and render, simulate, export's default output) writes at the top of its folder
RUN_FILES = ("scenario.toml", "humanoid.xml", "body.json", "truth.parquet", "checks.json", "angles.png",
             "poses.png", "views.png", "estimates.parquet", HEAD_FINDER_TABLE, "frames.parquet",
             "metrics.json", "report.html", "report.md", "points.csv", "points.c3d", "points.trc", FINISHED,
             "silhouette_scores.parquet")
#: the folders it writes (each wholly its own)
RUN_FOLDERS = ("cameras", "silhouettes", "voxels", "voxel_truth", "tracker_labels", "images")
#: per camera and frame the handed silhouettes' IoU, false-positive and false-negative rates
#: against the exact ones (bench.sensing.capture.write_silhouette_scores)
SILHOUETTE_SCORES = "silhouette_scores.parquet"
#: name patterns of its other files: the report's figures, hidden temporary files
RUN_PATTERNS = ("fig_*.png", ".*")
#: what a run's ``--figures`` may ask for in its report: every figure, the summary
#: (``bench.judge.report._run_figures.SUMMARY_FIGURES``), none (``voxbench report DIR`` draws all)
FIGURE_CHOICES = ("all", "summary", "none")


def check_figures(figures: str) -> None:
    """Raises InputError (one line) unless figures is one of ``FIGURE_CHOICES``."""
    if figures not in FIGURE_CHOICES:
        raise InputError(f"--figures must be one of {', '.join(FIGURE_CHOICES)}, got {figures!r}")
#: longest scenario name (a folder name is at most 255 bytes; the hash and a margin follow it)
MAX_NAME = 120


def is_finished(run_dir) -> bool:
    """Returns whether run_dir holds a finished run (its completion marker)."""
    return (Path(run_dir) / FINISHED).is_file()


def require_finished(run_dir, what: str = "a run folder") -> Path:
    """Returns run_dir as a Path when it holds a finished run; raises InputError (one line)
    when it is not a folder or its run did not finish."""
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(f"expected {what}, got {'a file' if d.exists() else 'nothing'}: {d}")
    if not is_finished(d):
        if (d / "scenario.toml").is_file() or (d / "truth.parquet").is_file():
            raise InputError(f"{d} holds a run that did not finish (no {FINISHED}); run it again")
        raise InputError(f"expected {what} (with {FINISHED}), got {d}")
    marker = read_json(d / FINISHED, "completion marker")
    if marker.get("format") != "voxbench-run/1":
        raise InputError(f"completion marker {d / FINISHED} must have format 'voxbench-run/1', got "
                         f"{marker.get('format')!r}")
    return d


def mark_finished(run_dir, scenario_hash: str, frames: int) -> None:
    """Writes the completion marker (call it last)."""
    write_json_atomic(Path(run_dir) / FINISHED, {"format": "voxbench-run/1", "scenario_hash": scenario_hash,
                                                 "frames": int(frames)})


def _is_run_entry(p: Path) -> bool:
    name = p.name
    if p.is_dir():
        return name in RUN_FOLDERS
    return name in RUN_FILES or any(fnmatch.fnmatchcase(name, pat) for pat in RUN_PATTERNS)


def foreign_entries(out) -> list[str]:
    """Returns the names in folder out that no voxbench run writes (sorted)."""
    return sorted(p.name for p in Path(out).iterdir() if not _is_run_entry(p))


def prepare(out, what: str = "--out", clear: bool = True) -> Path:
    """Returns out once it can take a new run: absent, empty or a voxbench run folder; with
    clear, the previous run's files are deleted (the completion marker first). Raises
    InputError (one line) for a file, a path below a file, or a folder holding anything a
    run does not write."""
    out = check_out_dir(out, what)
    if not out.is_dir():
        return out
    foreign = foreign_entries(out)
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise InputError(f"{what} {out} holds files no voxbench run writes ({shown}); a run writes only into "
                         f"an empty folder or a run folder: choose another {what}")
    if clear:
        (out / FINISHED).unlink(missing_ok=True)
        for p in sorted(out.iterdir()):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    return out


_UNSAFE = re.compile(r"[^\w.+-]+")


def safe_name(name: str) -> str:
    """Returns name as one folder name: every run of characters other than letters, digits
    (any script) and ``. _ + -`` becomes ``_``, leading dots are dropped, at most MAX_NAME characters
    (``scenario`` when nothing is left)."""
    s = _UNSAFE.sub("_", name).lstrip(".")[:MAX_NAME]
    return s or "scenario"


#: the metrics.json keys holding a table {name: number or null} (dimension_error_pct: a table of
#: such tables); the first three are indexed by the report's figures and must be there
METRIC_TABLES = ("joint_angle_mae_deg_per_angle", "joint_angle_rmse_deg_per_angle", "joint_rotation_error_deg",
                 "mpjpe_mm_per_point", "shoulder_swing_error_deg", "shoulder_twist_error_deg", "size_error_pct",
                 "size_error_pct_max_at", "timing_ms", "dimension_error_pct")


def _number_or_null(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))


def read_metrics(path) -> dict:
    """Returns a run's metrics.json; InputError (one line, naming the file and the key) when
    it is not a JSON object of finite numbers or null, tables of them (``METRIC_TABLES``),
    or misses a table the report needs."""
    path = Path(path)
    m = read_json(path, "metrics file")
    for key in METRIC_TABLES[:3]:
        if key not in m:
            raise InputError(f"metrics file {path} lacks {key}")
    reasons = m.get("not_reported", {})      # metric -> why it is null (bench.judge.metrics)
    if not isinstance(reasons, dict) or not all(isinstance(x, str) for x in reasons.values()):
        raise InputError(f"metrics file {path}: not_reported must be a table of reasons (strings)")
    for k, v in m.items():
        if k == "not_reported":
            continue
        if k in METRIC_TABLES:
            if not isinstance(v, dict):
                raise InputError(f"metrics file {path}: {k} must be a table, got {type(v).__name__}")
            for kk, x in v.items():
                rows = x.items() if k == "dimension_error_pct" and isinstance(x, dict) else [(None, x)]
                for k3, y in rows:
                    if not _number_or_null(y):
                        name = f"{k}.{kk}" + (f".{k3}" if k3 is not None else "")
                        raise InputError(f"metrics file {path}: {name} must be a finite number or null, got {y!r:.40}")
        elif isinstance(v, dict):
            bad = next((kk for kk, x in v.items() if not _number_or_null(x)), None)
            if bad is not None:
                raise InputError(f"metrics file {path}: {k}.{bad} must be a finite number or null, "
                                 f"got {v[bad]!r:.40}")
        elif not _number_or_null(v):
            raise InputError(f"metrics file {path}: {k} must be a finite number or null, got {v!r:.40}")
    return m


# ----------------------------------------------------------------------------- per-frame files

def frame_file(run_dir, folder: str, frame: int) -> Path:
    """Returns ``run_dir/<folder>/<frame:05d>.npz`` (folder: voxels, voxel_truth, tracker_labels)."""
    return Path(run_dir) / folder / f"{int(frame):05d}.npz"


def silhouette_file(run_dir, cam: int, frame: int) -> Path:
    """Returns ``run_dir/silhouettes/cam<cam>/<frame:05d>.png``."""
    return Path(run_dir) / "silhouettes" / f"cam{int(cam)}" / f"{int(frame):05d}.png"


def image_file(run_dir, cam: int, frame: int | None) -> Path:
    """Returns ``run_dir/images/cam<cam>/<frame:05d>.png`` (the colour studio's 8-bit sRGB image),
    or for frame None ``run_dir/images/empty/cam<cam>.png`` (the empty studio at time 0)."""
    if frame is None:
        return Path(run_dir) / "images" / "empty" / f"cam{int(cam)}.png"
    return Path(run_dir) / "images" / f"cam{int(cam)}" / f"{int(frame):05d}.png"


def read_silhouettes(run_dir, cameras: int, frame: int) -> np.ndarray:
    """Returns the (C, H, W) bool silhouettes of frame (``silhouette_file``); a missing or
    unreadable image raises InputError naming it."""
    import cv2      # here: only a re-track reads images back, and cv2 is slow to import

    out = []
    for c in range(int(cameras)):
        p = silhouette_file(run_dir, c, frame)
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) if p.is_file() else None
        if img is None:
            raise InputError(f"silhouette {p} is missing or not an image")
        out.append(img > 127)
    return np.array(out, bool)


def write_labels(path, labels: np.ndarray) -> None:
    """Writes per-occupied-voxel labels (part index, -1 none) as .npz key ``labels`` (int8)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, labels=np.asarray(labels, np.int8))     # a few KB: compressing cost more than writing


def read_labels(path) -> Optional[np.ndarray]:
    """Returns the labels array of a labels .npz (key ``labels``), or None when absent."""
    path = Path(path)
    if not path.is_file():
        return None
    with np.load(path) as f:
        return f["labels"].astype(np.int64)


def write_voxel_truth(path, grid, labels: np.ndarray) -> None:
    """Writes a ``voxel_truth/`` .npz atomically: indices (M, 3) int16 of the occupied voxels of
    grid (C order), labels (M,) int8 (``read_labels`` reads them), part_names (10,) str."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            # uncompressed: compressing the ~30 KB of a 25 mm frame cost 2 ms, writing it 0.1 ms
            np.savez(fh, indices=grid.occupied_indices().astype(np.int16),
                     labels=np.asarray(labels, np.int8), part_names=np.array(PART_NAMES))


def read_voxel_truth(path) -> tuple[np.ndarray, np.ndarray]:
    """Returns (indices (M, 3) int, labels (M,) int8) of a ``voxel_truth/`` .npz."""
    with np.load(path) as f:
        return f["indices"].astype(np.int64), f["labels"].astype(np.int8)


def read_labels_checked(path) -> Optional[np.ndarray]:
    """Returns read_labels(path); a damaged file raises InputError naming it."""
    try:
        return read_labels(path)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(f"labels file {path} cannot be read: {type(e).__name__}: {e}") from None


def read_voxel_grid(path):
    """Returns the ``tracker.grid.VoxelGrid`` of a ``voxels/`` .npz; a missing or damaged file
    raises InputError naming it."""
    try:
        return VoxelGrid.load(path)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(f"voxel file {path} cannot be read: {type(e).__name__}: {e}") from None


# ----------------------------------------------------------------------------- point columns

def point_columns(names=POINT_NAMES) -> list[str]:
    """Returns the columns ``<point>_x, <point>_y, <point>_z`` of the points, in order."""
    return [f"{p}_{a}" for p in names for a in "xyz"]


def points_of(df, names=POINT_NAMES) -> np.ndarray:
    """Returns the (N, P, 3) points of a table's ``<point>_x/_y/_z`` columns (m, world)."""
    return np.stack([df[[f"{p}_x", f"{p}_y", f"{p}_z"]].to_numpy(float) for p in names], axis=1)


def point_table(points: np.ndarray, names=POINT_NAMES) -> dict[str, np.ndarray]:
    """Returns the ``<point>_x/_y/_z`` columns {name: (N,)} of points (N, P, 3)."""
    points = np.asarray(points)
    return {f"{p}_{a}": points[:, j, c] for j, p in enumerate(names) for c, a in enumerate("xyz")}


# ----------------------------------------------------------------------------- the subject

def write_body_files(humanoid, out) -> None:
    """Writes out/humanoid.xml and out/body.json for a built humanoid (atomically)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "humanoid.xml", humanoid.to_xml())
    body = humanoid.subject.body.to_dict()
    body["subject"] = {"height_m": humanoid.subject.height_m, "stature_m": humanoid.subject.stature_m,
                       "ankle_height_m": humanoid.subject.ankle_height_m}
    atomic_write_text(out / "body.json", json.dumps(body, indent=2))


# ----------------------------------------------------------------------------- sweep folders

#: a sweep folder's manifest, its per-run records folder and its results table
SWEEP_MANIFEST = "sweep.json"
RESULTS_DIR = "results"
RESULTS_TABLE = "results.parquet"
#: the columns every results table has (``bench.sweep.results_table``)
RESULTS_COLUMNS = ("label", "point", "hash", "status", "error", "run_dir")


def read_manifest(out_dir) -> dict:
    """Returns a sweep folder's sweep.json; InputError (naming the file) when it is not a
    sweep manifest (name, grid, points)."""
    path = Path(out_dir) / SWEEP_MANIFEST
    man = read_json(path, "sweep manifest")
    if not isinstance(man.get("name"), str) or not isinstance(man.get("grid"), dict) \
            or not isinstance(man.get("points"), list) \
            or not all(isinstance(p, dict) and isinstance(p.get("hash"), str) for p in man["points"]):
        raise InputError(f"sweep manifest {path} must hold name, grid and points (each with a hash)")
    seeds = man.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise InputError(f"sweep manifest {path}: seeds must be a positive integer, got {seeds!r:.40}")
    return man


def read_records(out_dir) -> dict[str, dict]:
    """Returns the records under out_dir/results by hash (temporary files ignored)."""
    rdir = Path(out_dir) / RESULTS_DIR
    out = {}
    if rdir.is_dir():
        for p in sorted(rdir.glob("*.json")):
            if p.name.startswith("."):
                continue
            rec = _check_record(read_json(p, "run record"), p)
            out[rec["hash"]] = rec
    return out


#: a record's keys and their types (``bench.sweep.execute_task``)
_RECORD_KEYS = {"hash": str, "label": str, "status": str, "grid": dict, "run_dir": str}


def _check_record(rec: dict, path: Path) -> dict:
    """Returns rec when it has a record's keys (InputError naming the file otherwise)."""
    for k, tp in _RECORD_KEYS.items():
        if not isinstance(rec.get(k), tp):
            raise InputError(f"run record {path}: {k} must be a {tp.__name__}, got {rec.get(k)!r:.40}; "
                             f"delete the file and resume to run it again")
    if rec["status"] == "ok" and not isinstance(rec.get("metrics"), dict):
        raise InputError(f"run record {path}: an ok run must have metrics, got {rec.get('metrics')!r:.40}; "
                         f"delete the file and resume to run it again")
    return rec


def stage_seconds(run_dir) -> Optional[float]:
    """Returns the sum over a run's frames of its timed stages, in s: estimates.parquet's
    ``ms_<stage>`` columns (``bench.judge.metrics.TIMING_STAGES``) and, where the run has one,
    the acquisition head finder's ``ms_head_acq`` (the paper's finder, run on every frame for
    ``head_found_rate_acquisition``); None when the estimates table is missing or damaged (a
    failed run). The tracker's time is counted once: a frame's ``ms_step`` (its whole step)
    where it has one, else the stages it reported of its own (``TRACKER_STAGES``: a run made
    before the step was timed), which the step holds."""
    run_dir = Path(run_dir)
    try:
        est = read_parquet(run_dir / "estimates.parquet", "estimates table")
    except InputError:
        return None
    cols = [c for c in est.columns if c.startswith("ms_")]
    if not cols:
        return None
    own = {f"ms_{s}" for s in TRACKER_STAGES}
    inner = [c for c in cols if c in own]
    other = [c for c in cols if c not in inner and c != "ms_step"]
    tracker = np.nansum(est[inner].to_numpy(float), axis=1) if inner else np.zeros(len(est))
    if "ms_step" in cols:
        step = est["ms_step"].to_numpy(float)
        tracker = np.where(np.isfinite(step), step, tracker)
    total = float(np.nansum(est[other].to_numpy(float))) + float(np.sum(tracker))
    if (run_dir / HEAD_FINDER_TABLE).is_file():
        try:
            head = read_parquet(run_dir / HEAD_FINDER_TABLE, "head finder table", ["ms_head_acq"])
            total += float(np.nansum(head["ms_head_acq"].to_numpy(float)))
        except InputError:
            pass                                # a damaged table: its time is not known, so not counted
    return total / 1e3


def format_value(v: Any) -> str:
    """Returns a grid value as written in a sweep's labels: numbers with %g, a table holding
    only a ``kind`` as that kind (``"motion" = [{kind = "run"}]`` reads motion=run), other
    tables as {key=value,...}."""
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        if set(v) == {"kind"}:
            return format_value(v["kind"])
        return "{" + ",".join(f"{k}={format_value(x)}" for k, x in v.items()) + "}"
    return str(v)
