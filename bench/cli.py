"""The ``voxbench`` command line: one subcommand per module in ``bench.commands``.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``; heavy imports happen inside ``run`` so ``--help`` stays fast.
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

#: subcommand name -> module; later issues add theirs here
COMMANDS = {
    "humanoid": "bench.commands.humanoid",
    "simulate": "bench.commands.simulate",
    "render": "bench.commands.render",
    "run": "bench.commands.run",
    "sweep": "bench.commands.sweep",
    "report": "bench.commands.report",
    "gate": "bench.commands.gate",
    "export": "bench.commands.export",
    "list": "bench.commands.list",
    "perf": "bench.commands.perf",
    "show": "bench.commands.show",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for any other bad input
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """Returns the parser with every available subcommand."""
    parser = _Parser(prog="voxbench", description="Simulation-and-evaluation bench for voxel-based motion capture.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, modname in COMMANDS.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:
                continue          # not written yet
            raise
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def add_scenario_arguments(p: argparse.ArgumentParser, out_required: bool = True) -> None:
    """Adds SCENARIO, --out, --frames and --set (the arguments of every scenario command)."""
    p.add_argument("scenario", metavar="SCENARIO", help="scenario TOML file")
    p.add_argument("--out", required=out_required, metavar="DIR", help="output folder")
    p.add_argument("--frames", type=int, metavar="N", help="number of frames (overrides the scenario)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set cameras.count=8 (repeatable)")


def scenario_from_args(args):
    """Returns the scenario named by args, with --frames and --set applied and validated."""
    from bench.scenario import load_scenario
    sets = list(args.set)
    if args.frames is not None:
        sets.append(f"frames={args.frames}")
    return load_scenario(args.scenario, sets)


def main(argv=None) -> int:
    parser = build_parser()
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
