"""voxbench compare: rank the trackers of sweeps and runs on the same scenarios and metrics."""

from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep folders and run folders")
    p.add_argument("--out", default="reports/leaderboard", metavar="OUT",
                   help="where leaderboard.html and leaderboard.md go (default reports/leaderboard)")


def run(args) -> int:
    # bench's modules load when the command runs (scipy, pandas, matplotlib: seconds), not for --help
    from bench.judge.leaderboard import write_leaderboard

    path, groups = write_leaderboard(args.dirs, args.out)
    trackers = sorted({t for g in groups.values() for t in g})
    print(f"{len(trackers)} trackers ({', '.join(trackers)}) on {len(groups)} scenario groups; leaderboard: {path}")
    return 0
