"""voxbench track: run the tracker again on a finished run's or sweep's capture, with its [tracker] changed."""

from __future__ import annotations

from pathlib import Path


def add_arguments(p) -> None:
    p.add_argument("run_dir", metavar="RUN",
                   help="a finished run folder, or a sweep folder (each of its finished runs is re-tracked)")
    p.add_argument("--out", required=True, metavar="DIR", help="the new run or sweep folder")
    p.add_argument("--set", action="append", default=[], metavar="tracker.KEY=VALUE",
                   help="change a tracker key, e.g. --set tracker.profile=paper (repeatable; only tracker.* keys)")
    p.add_argument("--figures", choices=("all", "summary", "none"),
                   help="the report's figures: all, summary or none (default: all for a run, summary for a sweep)")
    p.add_argument("--workers", type=int, metavar="N", help="a sweep's parallel runs (default: the number of CPUs)")
    p.add_argument("--resume", action="store_true", help="a sweep: continue an output folder, re-tracking only what is missing")


def run(args) -> int:
    # bench's modules load when the command runs, not for --help (bench.cli)
    from bench.commands.run import _headline
    from bench.run_folder import SWEEP_MANIFEST

    if (Path(args.run_dir) / SWEEP_MANIFEST).is_file():
        return _track_sweep(args)
    from bench.runner import retrack_run

    metrics = retrack_run(args.run_dir, args.out, args.set, figures=args.figures or "all")
    print(_headline(metrics))
    print(f"report: {args.out}/report.html")
    return 0


def _track_sweep(args) -> int:
    from bench.fileio import check_out_dir
    from bench.commands.sweep import report_sweep
    from bench.progress import cli_progress
    from bench.sweep import retrack_sweep

    check_out_dir(args.out)
    progress = cli_progress()
    try:
        df = retrack_sweep(args.run_dir, args.out, args.set, workers=args.workers, resume=args.resume,
                           progress=progress, figures=args.figures or "summary")
    finally:
        if progress:
            progress.close()
    return report_sweep(df, Path(args.out), "runs re-tracked")
