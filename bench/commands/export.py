"""voxbench export: write a run's estimated and true points as C3D, TRC (OpenSim) or CSV."""

from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("run_dir", metavar="RUN", help="a run folder (from voxbench run)")
    p.add_argument("--format", required=True, choices=("c3d", "trc", "csv"), help="output format")
    p.add_argument("--out", metavar="FILE", help="output file (default: RUN/points.<format>)")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.judge.export import export_run

    path = export_run(args.run_dir, args.format, args.out)
    print(f"wrote {path}")
    return 0
