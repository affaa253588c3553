"""voxbench track: run the tracker again on a finished run's capture, with its [tracker] changed."""

from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("run_dir", metavar="RUN", help="a finished run folder (its voxels are re-tracked)")
    p.add_argument("--out", required=True, metavar="DIR", help="the new run folder")
    p.add_argument("--set", action="append", default=[], metavar="tracker.KEY=VALUE",
                   help="change a tracker key, e.g. --set tracker.profile=paper (repeatable; only tracker.* keys)")
    p.add_argument("--figures", choices=("all", "summary", "none"), default="all",
                   help="the report's figures: all (default), summary or none")


def run(args) -> int:
    # bench's modules load when the command runs, not for --help (bench.cli)
    from bench.commands.run import _headline
    from bench.runner import retrack_run

    metrics = retrack_run(args.run_dir, args.out, args.set, figures=args.figures)
    print(_headline(metrics))
    print(f"report: {args.out}/report.html")
    return 0
