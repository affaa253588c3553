"""The estimates table: its columns, what they say was reported, and the checks of a file
from any tracker (``voxbench score DIR --estimates FILE``).

One row per frame of the capture, in any order; the columns (every group optional but
``frame``; a group is reported exactly when its columns are there):

=============  ==========================================================================
group          columns
=============  ==========================================================================
(required)     ``frame`` (0 .. N-1, each once)
``points``     ``<point>_x``, ``<point>_y``, ``<point>_z`` (world metres) for any of the 23
               ``tracker.body.POINT_NAMES`` (each point with all three)
``state``      the 23 ``tracker.body.STATE_NAMES``: ``tx, ty, tz`` (m), ``qw, qx, qy, qz``,
               the 16 angles (radians), all or none
``lengths``    ``len_<part>`` (m) for the 10 ``PART_NAMES``, all or none
``dimensions`` ``lam0_<part>``, ``lam1_<part>``, ``lam2_<part>`` half-dimensions (m), all or none
``mode``       ``mode``: acquiring, refining, tracking or lost
``head``       ``head_meas_x/_y/_z``: the head centre the tracker measured (m, NaN: none found)
(kept)         ``time_s``, ``head_found``, ``n_voxels``, ``ms_<stage>`` (per-frame times, ms)
=============  ==========================================================================

``labels`` is the seventh group: the per-voxel labels are files, not columns
(``tracker_labels/<frame:05d>.npz`` with key ``labels``; ``voxbench score --labels DIR``).

A row whose values of a group are all NaN has no estimate of that group for the frame (it is
scored with the last estimate, ``bench.judge.metrics``); a group partly NaN in a row is a
damaged file. A row NaN in every reported column must say ``mode = "lost"`` or
``"acquiring"`` (the tracker had nothing): a NaN row from a tracker that does not say so is
refused, as a CSV written with a broken line would be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bench.errors import InputError
from bench.judge.metrics import TIMING_STAGES
from tracker.body import ANGLE_NAMES, PART_NAMES, POINT_NAMES, STATE_NAMES

__all__ = ["GROUPS", "GROUP_COLUMNS", "KEPT_COLUMNS", "reported_groups", "reported_points", "read_estimates_file",
           "MAX_COORDINATE_M"]

#: what a tracker may report (``bench.plugins.Estimate``'s fields)
GROUPS = ("points", "state", "lengths", "dimensions", "mode", "head", "labels")
#: the columns of each group but labels
GROUP_COLUMNS: dict[str, tuple[str, ...]] = {
    "points": tuple(f"{p}_{a}" for p in POINT_NAMES for a in "xyz"),
    "state": tuple(STATE_NAMES),
    "lengths": tuple(f"len_{p}" for p in PART_NAMES),
    "dimensions": tuple(f"lam{k}_{p}" for p in PART_NAMES for k in range(3)),
    "mode": ("mode",),
    "head": ("head_meas_x", "head_meas_y", "head_meas_z"),
}
#: columns read and kept but not scored as estimates
KEPT_COLUMNS = ("time_s", "head_found", "n_voxels", *(f"ms_{s}" for s in TIMING_STAGES))
#: a coordinate or length beyond this (m) is not a person in a capture volume: millimetres
MAX_COORDINATE_M = 100.0
#: an angle beyond this (rad) is not a joint angle: degrees
MAX_ANGLE_RAD = 4 * np.pi

_MODES = ("acquiring", "refining", "tracking", "lost")
_COMPLETE = ("state", "lengths", "dimensions", "head")


def reported_points(columns) -> list[str]:
    """Returns the POINT_NAMES whose three columns are all in columns."""
    cols = set(columns)
    return [p for p in POINT_NAMES if all(f"{p}_{a}" in cols for a in "xyz")]


def reported_groups(columns, where: str = "estimates") -> set[str]:
    """Returns the groups (but labels) whose columns are in columns; InputError (one line) for a
    group given in part (a point without one of its axes, some state columns only)."""
    cols = set(columns)
    out = set()
    for g in _COMPLETE:
        have = [c for c in GROUP_COLUMNS[g] if c in cols]
        if have and len(have) < len(GROUP_COLUMNS[g]):
            missing = [c for c in GROUP_COLUMNS[g] if c not in cols]
            raise InputError(f"{where}: the {g} columns must be all {len(GROUP_COLUMNS[g])} or none, got {len(have)} "
                             f"(missing {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''})")
        if have:
            out.add(g)
    pts = reported_points(cols)
    partial = [c for c in GROUP_COLUMNS["points"] if c in cols and c.rsplit("_", 1)[0] not in pts]
    if partial:
        raise InputError(f"{where}: a point needs its _x, _y and _z columns, got {partial[0]} without the others")
    if pts:
        out.add("points")
    if "mode" in cols:
        out.add("mode")
    return out


def _read_table(path: Path) -> pd.DataFrame:
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise InputError(f"estimates file must be .parquet or .csv, got {path.name!r} ({path})")
    if not path.is_file():
        raise InputError(f"estimates file not found: {path}")
    try:
        return pd.read_parquet(path) if suffix == ".parquet" else pd.read_csv(path)
    except Exception as e:        # noqa: BLE001 - pyarrow and the csv parser raise many kinds
        raise InputError(f"estimates file {path} cannot be read as {suffix[1:]}: {type(e).__name__}: "
                         f"{str(e).splitlines()[0][:200] if str(e) else ''}") from None


def read_estimates_file(path, frames) -> tuple[pd.DataFrame, set[str]]:
    """Returns (the estimates of path as a table in frame order, the groups it reports) after
    checking it against the capture's frames (the truth's ``frame`` column): InputError, one
    line naming the file, for an unknown column, a missing, repeated or extra frame, a value
    that is not a number, a group partly NaN in a row, an unexplained NaN row, an unknown
    mode, or values in the wrong unit (coordinates and lengths beyond ``MAX_COORDINATE_M``:
    millimetres; angles beyond ``MAX_ANGLE_RAD``: degrees)."""
    path = Path(path)
    df = _read_table(path)
    where = f"estimates file {path}"
    known = {"frame", *KEPT_COLUMNS, *(c for cs in GROUP_COLUMNS.values() for c in cs)}
    unknown = [c for c in df.columns if c not in known]
    if unknown:
        raise InputError(f"{where}: unknown columns {', '.join(map(str, unknown[:5]))}"
                         f"{' ...' if len(unknown) > 5 else ''}; expected frame, <point>_x/_y/_z (m), the state "
                         f"(tx .. qz, angles in rad), len_<part>, lam0/1/2_<part> (m), mode, head_meas_x/_y/_z, "
                         f"time_s, n_voxels, ms_<stage> (README, 'Bring your own tracker')")
    if "frame" not in df.columns:
        raise InputError(f"{where}: no frame column (one row per frame, numbered as the capture's, 0 .. N-1)")
    groups = reported_groups(df.columns, where)
    if not groups:
        raise InputError(f"{where}: no estimate columns (points, state, lengths, dimensions or mode): "
                         f"nothing to score")
    fr = pd.to_numeric(df["frame"], errors="coerce").to_numpy(float)
    if not np.all(np.isfinite(fr)) or np.any(fr != np.round(fr)):
        raise InputError(f"{where}: frame must be whole numbers, got {df['frame'].iloc[int(np.argmax(~np.isfinite(fr) | (fr != np.round(fr))))]!r}")
    fr = fr.astype(int)
    want = np.asarray(frames, int)
    dup = pd.Series(fr)[pd.Series(fr).duplicated()].unique()
    if dup.size:
        raise InputError(f"{where}: frame {int(dup[0])} appears {int(np.sum(fr == dup[0]))} times (one row per frame)")
    missing = sorted(set(want.tolist()) - set(fr.tolist()))
    if missing:
        shown = ", ".join(map(str, missing[:5])) + (" ..." if len(missing) > 5 else "")
        raise InputError(f"{where}: missing frames {shown} ({len(missing)} of the capture's {len(want)}: "
                         f"one row per frame, NaN values and mode = \"lost\" where the tracker had nothing)")
    extra = sorted(set(fr.tolist()) - set(want.tolist()))
    if extra:
        raise InputError(f"{where}: frames {', '.join(map(str, extra[:5]))} are not in the capture "
                         f"(frames {int(want.min())} .. {int(want.max())})")
    df = df.assign(frame=fr).set_index("frame").loc[want].reset_index()

    numeric = [c for g in groups - {"mode"} for c in GROUP_COLUMNS[g] if c in df.columns]
    for c in numeric:
        if pd.api.types.is_numeric_dtype(df[c]):
            continue
        v = pd.to_numeric(df[c], errors="coerce")
        bad = v.isna() & df[c].notna()
        if bad.any():
            i = int(np.argmax(bad.to_numpy()))
            raise InputError(f"{where}: column {c} must be numbers, got {df[c].iloc[i]!r} at frame {want[i]}")
        df[c] = v.astype(float)
    if "mode" in groups:
        modes = df["mode"].astype(str)
        bad = ~modes.isin(_MODES)
        if bad.any():
            i = int(np.argmax(bad.to_numpy()))
            raise InputError(f"{where}: mode must be one of {list(_MODES)}, got {df['mode'].iloc[i]!r} at frame {want[i]}")

    nan_all = np.ones(len(df), bool)
    values = df[numeric].to_numpy(float)
    where_col = {c: j for j, c in enumerate(numeric)}
    for g in sorted(groups - {"mode"}):
        cols = [c for c in GROUP_COLUMNS[g] if c in df.columns]
        if g == "points":      # each point on its own: a point may be missing from a frame
            blocks = [[f"{p}_{a}" for a in "xyz"] for p in reported_points(cols)]
        else:
            blocks = [cols]
        for b in blocks:
            isn = np.isnan(values[:, [where_col[c] for c in b]])
            part = isn.any(axis=1) & ~isn.all(axis=1)
            if part.any():
                i = int(np.argmax(part))
                nan_c = [c for c, n in zip(b, isn[i]) if n][0]
                raise InputError(f"{where}: NaN rows: at frame {want[i]} {nan_c} is NaN but other {g} values are not "
                                 f"(a frame's {g} is all there or all NaN)")
            nan_all &= isn.all(axis=1)
    if groups - {"mode"}:
        says = df["mode"].astype(str).isin(("lost", "acquiring")).to_numpy() if "mode" in groups else np.zeros(len(df), bool)
        unexplained = nan_all & ~says
        if unexplained.all():
            raise InputError(f"{where}: NaN rows: every row is NaN: nothing to score")
        if unexplained.any():
            i = int(np.argmax(unexplained))
            raise InputError(f"{where}: NaN rows: frame {want[i]} is NaN in every column and its mode does not say "
                             f"lost or acquiring (give mode = \"lost\" for a frame the tracker had nothing for)")

    def check_scale(cols, limit, what):
        cols = [c for c in cols if c in where_col]
        if not cols:
            return
        v = np.abs(values[:, [where_col[c] for c in cols]])
        if np.nanmax(v, initial=0.0) > limit:
            j = int(np.nanargmax(np.where(np.isfinite(v), v, -1).max(axis=0)))
            raise InputError(f"{where}: {cols[j]} reaches {np.nanmax(v[:, j]):.4g}: {what}")
    check_scale([*GROUP_COLUMNS["points"], "tx", "ty", "tz", *GROUP_COLUMNS["lengths"], *GROUP_COLUMNS["dimensions"],
                 *GROUP_COLUMNS["head"]], MAX_COORDINATE_M, "millimetres? the columns are metres")
    check_scale(list(ANGLE_NAMES), MAX_ANGLE_RAD, "degrees? the angles are radians")
    for c in KEPT_COLUMNS:
        if c in df.columns and c != "head_found" and not pd.api.types.is_numeric_dtype(df[c]):
            df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    return df, groups
