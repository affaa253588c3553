"""voxbench humanoid: write a subject's MJCF humanoid and true dimensions."""

from __future__ import annotations

from bench.errors import InputError


def add_arguments(p) -> None:
    p.add_argument("--height-mm", type=float, required=True, metavar="H", help="stature in mm")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the per-segment variation")
    p.add_argument("--variation", type=float, metavar="V",
                   help="relative std of each segment (default: the scenario default)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.fileio import check_out_dir
    from bench.run_folder import write_body_files
    from bench.scenario import SubjectConfig, validate_dataclass
    from bench.world.humanoid import build_humanoid
    from bench.world.subject import make_subject

    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    check_out_dir(args.out)
    d = {"height_mm": args.height_mm}
    if args.variation is not None:
        d["variation"] = args.variation
    cfg = validate_dataclass(SubjectConfig, d, "subject", "command line")
    subject = make_subject(cfg, args.seed)
    write_body_files(build_humanoid(subject), args.out)
    print(f"wrote {args.out}/humanoid.xml and body.json (stature {subject.stature_m * 1000:.1f} mm)")
    return 0
