"""voxbench gate: compare a run's or a sweep's metrics with the committed baseline."""

from __future__ import annotations

import json
from pathlib import Path

from bench.errors import InputError


def add_arguments(p) -> None:
    p.add_argument("results", metavar="RESULTS", help="a run folder or a sweep folder")
    p.add_argument("--baseline", default="reports/baseline.json", metavar="FILE",
                   help="baseline JSON (default: reports/baseline.json)")
    p.add_argument("--update", action="store_true",
                   help="write the baseline from RESULTS (keeping the tolerances of an existing baseline)")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.fileio import atomic_write_text
    from bench.judge.gate import compare, format_table, load_baseline, load_results, make_baseline

    results = load_results(args.results)
    if not results:
        raise InputError(f"{args.results} holds no finished runs")
    if args.update:
        tols = None
        if Path(args.baseline).is_file():
            tols, _ = load_baseline(args.baseline)
        base = make_baseline(results, str(args.results), tols)
        atomic_write_text(args.baseline, json.dumps(base, indent=1) + "\n")
        print(f"wrote {args.baseline}: {len(base['runs'])} runs x {len(base['tolerances'])} metrics")
        return 0
    tols, runs = load_baseline(args.baseline)
    verdict = compare(results, tols, runs)
    print(format_table(verdict))
    if verdict.missing:
        raise InputError(f"{len(verdict.missing)} runs of {args.baseline} are missing from {args.results}: "
                         f"{', '.join(verdict.missing)}")
    print("gate: pass" if verdict.passed else "gate: REGRESSION")
    return verdict.exit_code
