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
* **Named safely.** ``safe_name`` turns a scenario name into one folder name (no separator,
  no leading dot, no control character, at most ``MAX_NAME`` characters).
"""

from __future__ import annotations

import fnmatch
import re
import shutil
from pathlib import Path

from bench.errors import InputError
from bench.fileio import check_out_dir, read_json, write_json_atomic

__all__ = ["read_metrics", "METRIC_TABLES", "FINISHED", "RUN_FILES", "RUN_FOLDERS", "RUN_PATTERNS", "MAX_NAME", "is_finished",
           "require_finished", "mark_finished", "prepare", "safe_name", "foreign_entries"]

#: the completion marker, written last
FINISHED = "finished.json"
#: the files a run (and render, simulate, export's default output) writes at the top of its folder
RUN_FILES = ("scenario.toml", "humanoid.xml", "body.json", "truth.parquet", "checks.json", "angles.png",
             "poses.png", "views.png", "estimates.parquet", "head_finder.parquet", "frames.parquet",
             "metrics.json", "report.html", "report.md", "points.csv", "points.c3d", "points.trc", FINISHED)
#: the folders it writes (each wholly its own)
RUN_FOLDERS = ("cameras", "silhouettes", "voxels", "voxel_truth", "tracker_labels")
#: name patterns of its other files: the report's figures, hidden temporary files
RUN_PATTERNS = ("fig_*.png", ".*")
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
    import math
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
    for k, v in m.items():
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
