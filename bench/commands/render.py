"""voxbench render: simulate a scenario, render its silhouettes, carve its visual hull."""

from __future__ import annotations

HELP = "simulate a scenario and render it: cameras, silhouettes, visual-hull voxels and their true labels"


def add_arguments(p) -> None:
    from bench.cli import add_scenario_arguments
    add_scenario_arguments(p)


def run(args) -> int:
    from pathlib import Path

    from bench.cli import scenario_from_args
    from bench.progress import cli_progress
    from bench.sensing.capture import write_capture
    from bench.world.sequence import generate_sequence, write_truth

    scenario = scenario_from_args(args)
    out = Path(args.out)
    from bench.sensing.cameras import rig_view, rig_view_warning
    from bench.run_folder import prepare
    prepare(out, clear=False)
    seq = generate_sequence(scenario)
    seq.checks["camera_view"] = rig_view(scenario.cameras, scenario.voxels.bounds)
    warning = rig_view_warning(seq.checks["camera_view"])
    if warning:
        import sys
        print(f"warning: {warning}", file=sys.stderr)
    prepare(out)
    write_truth(seq, out)
    summary = write_capture(scenario, seq, out, progress=cli_progress())
    ms = summary["median_ms"]
    print(f"{out}: {summary['frames']} frames, {scenario.cameras.count} cameras ({summary['variant']}); "
          f"median per frame: render {ms['render']:.1f} ms, carve {ms['carve']:.1f} ms, "
          f"truth labels {ms['truth']:.1f} ms")
    return 0
