"""voxbench perf: run the speed benchmarks and print medians, targets and ratios."""

from __future__ import annotations

import importlib
import json

from bench.errors import InputError
from bench.perf import MODULES


def add_arguments(p) -> None:
    p.add_argument("--only", action="append", default=[], metavar="AREA",
                   help="run only this area (kinematics, motions, render, studio, hull, tracker, fit, scoring, throughput, calibration); repeatable")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")


def run(args) -> int:
    areas = args.only or list(MODULES)
    unknown = [a for a in areas if a not in MODULES]
    if unknown:
        raise InputError(f"--only must be one of {list(MODULES)}, got {unknown[0]!r}")
    rows, missing = [], []
    for area in areas:
        try:
            mod = importlib.import_module(f"bench.perf.{area}")
        except ModuleNotFoundError as e:
            if e.name == f"bench.perf.{area}":
                missing.append(area)
                continue
            raise
        rows += [{"area": area, **r} for r in mod.run(args.quick)]
    print(f"{'benchmark':60s} {'median':>11s} {'target':>11s} {'ok':>4s}  baseline")
    failed = 0
    for r in rows:
        tgt = r.get("target_ms")
        ok = "" if tgt is None else ("yes" if r["median_ms"] <= tgt else "NO")
        failed += ok == "NO"
        base = ""
        if r.get("baseline_ms") is not None:
            base = f"{r['baseline']}: {_fmt(r['baseline_ms'])} ({r['ratio']:.3g}x)"
        elif r.get("note"):
            base = r["note"]
        print(f"{r['name'][:60]:60s} {_fmt(r['median_ms']):>11s} {_fmt(tgt):>11s} {ok:>4s}  {base}")
    if missing:
        print(f"(no benchmarks yet for: {', '.join(missing)})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


def _fmt(ms) -> str:
    if ms is None:
        return "-"
    return f"{ms * 1e3:.1f} µs" if ms < 1 else f"{ms:.2f} ms"
