"""Benchmark: what the judge adds to a run (target: the new metrics add at most 10 % to a
run's wall time).

A short walk at 25 mm is run end to end (``bench.runner.run_scenario``, report included)
with ``scoring.acquisition_head`` on and off, alternately, in the same process after an
untimed warm-up run (the renderer's JIT); the row is
the median wall time with it on, its target 1.1 x the median with it off, measured in the
same call. The second row times the scoring of a finished run from its files
(``bench.runner.score_run``: every metric, swing-twist and dimensions included) against the
same run's wall time. The third times ``voxbench score`` of an estimates file on 100
frames (``bench.capture_folder.score_estimates``: the file's checks, the truth copied beside
it, every metric, frames.parquet and metrics.json; the report is left out, as the target
says: at most 2 s plus the report), the project tracker's own estimates.parquet and labels
scored against its run's truth, against ``score_run`` on the same folder in the same call.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from bench.capture_folder import score_estimates
from bench.runner import run_scenario, score_run
from bench.scenario import load_scenario

__all__ = ["run"]


def run(quick: bool) -> list[dict]:
    frames, pairs = (15, 1) if quick else (30, 3)
    here = Path(__file__).resolve().parents[2] / "scenarios" / "walking.toml"
    walls = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        # a first run pays the renderer's JIT compilation: not timed
        run_scenario(load_scenario(here, [f"frames={frames}"]), Path(tmp) / "warmup")
        for i in range(pairs):
            for on in ((False, True) if i % 2 == 0 else (True, False)):
                s = load_scenario(here, [f"frames={frames}", f"scoring.acquisition_head={str(on).lower()}"])
                t0 = time.perf_counter()
                run_scenario(s, Path(tmp) / f"r{i}{on}")
                walls[on].append(1e3 * (time.perf_counter() - t0))
        score = []
        for _ in range(3 if quick else 5):
            t0 = time.perf_counter()
            score_run(Path(tmp) / "r0True")
            score.append(1e3 * (time.perf_counter() - t0))
        file_ms, runs_ms = _score_file(Path(tmp), 3 if quick else 5)
    on, off = float(np.median(walls[True])), float(np.median(walls[False]))
    sc = float(np.median(score))
    return [
        {"name": "scoring: voxbench score of an estimates file, 100 frames (report left out)", "median_ms": file_ms,
         "target_ms": 2000.0, "baseline": "score_run of the same run folder", "baseline_ms": runs_ms,
         "ratio": runs_ms / file_ms, "note": "checks, truth copied, every metric, frames.parquet, metrics.json"},
        {"name": f"scoring: run with the acquisition head finder, walk {frames} frames", "median_ms": on,
         "target_ms": 1.1 * off, "baseline": "same run without it", "baseline_ms": off, "ratio": off / on,
         "note": f"+{100 * (on / off - 1):.1f}% wall time"},
        {"name": f"scoring: score_run from files (every metric), {frames} frames", "median_ms": sc,
         "target_ms": 0.1 * off, "note": f"{100 * sc / off:.1f}% of the run's wall time"},
    ]


def _score_file(tmp: Path, reps: int) -> tuple[float, float]:
    """Returns the median ms of score_estimates and of score_run on a 100-frame walk."""
    here = Path(__file__).resolve().parents[2] / "scenarios" / "walking.toml"
    run = tmp / "walk100"
    run_scenario(load_scenario(here, ["frames=100"]), run, figures="none")
    files, runs = [], []
    for i in range(reps):
        _, _, seconds = score_estimates(run, run / "estimates.parquet", tmp / f"score{i}", labels=run / "tracker_labels",
                                        figures="none")
        files.append(1e3 * seconds)
        t0 = time.perf_counter()
        score_run(run)
        runs.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(files)), float(np.median(runs))
