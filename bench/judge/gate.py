"""The regression gate: every gated metric of every grid point against a committed baseline.

A baseline (``reports/baseline.json``) holds, per gated metric, the direction that is better
and an absolute and a relative tolerance, and per grid point (keyed by its tracker and its
label, ``result_key``: the grid point without its tracker keys for a sweep, the scenario name
for a single run, prefixed ``<tracker> | `` unless the tracker is the project's default, so a
baseline of the default tracker keeps its keys) each gated metric's mean, standard
deviation and count over the point's seeds. The gate compares means over seeds: a value fails
when its mean is worse than the baseline's by more than

    max(abs, rel * |baseline mean|, SPREAD_Z * s_baseline * sqrt(1/n_baseline + 1/n_result)),

the last term the spread recorded in the baseline (a two-sample difference of means at about
95 % when the seeds' spread is what the baseline saw; zero with one seed). A missing value
(None: e.g. a size never within 5 %) fails unless the baseline is missing too; a point any of
whose seeds failed fails. Points of the baseline that are absent from the results are bad
input, not a pass, and so is a baseline without tolerances or with a non-numeric value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from bench.errors import InputError
from bench.fileio import read_json
from bench.judge.metrics import scalar_metrics
from bench.judge.stats import finite_or_none, summarise
from bench.plugins import DEFAULT_IMPL, tracker_label
from bench.run_folder import (FINISHED, SWEEP_MANIFEST, format_value, read_manifest, read_metrics, read_records,
                              require_finished)
from bench.scenario import load_scenario, scenario_hash

__all__ = ["DEFAULT_TOLERANCES", "Tolerance", "GateRow", "GateResult", "load_results",
           "make_baseline", "load_baseline", "compare", "format_table", "BASELINE_FORMAT", "SPREAD_Z",
           "result_key", "is_tracker_key", "point_tracker_and_group"]

BASELINE_FORMAT = "voxbench-baseline/2"
#: multiples of the standard error of a difference of means the gate allows (about 95 %)
SPREAD_Z = 2.0


@dataclass(frozen=True)
class Tolerance:
    """better: "lower" or "higher"; abs and rel: the allowed worsening."""

    better: str
    abs: float
    rel: float

    def limit(self, base: float, spread: float = 0.0) -> float:
        """Returns the worst mean that still passes against baseline mean base; spread is the
        allowance for the seeds' spread (see the module docstring)."""
        allowed = max(self.abs, self.rel * abs(base), spread)
        return base + allowed if self.better == "lower" else base - allowed


#: The gated metrics. Runs are deterministic, so the abs/rel tolerances only absorb numerical
#: differences across machines and library versions; a real regression is larger. The seeds'
#: spread widens them where the baseline saw a large one.
DEFAULT_TOLERANCES: dict[str, Tolerance] = {
    "mpjpe_mm": Tolerance("lower", 5.0, 0.15),
    "acquisition_mpjpe_mm": Tolerance("lower", 10.0, 0.25),
    "joint_angle_mae_deg_observable": Tolerance("lower", 2.0, 0.15),
    "joint_angle_mae_deg": Tolerance("lower", 2.0, 0.15),
    "joint_rotation_error_deg_mean": Tolerance("lower", 2.0, 0.15),
    "torso_position_error_mm": Tolerance("lower", 5.0, 0.15),
    "torso_orientation_error_deg": Tolerance("lower", 2.0, 0.15),
    "size_error_pct_max": Tolerance("lower", 2.0, 0.15),
    "dimension_error_pct_max": Tolerance("lower", 3.0, 0.15),
    "size_stable_frame": Tolerance("lower", 3.0, 0.0),
    "size_accurate_frame": Tolerance("lower", 3.0, 0.0),
    "head_found_rate_acquisition": Tolerance("higher", 0.03, 0.0),
    "head_found_rate": Tolerance("higher", 0.03, 0.0),
    "label_accuracy": Tolerance("higher", 0.03, 0.0),
    "lost_frames": Tolerance("lower", 1.0, 0.0),
    "reacquisitions": Tolerance("lower", 1.0, 0.0),
    "unestimated_frames": Tolerance("lower", 0.0, 0.0),
}


@dataclass(frozen=True)
class GateRow:
    run: str
    metric: str
    baseline: float | None
    value: float | None
    limit: float | None
    passed: bool
    note: str = ""


@dataclass(frozen=True)
class GateResult:
    rows: tuple[GateRow, ...]
    missing: tuple[str, ...]        # baseline runs absent from the results
    extra: tuple[str, ...]          # result runs the baseline does not know

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rows)

    @property
    def exit_code(self) -> int:
        """Returns 2 when runs are missing, 1 on any failure, 0 when all pass."""
        if self.missing:
            return 2
        return 0 if self.passed else 1


# ----------------------------------------------------------------------------- results

def _point_summary(recs: list[dict]) -> dict:
    """Returns {"status", "error", "hashes", "seeds", "metrics": {metric: summarise(...)}} of
    one grid point's records (its seeds); failed when any seed failed."""
    failed = [r for r in recs if r["status"] != "ok"]
    flats = [scalar_metrics(r.get("metrics") or {}) for r in recs if r["status"] == "ok"]
    keys = sorted({k for f in flats for k in f})
    why = {k: v for r in recs if r["status"] == "ok" for k, v in ((r.get("metrics") or {}).get("not_reported")
                                                                 or {}).items()}
    return {"status": "failed" if failed else "ok", "not_reported": why,
            "run_dirs": [r["run_dir"] for r in sorted(recs, key=lambda r: r.get("seed") or 0)
                         if r["status"] == "ok" and r.get("run_dir")],
            "error": "; ".join(f"seed {r.get('seed')}: {r.get('error')}" for r in failed) or None,
            "hashes": sorted(r["hash"] for r in recs if r.get("hash")), "seeds": len(recs),
            "metrics": {k: summarise(f.get(k) for f in flats) for k in keys}}


def is_tracker_key(key: str) -> bool:
    """Returns whether a grid key chooses the tracker (``tracker`` or ``tracker.*``)."""
    return key == "tracker" or key.startswith("tracker.")


def result_key(tracker: str, group: str) -> str:
    """Returns the gate's key of a grid point: its scenario group (the grid point without its
    tracker keys), prefixed ``<tracker> | `` unless the tracker is the project's default
    (``bench.plugins.DEFAULT_IMPL`` with every [tracker] key at its default), so that a
    baseline made before trackers were named keeps its keys."""
    return group if tracker in ("", DEFAULT_IMPL) else f"{tracker} | {group}"


def point_tracker_and_group(pt: Mapping, sweep_dir: Path) -> tuple[str, str]:
    """Returns (the tracker's label, the scenario group's label) of a sweep manifest point: the
    tracker recorded at planning (an older sweep: read from the run's scenario.toml), and the
    grid point without its tracker keys (``base`` when nothing else varies)."""
    tracker = pt.get("tracker") or ""
    if not tracker:
        sp = sweep_dir / str(pt.get("run_dir", "")) / "scenario.toml"
        tracker = tracker_label(load_scenario(sp).tracker) if pt.get("run_dir") and sp.is_file() else DEFAULT_IMPL
    grid = pt.get("grid")
    if not isinstance(grid, Mapping):
        return tracker, str(pt.get("point") or pt.get("label") or pt["hash"])
    label = ",".join(f"{k}={format_value(v)}" for k, v in grid.items() if not is_tracker_key(k))
    return tracker, label or "base"


def load_results(path) -> dict[str, dict]:
    """Returns {key: _point_summary with its "tracker" and "group"} of a sweep folder (its
    records grouped by grid point over seeds; ``result_key``: the grid point without its
    tracker keys, prefixed by the tracker unless it is the default) or a run folder (its
    metrics.json, one seed, keyed by the scenario's name the same way); InputError when it is
    neither."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"expected a run or sweep folder, got {'a file' if path.exists() else 'nothing'}: {path}")
    if (path / SWEEP_MANIFEST).is_file():
        manifest = read_manifest(path)
        records = read_records(path)
        groups: dict[str, list] = {}
        names: dict[str, tuple[str, str]] = {}
        for pt in manifest["points"]:
            rec = records.get(pt["hash"])
            if rec is not None:
                tracker, group = point_tracker_and_group(pt, path)
                key = result_key(tracker, group)
                groups.setdefault(key, []).append(rec)
                names[key] = (tracker, group)
        return {k: {**_point_summary(v), "tracker": names[k][0], "group": names[k][1], "sweep_dir": str(path)}
                for k, v in groups.items()}
    mpath = path / "metrics.json"
    if mpath.is_file() or (path / FINISHED).is_file():
        require_finished(path)
        metrics = read_metrics(mpath)
        spath = path / "scenario.toml"
        scen = load_scenario(spath) if spath.is_file() else None
        name = scen.name if scen else path.name
        rec = {"status": "ok", "error": None, "hash": scenario_hash(scen) if scen else None, "metrics": metrics,
               "run_dir": "."}
        tracker = tracker_label(scen.tracker) if scen else DEFAULT_IMPL
        return {result_key(tracker, name): {**_point_summary([rec]), "tracker": tracker, "group": name,
                                            "sweep_dir": str(path)}}
    raise InputError(f"{path} is neither a run folder (no metrics.json) nor a sweep folder (no {SWEEP_MANIFEST})")


# ----------------------------------------------------------------------------- baseline

def _tol_to_dict(t: Tolerance) -> dict:
    return {"better": t.better, "abs": t.abs, "rel": t.rel}


def load_baseline(path) -> tuple[dict[str, Tolerance], dict[str, dict]]:
    """Returns (tolerances by metric, points by label) of a baseline file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"baseline not found: {path} (make one with --update)")
    d = read_json(path, "baseline", expect=None)       # a non-object is named below, with the format
    if not isinstance(d, dict) or d.get("format") != BASELINE_FORMAT:
        got = d.get("format") if isinstance(d, dict) else type(d).__name__
        raise InputError(f"baseline format must be {BASELINE_FORMAT!r}, got {got!r} ({path}; regenerate it with "
                         f"voxbench gate RESULTS --update)")
    tols = {}
    raw = d.get("tolerances")
    if not isinstance(raw, dict) or not raw:
        raise InputError(f"baseline has no tolerances: nothing would be checked ({path})")
    for m, t in raw.items():
        try:
            tol = Tolerance(str(t["better"]), float(t["abs"]), float(t["rel"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"tolerances.{m} must be {{better, abs, rel}}, got {t!r} ({path})") from None
        if tol.better not in ("lower", "higher") or not (0 <= tol.abs < math.inf and 0 <= tol.rel < math.inf):
            raise InputError(f"tolerances.{m}: better must be lower or higher and abs, rel finite and >= 0, "
                             f"got {t!r} ({path})")
        tols[m] = tol
    runs = d.get("runs")
    if not isinstance(runs, dict) or not runs:
        raise InputError(f"baseline has no runs ({path})")
    for run, base in runs.items():
        ms = base.get("metrics") if isinstance(base, dict) else None
        if not isinstance(ms, dict):
            raise InputError(f"runs.{run}.metrics must be a table of metrics, got {ms!r} ({path})")
        for m, s in ms.items():
            for k in ("mean", "std", "n"):
                v = s.get(k) if isinstance(s, dict) else s
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                    raise InputError(f"runs.{run}.metrics.{m}.{k} must be a finite number or null, got {v!r} ({path})")
    return tols, runs


def make_baseline(results: Mapping[str, dict], source: str,
                  tolerances: Mapping[str, Tolerance] | None = None) -> dict:
    """Returns the baseline dict of results (every point must be ok)."""
    failed = [k for k, r in results.items() if r["status"] != "ok"]
    if failed:
        raise InputError(f"cannot make a baseline from failed runs: {', '.join(failed)}")
    if not results:
        raise InputError(f"cannot make a baseline from no runs ({source})")
    tols = dict(tolerances or DEFAULT_TOLERANCES)
    empty = {"mean": None, "std": None, "n": 0}
    return {
        "format": BASELINE_FORMAT,
        "made_from": source,
        "tolerances": {m: _tol_to_dict(t) for m, t in tols.items()},
        "runs": {k: {"scenario_hashes": r.get("hashes", []), "seeds": r.get("seeds", 1),
                     "metrics": {m: {kk: r["metrics"].get(m, empty).get(kk) for kk in ("mean", "std", "n")}
                                 for m in tols}} for k, r in sorted(results.items())},
    }


# ----------------------------------------------------------------------------- compare

def spread_allowance(base: Mapping, n_result: int) -> float:
    """Returns SPREAD_Z · s_b · sqrt(1/n_b + 1/n_result) of a baseline summary (0 without a spread)."""
    s, n = finite_or_none(base.get("std")), base.get("n") or 0
    if s is None or n < 2 or n_result < 1:
        return 0.0
    return SPREAD_Z * s * math.sqrt(1.0 / n + 1.0 / n_result)


def compare(results: Mapping[str, dict], tolerances: Mapping[str, Tolerance],
            baseline_runs: Mapping[str, dict]) -> GateResult:
    """Returns the gate's verdict on results (``load_results``) against the baseline points."""
    rows = []
    for run, base in baseline_runs.items():
        res = results.get(run)
        if res is None:
            continue
        if res["status"] != "ok":
            rows.append(GateRow(run, "status", None, None, None, False, f"run failed: {res.get('error')}"))
            continue
        note = ""
        if base.get("scenario_hashes") and res.get("hashes") and sorted(base["scenario_hashes"]) != res["hashes"]:
            note = "scenario changed since the baseline"
        for metric, tol in tolerances.items():
            bs = base.get("metrics", {}).get(metric) or {}
            vs = res["metrics"].get(metric) or {}
            b, v = finite_or_none(bs.get("mean")), finite_or_none(vs.get("mean"))
            if b is None:
                rows.append(GateRow(run, metric, None, v, None, True, note or "no baseline value"))
            elif v is None:
                rows.append(GateRow(run, metric, b, None, tol.limit(b), False, "no value"))
            else:
                lim = tol.limit(b, spread_allowance(bs, int(vs.get("n") or 1)))
                ok = v <= lim if tol.better == "lower" else v >= lim
                rows.append(GateRow(run, metric, b, v, lim, ok, note))
    missing = tuple(sorted(set(baseline_runs) - set(results)))
    extra = tuple(sorted(set(results) - set(baseline_runs)))
    return GateResult(tuple(rows), missing, extra)


def _f(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def format_table(result: GateResult) -> str:
    """Returns the gate's rows as a plain-text table, failures marked FAIL."""
    head = ("run", "metric", "baseline", "value", "limit", "result")
    body = [(r.run, r.metric, _f(r.baseline), _f(r.value), _f(r.limit),
             ("pass" if r.passed else "FAIL") + (f" ({r.note})" if r.note else "")) for r in result.rows]
    widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h) for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in body]
    n_fail = sum(not r.passed for r in result.rows)
    lines.append(f"{len(result.rows)} checks, {n_fail} failed"
                 + (f"; {len(result.missing)} baseline runs missing: {', '.join(result.missing)}" if result.missing else "")
                 + (f"; {len(result.extra)} runs not in the baseline (not gated)" if result.extra else ""))
    return "\n".join(lines)
