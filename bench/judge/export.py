"""Export a run's estimated and true 23 points for biomechanics tools: C3D, TRC, CSV.

Markers are named ``est_<point>`` (the tracker's model points) and ``true_<point>`` (the
humanoid's sites), POINT_NAMES order, estimates first. A frame the tracker has no
estimate for is written as missing (NaN in CSV/C3D, empty cells in TRC).

Axes and units
--------------
* CSV: the bench's world frame (z up, metres), columns ``frame, time_s, <marker>_x/_y/_z``.
* C3D (through ezc3d): the world frame (z up, the usual C3D lab frame), millimetres,
  ``POINT:RATE`` the scenario's fps, ``POINT:UNITS`` = mm.
* TRC (as OpenSim reads it): OpenSim's Y-up frame in metres: X_osim = x_world,
  Y_osim = z_world (up), Z_osim = -y_world (a proper rotation, -90 degrees about x);
  frames numbered from 1, ``Time`` = (Frame# - 1) / DataRate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench.errors import InputError
from bench.fileio import atomic_path, atomic_write_text, check_out_file, read_parquet
from bench.run_folder import point_columns, points_of, require_finished
from bench.scenario import load_scenario
from tracker.body import POINT_NAMES

__all__ = ["FORMATS", "marker_names", "run_markers", "export_run", "write_csv", "write_c3d", "write_trc",
           "R_OSIM_WORLD"]

FORMATS = ("c3d", "trc", "csv")
#: world (z up) -> OpenSim (y up): rows are the OpenSim axes in world coordinates
R_OSIM_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def marker_names() -> list[str]:
    """Returns the 46 marker names: est_<point> then true_<point>."""
    return [f"est_{p}" for p in POINT_NAMES] + [f"true_{p}" for p in POINT_NAMES]


def run_markers(run_dir) -> tuple[np.ndarray, np.ndarray, float]:
    """Returns (markers (N, 46, 3) world metres, time_s (N,), fps) of a finished run folder
    (``bench.run_folder.require_finished``); a bad file raises InputError naming it."""
    d = require_finished(run_dir, "a run folder with estimates.parquet, truth.parquet and scenario.toml")
    need = [n for n in ("estimates.parquet", "truth.parquet", "scenario.toml") if not (d / n).is_file()]
    if need:
        raise InputError(f"expected a run folder with estimates.parquet, truth.parquet and scenario.toml, got {d} "
                         f"(missing {', '.join(need)})")
    cols = point_columns()
    truth = read_parquet(d / "truth.parquet", "truth table", numeric=["frame", "time_s", *cols])
    est = read_parquet(d / "estimates.parquet", "estimates table", numeric=["frame", *cols])
    if len(est) != len(truth) or not np.array_equal(est["frame"].to_numpy(), truth["frame"].to_numpy()):
        raise InputError(f"estimates.parquet ({len(est)} rows) and truth.parquet ({len(truth)} rows) of {d} cover "
                         f"different frames")
    fps = load_scenario(d / "scenario.toml").fps
    return np.concatenate([points_of(est), points_of(truth)], axis=1), truth["time_s"].to_numpy(float), fps


def write_csv(path, markers: np.ndarray, time_s: np.ndarray) -> None:
    """Writes markers (N, M, 3) metres, world frame, as CSV (frame, time_s, <name>_x/_y/_z)."""
    cols = {"frame": np.arange(len(markers)), "time_s": time_s}
    for i, name in enumerate(marker_names()):
        for c, axis in enumerate("xyz"):
            cols[f"{name}_{axis}"] = markers[:, i, c]
    with atomic_path(path) as tmp:
        pd.DataFrame(cols).to_csv(tmp, index=False, float_format="%.6f")


def write_c3d(path, markers: np.ndarray, fps: float) -> None:
    """Writes markers (N, M, 3) metres as a C3D file in millimetres (world frame, z up)."""
    import ezc3d    # here: only the C3D format needs it
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [float(fps)]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(marker_names())
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, markers.shape[1], markers.shape[0]))
    pts[:3] = 1000.0 * markers.transpose(2, 1, 0)
    c3d["data"]["points"] = pts
    with atomic_path(path, suffix=".c3d") as tmp:      # ezc3d appends .c3d to any other name
        c3d.write(str(tmp))
        if tmp.stat().st_size == 0:
            raise RuntimeError(f"ezc3d wrote nothing to {tmp.name}")


def write_trc(path, markers: np.ndarray, fps: float) -> None:
    """Writes markers (N, M, 3) world metres as an OpenSim TRC file (Y up, metres)."""
    names = marker_names()
    n = len(markers)
    P = markers @ R_OSIM_WORLD.T
    path = Path(path)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{fps:g}\t{fps:g}\t{n}\t{len(names)}\tm\t{fps:g}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{m}\t\t" for m in names).rstrip("\t"),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(names) + 1)),
        "",
    ]
    for f in range(n):
        vals = ["" if not np.isfinite(v) else f"{v:.6f}" for v in P[f].ravel()]
        lines.append(f"{f + 1}\t{f / fps:.6f}\t" + "\t".join(vals))
    atomic_write_text(path, "\n".join(lines) + "\n")


def export_run(run_dir, fmt: str, out=None) -> Path:
    """Writes the run's markers as fmt (c3d, trc, csv) to out (default RUN/points.<fmt>); returns the path."""
    if fmt not in FORMATS:
        raise InputError(f"--format must be one of {list(FORMATS)}, got {fmt!r}")
    if out:
        check_out_file(out)
    markers, time_s, fps = run_markers(run_dir)
    out = Path(out) if out else Path(run_dir) / f"points.{fmt}"
    if fmt == "csv":
        write_csv(out, markers, time_s)
    elif fmt == "c3d":
        write_c3d(out, markers, fps)
    else:
        write_trc(out, markers, fps)
    return out
