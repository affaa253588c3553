"""Benchmarks of the ground-truth motions: generating 10 s at 30 fps of each procedural
kind (target 1 s, checks and MuJoCo poses included) and retargeting a CMU clip (target
20 ms per frame)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from bench.scenario import scenario_from_dict
from bench.world.bvh import clip_targets, read_bvh, retarget, subject_from_clip
from bench.world.motions.bvh_clip import resolve_clip
from bench.world.sequence import generate_sequence

PROCEDURAL = ("static", "walk", "run", "jump", "sit", "dance")


def _median_ms(fn, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1000.0)
    return float(np.median(out))


def run(quick: bool) -> list[dict]:
    """Returns the benchmark rows (name, median_ms, target_ms, note)."""
    repeat = 1 if quick else 3
    rows = []
    for kind in PROCEDURAL:
        s = scenario_from_dict({"frames": 300, "fps": 30.0, "motion": {"kind": kind}})
        rows.append({"name": f"motion {kind}: generate 10 s at 30 fps", "median_ms": _median_ms(lambda: generate_sequence(s), repeat),
                     "target_ms": 1000.0, "note": "states, MuJoCo sites and geoms, physical checks"})
    path = resolve_clip("", Path("."))
    if path.exists():
        clip = read_bvh(path)
        subj = subject_from_clip(clip)
        n = 20 if quick else 60
        tg = clip_targets(clip, 2.0 + np.arange(n) / 30.0)
        retarget(subj.body, tg[:1], subj)
        per = []
        for _ in range(repeat):
            t = time.perf_counter()
            fit = retarget(subj.body, tg, subj)
            per.append((time.perf_counter() - t) * 1000.0 / n)
        rows.append({"name": "bvh: retarget one frame (warm-started, 30 fps)", "median_ms": float(np.median(per)),
                     "target_ms": 20.0, "note": f"mean residual {fit.residuals.mean() * 1000:.1f} mm over {n} frames"})
    return rows
