"""A sweep's report: each metric against each swept factor, and a table of every run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench.errors import InputError
from bench.fileio import atomic_path, atomic_write_text, read_parquet
from bench.judge.stats import bootstrap_ci
from bench.plotting import pyplot
from bench.run_folder import RESULTS_COLUMNS, RESULTS_TABLE, SWEEP_MANIFEST, format_value, read_manifest, stage_seconds

from ._html import esc, figure, html_table, md_escape, md_table, page

__all__ = ["write_sweep_report", "SWEEP_METRICS", "LINE_FACTOR_PREFERENCE"]

#: (column, label) of the metrics plotted against each factor
SWEEP_METRICS = (
    ("mpjpe_mm", "MPJPE (mm)"),
    ("acquisition_mpjpe_mm", "MPJPE in acquisition (mm)"),
    ("joint_angle_mae_deg_observable", "angle MAE, observable (deg)"),
    ("joint_angle_mae_deg", "angle MAE, all (deg)"),
    ("joint_rotation_error_deg_mean", "joint rotation error (deg)"),
    ("torso_position_error_mm", "torso position error (mm)"),
    ("size_error_pct_max", "max length error (%)"),
    ("dimension_error_pct_max", "max dimension error (%)"),
    ("size_stable_frame", "lengths stable (frame)"),
    ("size_accurate_frame", "lengths within 5% (frame)"),
    ("head_found_rate_acquisition", "head found, acquisition finder"),
    ("label_accuracy", "label accuracy"),
    ("silhouette_iou", "silhouette IoU vs exact"),
    ("lost_frames", "lost frames"),
    ("timing_ms.ekf", "EKF time (ms/frame)"),
    ("timing_ms.step", "tracker step time (ms/frame)"),
)
#: the factor drawn as one line each when it is swept and not on the x axis
LINE_FACTOR_PREFERENCE = ("motion.kind", "motion")
_TABLE_METRICS = ("mpjpe_mm", "joint_angle_mae_deg_observable", "joint_angle_mae_deg", "torso_position_error_mm",
                  "size_error_pct_max", "dimension_error_pct_max", "head_found_rate_acquisition", "label_accuracy",
                  "lost_frames")


def _is_numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _key(v):
    return json.dumps(v, sort_keys=True) if isinstance(v, (list, dict)) else v


def _label(v) -> str:
    return format_value(v)


#: the longest tick label a sweep figure draws (characters); a longer value (an inline table of
#: camera positions) is cut with an ellipsis, and the report's tables give it in full
TICK_LABEL_CHARS = 32


def tick_label(v) -> str:
    """Returns value v as a sweep figure's tick label: ``_label``'s text, cut to at most
    ``TICK_LABEL_CHARS`` characters with a trailing ellipsis (a full camera list as one tick
    label pushed every panel of the figure apart)."""
    text = _label(v)
    return text if len(text) <= TICK_LABEL_CHARS else text[:TICK_LABEL_CHARS - 1] + "…"


def _factor_figure(df, factor, values, line_factor, line_values, metrics, path: Path) -> str:
    """Draws every metric against factor, one line per value of line_factor (others averaged)."""
    plt = pyplot()
    numeric = _is_numeric(values)
    xs = np.array(values, float) if numeric else np.arange(len(values))
    ncol = 3
    nrow = -(-len(metrics) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5 * ncol, 3.4 * nrow), squeeze=False)
    ok = df[df["status"] == "ok"]
    groups = [(None, ok)] if line_factor is None else [
        (lv, ok[ok[line_factor].map(_key) == _key(lv)]) for lv in line_values]
    for ax, (col, label) in zip(axes.ravel(), metrics):
        drawn = False
        for lv, g in groups:
            ys, lo, hi = [], [], []
            for v in values:
                sel = g[g[factor].map(_key) == _key(v)][col] if col in g else []
                sel = np.asarray(sel, float)
                sel = sel[np.isfinite(sel)]
                ys.append(sel.mean() if sel.size else np.nan)
                ci = bootstrap_ci(sel)
                # a percentile interval of few draws need not hold their mean (float round-off or skew)
                lo.append(max(ys[-1] - ci[0], 0.0) if ci else 0.0)
                hi.append(max(ci[1] - ys[-1], 0.0) if ci else 0.0)
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3,
                        label=None if lv is None else f"{line_factor}={_label(lv)}")
            drawn |= bool(np.isfinite(ys).any())
        if not drawn:     # e.g. a size that never converged: say so rather than draw empty axes
            ax.text(0.5, 0.5, "no value in any run", ha="center", va="center", transform=ax.transAxes,
                    fontsize=9, color="0.4")
            ax.set_yticks([])
            pad = 0.05 * (xs.max() - xs.min()) if len(xs) > 1 else 0.5
            ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel(factor, fontsize=8)
        if not numeric:
            ax.set_xticks(xs, [tick_label(v) for v in values], fontsize=8, rotation=20)
        ax.tick_params(labelsize=8)
    for ax in axes.ravel()[len(metrics):]:
        ax.set_axis_off()
    if line_factor is not None:
        axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, bbox_inches="tight")
    plt.close(fig)
    others = "" if line_factor is None else f", one line per {line_factor}"
    cut = "" if numeric or all(tick_label(v) == _label(v) for v in values) else \
        " Values longer than the axis holds end in an ellipsis; the tables below give them in full."
    return (f"Each metric against {factor}{others}: the mean over the ok runs (seeds, and the values of any other "
            f"swept factor) with its 95% bootstrap interval; where more factors are swept, their runs are averaged."
            + cut)


POINT_TABLE_NOTE = ("Each cell: the mean over the point's ok seeds ± their standard deviation, and the 95% "
                    "bootstrap interval of the mean in brackets (n: the seeds with a value; with few seeds the "
                    "interval is narrower than it should be, see bench.judge.stats).")


def _cell(mean, std, n, lo, hi) -> str:
    if mean is None or not np.isfinite(mean):
        return "-"
    s = f"{mean:.3g}"
    if std is not None and np.isfinite(std):
        s += f" ± {std:.2g}"
    if lo is not None and np.isfinite(lo):
        s += f" [{lo:.3g}, {hi:.3g}]"
    return s + f" (n={int(n)})"


def _point_table(df) -> tuple[list[str], list[list]]:
    """Returns (header, rows) of the per-grid-point summary (results.parquet's _mean/_std/... columns)."""
    if not len(df) or "point" not in df:
        return ["point"], []
    cols = [c for c in _TABLE_METRICS if f"{c}_mean" in df.columns]
    rows = []
    for point, g in df.groupby("point", sort=False):
        r = g.iloc[0]
        val = lambda k: None if pd.isna(r[k]) else float(r[k])
        rows.append([point, int((g["status"] == "ok").sum()), len(g),
                     *(_cell(val(f"{c}_mean"), val(f"{c}_std"), val(f"{c}_n"), val(f"{c}_ci_lo"), val(f"{c}_ci_hi"))
                       for c in cols)])
    return ["point", "ok seeds", "seeds", *cols], rows


#: the issue-12 target: in a sweep, a run's wall time at most this many times its timed stages
THROUGHPUT_TARGET = 1.5


def throughput_line(d: Path, df) -> str:
    """Returns one sentence on where the runs' time went: the median over ok runs of wall time
    (the record's ``wall_s``) over the sum of the timed stages (``stage_seconds``)."""
    walls, stages = [], []
    ok = df[df["status"] == "ok"] if "wall_s" in df else df.iloc[:0]
    for _, r in ok.iterrows():
        s = stage_seconds(d / r["run_dir"])
        if s and pd.notna(r["wall_s"]):
            walls.append(float(r["wall_s"]))
            stages.append(s)
    if not walls:
        return "Throughput: no finished run with its timings."
    ratio = np.median(np.array(walls) / np.array(stages))
    return (f"Throughput: a run's wall time is a median {ratio:.2f} x the sum of its timed stages (simulate, render, "
            f"carve, the tracker's step, the acquisition head finder; target at most {THROUGHPUT_TARGET:g} x): median wall {np.median(walls):.1f} s, "
            f"median stages {np.median(stages):.1f} s, {sum(walls):.0f} s of runs in all ({len(walls)} ok runs).")


def write_sweep_report(sweep_dir) -> Path:
    """Writes report.html, report.md and the factor figures of a sweep folder; returns the HTML path."""
    d = Path(sweep_dir)
    if not (d / SWEEP_MANIFEST).is_file() or not (d / RESULTS_TABLE).is_file():
        raise InputError(f"{d} is not a sweep folder: missing {SWEEP_MANIFEST} or {RESULTS_TABLE}")
    man = read_manifest(d)
    df = read_parquet(d / RESULTS_TABLE, "results table", RESULTS_COLUMNS)
    grid = man["grid"]
    bad = next((k for k, v in grid.items() if not isinstance(v, list) or not v), None)
    if bad is not None:
        raise InputError(f"sweep manifest {d / SWEEP_MANIFEST}: grid.{bad} must be a non-empty list")
    bad = next((k for k in grid if k not in df.columns), None)
    if bad is not None and len(df):
        raise InputError(f"results table {d / RESULTS_TABLE} lacks the grid column {bad}")
    swept = [k for k, v in grid.items() if len(v) > 1]
    metrics = [(c, l) for c, l in SWEEP_METRICS if c in df.columns]
    figs = []
    if len(df) and metrics:
        for i, factor in enumerate(swept):
            others = [k for k in swept if k != factor]
            line = next((k for k in LINE_FACTOR_PREFERENCE if k in others), others[0] if others else None)
            name = f"fig_sweep_{i}.png"
            cap = _factor_figure(df, factor, grid[factor], line, grid.get(line, []), metrics, d / name)
            figs.append((name, cap))

    n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
    n_runs = len(man["points"])
    seeds = int(man.get("seeds", 1))
    title = f"voxbench sweep: {man['name']}"
    summary = (f"{n_runs // max(seeds, 1)} grid points x {seeds} seeds = {n_runs} runs, {len(df)} finished ({n_ok} ok, "
               f"{len(df) - n_ok} failed, {n_runs - len(df)} not run). Source: {man.get('source')}; base scenario: "
               f"{man.get('base')}.")
    throughput = throughput_line(d, df)
    p_header, p_rows = _point_table(df)
    grid_rows = [[k, ", ".join(_label(x) for x in v)] for k, v in grid.items()]
    cols = [c for c in _TABLE_METRICS if c in df.columns]
    header = ["run", "status", *cols, "error"]
    rows, classes, md_rows = [], [], []
    for _, r in df.iterrows():
        rep = d / r["run_dir"] / "report.html"
        link = (f'<a href="{esc(Path(r["run_dir"]).as_posix())}/report.html">{esc(r["label"])}</a>'
                if rep.is_file() else esc(r["label"]))
        vals = [None if pd.isna(r[c]) else float(r[c]) for c in cols]
        rows.append([link, r["status"], *vals, r["error"]])
        classes.append("failed" if r["status"] != "ok" else "")
        md_rows.append([r["label"], r["status"], *vals, r["error"]])

    body = [f"<h1>{esc(title)}</h1>", f"<p>{esc(summary)}</p>", f"<p>{esc(throughput)}</p>", "<h2>Grid</h2>",
            html_table(["key", "values"], grid_rows), "<h2>Metrics against each factor</h2>"]
    body += [figure(n, c) for n, c in figs] or ["<p>No swept factor with more than one value, or no finished run.</p>"]
    body += ["<h2>Per grid point over its seeds</h2>", f"<p>{esc(POINT_TABLE_NOTE)}</p>",
             html_table(p_header, p_rows)]
    body += ["<h2>All runs</h2>", html_table(header, rows, classes, raw_cols=(0,))]
    atomic_write_text(d / "report.html", page(title, "\n".join(body)))

    md = [f"# {md_escape(title)}", "", md_escape(summary), "", md_escape(throughput), "", "## Grid", "", md_table(["key", "values"], grid_rows), "",
          "## Metrics against each factor", ""]
    md += [f"![{c}]({n})\n\n*{c}*\n" for n, c in figs]
    md += ["## Per grid point over its seeds", "", POINT_TABLE_NOTE, "", md_table(p_header, p_rows), ""]
    md += ["## All runs", "", md_table(header, md_rows), ""]
    atomic_write_text(d / "report.md", "\n".join(md))
    return d / "report.html"
