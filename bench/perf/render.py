"""Benchmark: Mitsuba silhouettes of the humanoid, 6 views at 640 x 480 (target >= 15 fps), against
the same renderer tracing every pixel's ray (it traces only those round the geoms' box)."""

from __future__ import annotations

import dataclasses

import numpy as np

from bench.perf.timing import median_times
from bench.scenario import CamerasConfig, Scenario, VoxelsConfig
from bench.sensing.cameras import make_rig
from bench.sensing.render import Renderer
from bench.world.sequence import generate_sequence


def walking_poses(n: int = 8):
    """Returns (humanoid, [(xpos, xmat)] * n): the default subject in n walking poses."""
    s = dataclasses.replace(Scenario(), frames=n + 20)
    seq = generate_sequence(s)
    frames = range(20, 20 + n)          # past the acquisition pose
    return seq.humanoid, [(seq.geom_xpos[i], seq.geom_xmat[i]) for i in frames]


def run(quick: bool) -> list[dict]:
    hum, poses = walking_poses()
    cfg = CamerasConfig()
    rig = make_rig(cfg, VoxelsConfig().bounds)
    r = Renderer(rig, cfg.width, cfg.height, hum.geoms)
    k = [0]

    def one():
        xpos, xmat = poses[k[0] % len(poses)]
        k[0] += 1
        r.render(xpos, xmat, frame=k[0])

    n = 5 if quick else 30
    med = float(np.median(median_times(one, n, warmup=3)))
    # the baseline in the same call: every pixel's ray traced (the same silhouettes, tests/test_render.py)
    r.cull = False
    every = float(np.median(median_times(one, n, warmup=3)))
    r.cull = True
    return [{"name": f"render {cfg.count} views {cfg.width}x{cfg.height} ({len(hum.geoms)} geoms, {r.variant})",
             "median_ms": med, "target_ms": 1000.0 / 15, "baseline": "every pixel's ray traced",
             "baseline_ms": every, "ratio": every / med,
             "note": f"{1000.0 / med:.1f} frames/s after warm-up; tracing every pixel {every:.1f} ms ({every / med:.1f}x)"}]
