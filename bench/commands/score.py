"""voxbench score: score any tracker's estimates file against a capture's truth."""

from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("dir", metavar="DIR", help="a capture folder (voxbench capture) or a finished run folder")
    p.add_argument("--estimates", required=True, metavar="FILE",
                   help="estimates.parquet or .csv: frame and any of <point>_x/_y/_z (m), the state columns, "
                        "len_<part>, lam0/1/2_<part>, mode (README, 'Bring your own tracker')")
    p.add_argument("--labels", metavar="FOLDER",
                   help="the tracker's label per occupied voxel: FOLDER/<frame:05d>.npz with key labels")
    p.add_argument("--out", metavar="OUT", help="the run folder written (default DIR/scores/<FILE's stem>)")
    p.add_argument("--figures", choices=("all", "summary", "none"), default="summary",
                   help="the report's figures (default summary; all also copies the capture's images and voxels)")


def run(args) -> int:
    # bench's modules load when the command runs (scipy, pandas: seconds), not for --help
    from bench.capture_folder import score_estimates
    from bench.commands.run import _headline

    metrics, out, seconds = score_estimates(args.dir, args.estimates, args.out, labels=args.labels,
                                            figures=args.figures)
    print(_headline(metrics))
    for k, why in sorted((metrics.get("not_reported") or {}).items()):
        print(f"  {k}: null ({why})")
    print(f"scored in {seconds:.2f} s; report: {out}/report.html")
    return 0
