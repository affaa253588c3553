"""voxbench humanoid: write a subject's MJCF humanoid and true dimensions."""

from __future__ import annotations

HELP = "write a subject's MuJoCo humanoid (humanoid.xml) and true dimensions (body.json)"


def add_arguments(p) -> None:
    p.add_argument("--height-mm", type=float, required=True, metavar="H", help="stature in mm")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the per-segment variation")
    p.add_argument("--variation", type=float, metavar="V",
                   help="relative std of each segment (default: the scenario default)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")


def write_humanoid_files(humanoid, out) -> None:
    """Writes out/humanoid.xml and out/body.json for a built humanoid (atomically)."""
    import json
    from pathlib import Path

    from bench.fileio import atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "humanoid.xml", humanoid.to_xml())
    body = humanoid.subject.body.to_dict()
    body["subject"] = {"height_m": humanoid.subject.height_m, "stature_m": humanoid.subject.stature_m,
                       "ankle_height_m": humanoid.subject.ankle_height_m}
    atomic_write_text(out / "body.json", json.dumps(body, indent=2))


def run(args) -> int:

    from bench.humanoid import build_humanoid
    from bench.scenario import SubjectConfig, validate_dataclass
    from bench.subject import make_subject

    from bench.errors import InputError
    from bench.fileio import check_out_dir
    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    check_out_dir(args.out)
    d = {"height_mm": args.height_mm}
    if args.variation is not None:
        d["variation"] = args.variation
    cfg = validate_dataclass(SubjectConfig, d, "subject", "command line")
    subject = make_subject(cfg, args.seed)
    write_humanoid_files(build_humanoid(subject), args.out)
    print(f"wrote {args.out}/humanoid.xml and body.json (stature {subject.stature_m * 1000:.1f} mm)")
    return 0
