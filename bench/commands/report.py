"""voxbench report: regenerate a run's or a sweep's report from the files in its folder."""

from __future__ import annotations

from pathlib import Path

from bench.errors import InputError


def add_arguments(p) -> None:
    p.add_argument("folder", metavar="DIR", help="a run folder or a sweep folder")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.judge.report import is_run_dir, is_sweep_dir, write_run_report, write_sweep_report

    d = Path(args.folder)
    if not d.is_dir():
        raise InputError(f"expected a run or sweep folder, got {'a file' if d.exists() else 'nothing'}: {d}")
    if is_sweep_dir(d):
        path = write_sweep_report(d)
    elif is_run_dir(d):
        path = write_run_report(d)
    else:
        raise InputError(f"{d} is neither a run folder (scenario.toml, truth.parquet) nor a sweep folder (sweep.json)")
    print(f"report: {path}")
    return 0
