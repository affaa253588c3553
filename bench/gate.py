"""The regression gate: every gated metric of every run against a committed baseline.

A baseline (``reports/baseline.json``) holds, per gated metric, the direction that is
better and an absolute and a relative tolerance, and per run (keyed by its label: the grid
point for a sweep, the scenario name for a single run) the value of each gated metric.
A value fails when it is worse than the baseline by more than
``max(abs, rel * |baseline|)``; a missing value (None: e.g. the tracker never reached
tracking) fails unless the baseline is missing too. Runs of the baseline that are absent
from the results are bad input, not a pass.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from bench.errors import InputError

__all__ = ["DEFAULT_TOLERANCES", "Tolerance", "GateRow", "GateResult", "load_results",
           "make_baseline", "load_baseline", "compare", "format_table", "BASELINE_FORMAT"]

BASELINE_FORMAT = "voxbench-baseline/1"


@dataclass(frozen=True)
class Tolerance:
    """better: "lower" or "higher"; abs and rel: the allowed worsening."""

    better: str
    abs: float
    rel: float

    def limit(self, base: float) -> float:
        """Returns the worst value that still passes against baseline value base."""
        allowed = max(self.abs, self.rel * abs(base))
        return base + allowed if self.better == "lower" else base - allowed


#: The gated metrics. Runs are deterministic, so the tolerances only absorb numerical
#: differences across machines and library versions; a real regression is larger.
DEFAULT_TOLERANCES: dict[str, Tolerance] = {
    "mpjpe_mm": Tolerance("lower", 5.0, 0.15),
    "joint_angle_mae_deg": Tolerance("lower", 2.0, 0.15),
    "joint_rotation_error_deg_mean": Tolerance("lower", 2.0, 0.15),
    "torso_position_error_mm": Tolerance("lower", 5.0, 0.15),
    "torso_orientation_error_deg": Tolerance("lower", 2.0, 0.15),
    "size_error_pct_max": Tolerance("lower", 2.0, 0.15),
    "size_converged_frame": Tolerance("lower", 3.0, 0.0),
    "head_found_rate": Tolerance("higher", 0.03, 0.0),
    "label_accuracy": Tolerance("higher", 0.03, 0.0),
    "lost_frames": Tolerance("lower", 1.0, 0.0),
    "reacquisitions": Tolerance("lower", 1.0, 0.0),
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

def load_results(path) -> dict[str, dict]:
    """Returns {run label: {"status", "error", "hash", "metrics"}} of a run folder
    (its metrics.json) or a sweep folder (its records); InputError when it is neither."""
    from bench.metrics import scalar_metrics
    from bench.sweep import SWEEP_MANIFEST, read_records
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"expected a run or sweep folder, got {'a file' if path.exists() else 'nothing'}: {path}")
    if (path / SWEEP_MANIFEST).is_file():
        with open(path / SWEEP_MANIFEST, encoding="utf-8") as f:
            manifest = json.load(f)
        records = read_records(path)
        out = {}
        for pt in manifest["points"]:
            rec = records.get(pt["hash"])
            if rec is None:
                continue
            out[pt["label"]] = {"status": rec["status"], "error": rec.get("error"), "hash": rec["hash"],
                                "metrics": scalar_metrics(rec.get("metrics") or {})}
        return out
    mpath = path / "metrics.json"
    if mpath.is_file():
        from bench.scenario import load_scenario, scenario_hash
        with open(mpath, encoding="utf-8") as f:
            metrics = json.load(f)
        spath = path / "scenario.toml"
        scen = load_scenario(spath) if spath.is_file() else None
        name = scen.name if scen else path.name
        return {name: {"status": "ok", "error": None, "hash": scenario_hash(scen) if scen else None,
                       "metrics": scalar_metrics(metrics)}}
    raise InputError(f"{path} is neither a run folder (no metrics.json) nor a sweep folder (no {SWEEP_MANIFEST})")


# ----------------------------------------------------------------------------- baseline

def _tol_to_dict(t: Tolerance) -> dict:
    return {"better": t.better, "abs": t.abs, "rel": t.rel}


def load_baseline(path) -> tuple[dict[str, Tolerance], dict[str, dict]]:
    """Returns (tolerances by metric, runs by label) of a baseline file."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except FileNotFoundError:
        raise InputError(f"baseline not found: {path} (make one with --update)") from None
    except json.JSONDecodeError as e:
        raise InputError(f"baseline is not valid JSON: {e} ({path})") from None
    if not isinstance(d, dict) or d.get("format") != BASELINE_FORMAT:
        raise InputError(f"baseline format must be {BASELINE_FORMAT!r}, got {d.get('format') if isinstance(d, dict) else d!r} ({path})")
    tols = {}
    for m, t in d.get("tolerances", {}).items():
        try:
            tol = Tolerance(str(t["better"]), float(t["abs"]), float(t["rel"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"tolerances.{m} must be {{better, abs, rel}}, got {t!r} ({path})") from None
        if tol.better not in ("lower", "higher") or tol.abs < 0 or tol.rel < 0:
            raise InputError(f"tolerances.{m}: better must be lower or higher and abs, rel >= 0, got {t!r} ({path})")
        tols[m] = tol
    runs = d.get("runs")
    if not isinstance(runs, dict) or not runs:
        raise InputError(f"baseline has no runs ({path})")
    return tols, runs


def make_baseline(results: Mapping[str, dict], source: str,
                  tolerances: Mapping[str, Tolerance] | None = None) -> dict:
    """Returns the baseline dict of results (every run must be ok)."""
    failed = [k for k, r in results.items() if r["status"] != "ok"]
    if failed:
        raise InputError(f"cannot make a baseline from failed runs: {', '.join(failed)}")
    if not results:
        raise InputError(f"cannot make a baseline from no runs ({source})")
    tols = dict(tolerances or DEFAULT_TOLERANCES)
    return {
        "format": BASELINE_FORMAT,
        "made_from": source,
        "tolerances": {m: _tol_to_dict(t) for m, t in tols.items()},
        "runs": {k: {"scenario_hash": r.get("hash"),
                     "metrics": {m: r["metrics"].get(m) for m in tols}} for k, r in sorted(results.items())},
    }


# ----------------------------------------------------------------------------- compare

def _num(v) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def compare(results: Mapping[str, dict], tolerances: Mapping[str, Tolerance],
            baseline_runs: Mapping[str, dict]) -> GateResult:
    """Returns the gate's verdict on results against the baseline runs."""
    rows = []
    for run, base in baseline_runs.items():
        res = results.get(run)
        if res is None:
            continue
        if res["status"] != "ok":
            rows.append(GateRow(run, "status", None, None, None, False, f"run failed: {res.get('error')}"))
            continue
        note = ""
        if base.get("scenario_hash") and res.get("hash") and base["scenario_hash"] != res["hash"]:
            note = "scenario changed since the baseline"
        for metric, tol in tolerances.items():
            b = _num(base.get("metrics", {}).get(metric))
            v = _num(res["metrics"].get(metric))
            if b is None:
                rows.append(GateRow(run, metric, None, v, None, True, note or "no baseline value"))
            elif v is None:
                rows.append(GateRow(run, metric, b, None, tol.limit(b), False, "no value"))
            else:
                lim = tol.limit(b)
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
