"""voxbench sweep: run the grid of a sweep file (process pool or Dask), resumably, and report it."""

from __future__ import annotations

import re
from pathlib import Path

from bench.errors import InputError


def add_arguments(p) -> None:
    p.add_argument("sweep", metavar="SWEEP", help="sweep TOML file (see scenarios/sweeps/)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: reports/sweeps/<name>)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local: a process pool on this machine; dask: dask.distributed (default: local)")
    p.add_argument("--workers", type=int, metavar="N", help="parallel runs (default: the number of CPUs)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786); default: a LocalCluster of --workers")
    p.add_argument("--resume", action="store_true", help="continue a sweep folder, running only what is missing")
    p.add_argument("--retry-failed", action="store_true", help="with --resume, also rerun the failed runs")
    p.add_argument("--figures", choices=("all", "summary", "none"), default="summary",
                   help="each run's report figures: summary (default: the point errors), all or none; "
                        "voxbench report DIR/runs/RUN draws them all later")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.fileio import check_out_dir
    from bench.progress import cli_progress
    from bench.sweep_file import load_sweep
    from bench.sweep import default_sweep_dir, run_sweep

    if args.scheduler and args.executor != "dask":
        raise InputError("--scheduler needs --executor dask")
    if args.scheduler and not re.fullmatch(r"([a-z]+://)?[^\s/:]+:\d+/?", args.scheduler):
        raise InputError(f"--scheduler must be a Dask scheduler address with its port, such as tcp://host:8786, got "
                         f"{args.scheduler!r}")
    if args.out:
        check_out_dir(args.out)
    sweep = load_sweep(args.sweep)
    out = Path(args.out) if args.out else default_sweep_dir(sweep)
    progress = cli_progress()
    try:
        df = run_sweep(sweep, out, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                       resume=args.resume, retry_failed=args.retry_failed, progress=progress,
                       figures=args.figures)
    finally:
        if progress:
            progress.close()
    return report_sweep(df, out)


def report_sweep(df, out: Path, what: str = "runs") -> int:
    """Writes the sweep folder's report, prints its summary lines (counts, each failure, the
    report) and returns the exit status: 1 when a run failed."""
    from bench.judge.report import write_sweep_report

    html = write_sweep_report(out)
    n_ok = int((df["status"] == "ok").sum())
    print(f"{len(df)} {what} ({n_ok} ok, {len(df) - n_ok} failed): {out / 'results.parquet'}")
    for _, row in df[df["status"] != "ok"].iterrows():
        print(f"  failed {row['label']}: {row['error']}")
    print(f"report: {html}")
    return 1 if n_ok < len(df) else 0
