"""voxbench render: simulate a scenario, render its silhouettes, carve its visual hull."""

from __future__ import annotations

import sys
from pathlib import Path

from bench.commands.scenario_args import add_scenario_arguments, scenario_from_args


def add_arguments(p) -> None:
    add_scenario_arguments(p)


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.progress import cli_progress
    from bench.run_folder import prepare
    from bench.sensing.cameras import rig_view, rig_view_warning
    from bench.sensing.capture import write_capture
    from bench.sensing.studio import check_colour
    from bench.world.sequence import generate_sequence, write_truth

    scenario = scenario_from_args(args)
    out = Path(args.out)
    prepare(out, clear=False)
    check_colour(scenario)
    seq = generate_sequence(scenario)
    seq.checks["camera_view"] = rig_view(scenario.cameras, scenario.voxels.bounds)
    warning = rig_view_warning(seq.checks["camera_view"])
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    prepare(out)
    write_truth(seq, out)
    summary = write_capture(scenario, seq, out, progress=cli_progress())
    ms = summary["median_ms"]
    print(f"{out}: {summary['frames']} frames, {scenario.cameras.count} cameras ({summary['variant']}); "
          f"median per frame: render {ms['render']:.1f} ms, "
          + (f"colour {ms['colour']:.0f} ms, silhouettes {ms['silhouettes']:.1f} ms, " if "colour" in ms else "")
          + f"carve {ms['carve']:.1f} ms, "
          f"truth labels {ms['truth']:.1f} ms")
    return 0
