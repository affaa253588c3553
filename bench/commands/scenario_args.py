"""The arguments every scenario command takes (SCENARIO, --out, --frames, --set) and the
scenario they name."""

from __future__ import annotations

import argparse

__all__ = ["add_scenario_arguments", "scenario_from_args"]


def add_scenario_arguments(p: argparse.ArgumentParser, out_required: bool = True) -> None:
    """Adds SCENARIO, --out, --frames and --set (the arguments of every scenario command)."""
    p.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file")
    p.add_argument("--out", required=out_required, metavar="DIR", help="output folder")
    p.add_argument("--frames", type=int, metavar="N", help="number of frames (overrides the scenario)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set cameras.count=8 (repeatable)")


def scenario_from_args(args):
    """Returns the scenario (bench.scenario.Scenario) named by args, with --frames and --set
    applied and validated."""
    from bench.scenario import load_scenario    # as a command runs, not for --help (see bench.cli)
    sets = list(args.set)
    if args.frames is not None:
        sets.append(f"frames={args.frames}")
    return load_scenario(args.scenario, sets)
