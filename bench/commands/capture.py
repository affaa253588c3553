"""voxbench capture: a scenario's capture on disk for a tracker in any language, its truth beside it."""

from __future__ import annotations

from bench.commands.scenario_args import add_scenario_arguments, scenario_from_args


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.epilog = ("DIR/capture/ is what a tracker sees (capture.json, cameras/, silhouettes/, voxels/); "
                "DIR/truth/ is the judge's (never give it to the tracker); voxbench score DIR --estimates FILE "
                "scores the tracker's estimates against it")


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.capture_folder import CAPTURE, write_capture_folder
    from bench.progress import cli_progress

    scenario = scenario_from_args(args)
    progress = cli_progress()
    try:
        m = write_capture_folder(scenario, args.out, progress=progress)
    finally:
        if progress:
            progress.close()
    v = m["volume"]
    print(f"{args.out}/{CAPTURE}: {m['frames']} frames at {m['fps']:g} fps, {m['cameras']['count']} cameras, "
          f"voxels of {1000 * v['voxel_size_m']:g} mm in {v['bounds_min']} .. {v['bounds_max']} m; "
          f"truth in {args.out}/truth (not for the tracker)")
    return 0
