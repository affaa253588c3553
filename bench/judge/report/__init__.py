"""Evaluation reports: a run's and a sweep's HTML + Markdown pages with PNG figures beside them.

Reports are made from the files in a run or sweep folder alone, so ``voxbench report DIR``
regenerates them at any time. The HTML needs no server (figures are relative links) and
every string that came from a scenario or sweep file is escaped.
"""

from pathlib import Path

from bench.run_folder import SWEEP_MANIFEST

from ._run import RunData, load_run, write_run_report
from ._sweep import write_sweep_report

__all__ = ["RunData", "load_run", "write_run_report", "write_sweep_report", "is_run_dir", "is_sweep_dir"]


def is_run_dir(path) -> bool:
    """Returns whether path looks like a run folder (it has a scenario.toml and truth.parquet)."""
    p = Path(path)
    return (p / "scenario.toml").is_file() and (p / "truth.parquet").is_file()


def is_sweep_dir(path) -> bool:
    """Returns whether path is a sweep folder (it has a sweep.json)."""
    return (Path(path) / SWEEP_MANIFEST).is_file()
