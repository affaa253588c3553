"""The ``voxbench`` command line: one subcommand per module in ``bench.commands``.

Each command module defines ``add_arguments(parser)`` and ``run(args) -> int``; its one-line
help is in ``COMMANDS`` here, and only the module of the command given is imported. A command
module imports bench's library (mujoco, scipy, pandas, the tracker: seconds) inside ``run``,
so ``voxbench --help`` and ``voxbench COMMAND --help`` stay fast.
Bad input (``bench.errors.InputError``) is printed as one line and exits with status 2, and so
is an OSError (a missing or unwritable file, a full disk), naming the file; anything else is
an internal error, one line and status 1 (``VOXBENCH_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from bench.errors import InputError

#: subcommand name -> (module, one-line help); a module is imported only when its command runs
COMMANDS = {
    "humanoid": ("bench.commands.humanoid",
        "write a subject's MuJoCo humanoid (humanoid.xml) and true dimensions (body.json)"),
    "simulate": ("bench.commands.simulate",
        "generate the ground-truth motion of a scenario (truth.parquet, checks.json, figures)"),
    "render": ("bench.commands.render",
        "simulate a scenario and render it: cameras, silhouettes, visual-hull voxels and their true labels"),
    "run": ("bench.commands.run",
        "run a scenario end to end: simulate, render, silhouettes, visual hull, tracker, score, report"),
    "track": ("bench.commands.track",
        "run the tracker again on a finished run's capture (its voxels), with [tracker] changed by --set, "
        "into a new run folder, scored and reported"),
    # -- bring your own tracker (issue 16): a capture on disk, any estimates file scored, a leaderboard
    "capture": ("bench.commands.capture",
        "write a scenario's capture for a tracker in any language (DIR/capture: cameras, silhouettes, voxels, "
        "fps, volume) with its truth beside it (DIR/truth)"),
    "score": ("bench.commands.score",
        "score an estimates file (.parquet or .csv) against a capture's or run's truth: metrics, report"),
    "compare": ("bench.commands.compare",
        "rank the trackers of sweeps and runs: leaderboard.html and leaderboard.md with intervals over seeds"),
    "sweep": ("bench.commands.sweep",
        "run a sweep (the cartesian product of its [grid] over its base scenario, each point with its seeds) "
        "and write its report; exit 1 when a run failed"),
    "report": ("bench.commands.report",
        "regenerate the report (report.html, report.md, figures) of a run or sweep folder from its files"),
    "gate": ("bench.commands.gate",
        "compare the metrics of a run or sweep folder with a baseline (exit 0 pass, 1 regression, 2 bad input)"),
    "export": ("bench.commands.export",
        "write a run's estimated and true 23 points as C3D, TRC (OpenSim, Y up) or CSV"),
    "list": ("bench.commands.list",
        "list the shipped scenarios, motion kinds and sweeps (one line each)"),
    "perf": ("bench.commands.perf",
        "run the speed benchmarks (medians of many calls, ratios against baselines measured in the same run)"),
    "show": ("bench.commands.show",
        "validate a scenario or sweep file and print it fully resolved (defaults filled in)"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for any other bad input
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """Returns the parser with every subcommand; with argv, only the command named in it gets
    its arguments (and its module imported), else every command does."""
    chosen = _command_of(argv) if argv is not None else None
    parser = _Parser(prog="voxbench", description="Simulation-and-evaluation bench for voxel-based motion capture.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (modname, help_line) in COMMANDS.items():
        p = sub.add_parser(name, help=help_line, description=help_line)
        if argv is None or name == chosen:
            mod = importlib.import_module(modname)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """Returns the subcommand argv names (its first argument that is not an option), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except InputError as e:
        print(f"voxbench {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:         # a missing or unwritable file, a full disk: name the file
        where = f": {e.filename}" if e.filename else ""
        print(f"voxbench {args.command}: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2
    except Exception as e:  # a bug, not bad input: one line unless asked for the traceback
        if os.environ.get("VOXBENCH_DEBUG"):
            raise
        print(f"voxbench {args.command}: internal error: {type(e).__name__}: {e} "
              f"(set VOXBENCH_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"voxbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
