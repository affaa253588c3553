"""Benchmark: where a sweep's time goes (target: in a sweep, a run's wall time is at most
1.5 x the sum of its stage times).

A small sweep of walking runs (``bench.sweep.run_sweep``, 2 local workers, the sweep's default
``--figures summary``) is run as ``voxbench sweep`` runs it: each worker process pays its own
imports and the renderer's JIT, as in a real sweep (so the fewer the frames, the larger the
ratio). For each run, its wall time (the record's ``wall_s``: simulate, render, carve, track, score, the
report and every file written) is set against the sum of its timed stages (the
``estimates.parquet`` ``ms_*`` columns: simulate, render, carve, acquire, label, ekf, summed
over the frames). The row is the median run's wall time, its target 1.5 x the median stage
sum; the note gives the ratio (issue 12 measured about 2.5 x before ``--figures``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from bench.scenario import load_sweep
from bench.sweep import read_records, run_sweep

__all__ = ["run"]

TARGET_RATIO = 1.5


def _sweep(base: Path, folder: Path, name: str, frames: int, seeds: int):
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\nbase = "{base.as_posix()}"\nseeds = {seeds}\n\n[grid]\n"frames" = [{frames}]\n')
    return load_sweep(path)


def run(quick: bool) -> list[dict]:
    frames, seeds, workers = (15, 2, 2) if quick else (60, 4, 2)
    base = Path(__file__).resolve().parents[2] / "scenarios" / "walking.toml"
    walls, stages = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        out = tmp / "sweep"
        run_sweep(_sweep(base, tmp, "throughput", frames, seeds), out, workers=workers)
        for rec in read_records(out).values():
            if rec["status"] != "ok":
                continue
            est = pd.read_parquet(out / rec["run_dir"] / "estimates.parquet")
            ms = est[[c for c in est.columns if c.startswith("ms_") and c != "ms_head_acq"]].to_numpy(float)
            walls.append(1e3 * float(rec["wall_s"]))
            stages.append(float(np.nansum(ms)))
    if not walls:
        return [{"name": "throughput: sweep run wall time against its stage times", "median_ms": None,
                 "target_ms": None, "note": "every run failed"}]
    wall, stage = float(np.median(walls)), float(np.median(stages))
    return [{"name": f"throughput: sweep run wall time, walk {frames} frames, {workers} workers",
             "median_ms": wall, "target_ms": TARGET_RATIO * stage, "baseline": "the run's stage times summed",
             "baseline_ms": stage, "ratio": stage / wall,
             "note": f"{wall / stage:.2f}x the stage sum ({len(walls)} runs)"}]
