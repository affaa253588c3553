"""Benchmark: the colour studio, 6 views at 640 x 480 at the default sample count (target <= 3 s
per frame), and background subtraction with morphology of those 6 views (target <= 30 ms),
each against the ray-cast silhouettes of the same frames measured in the same call."""

from __future__ import annotations

import dataclasses

import numpy as np

from bench.perf.render import walking_poses
from bench.perf.timing import median_times
from bench.scenario import Scenario, SilhouettesConfig, StudioConfig, VoxelsConfig
from bench.sensing.cameras import make_rig, volume_center
from bench.sensing.llvm import find_libllvm
from bench.sensing.render import Renderer
from bench.sensing.silhouettes import BackgroundSubtraction
from bench.sensing.studio import StudioRenderer


def run(quick: bool) -> list[dict]:
    if find_libllvm() is None:
        return [{"name": "colour studio (needs libLLVM >= 19: apt-get install -y libllvm19)", "median_ms": 0.0,
                 "target_ms": None, "note": "not measured"}]
    hum, poses = walking_poses()
    s = Scenario()
    cfg, st = s.cameras, StudioConfig()
    bounds = VoxelsConfig().bounds
    rig = make_rig(cfg, bounds)
    raycast = Renderer(rig, cfg.width, cfg.height, hum.geoms)
    studio = StudioRenderer(rig, cfg.width, cfg.height, hum.geoms, st, volume_center(bounds), s.seed)
    empty = StudioRenderer(rig, cfg.width, cfg.height, hum.geoms, st, volume_center(bounds), s.seed, person=False)
    k = [0]

    def ray():
        xpos, xmat = poses[k[0] % len(poses)]
        k[0] += 1
        raycast.render(xpos, xmat, frame=k[0])

    images = []

    def colour():
        xpos, xmat = poses[k[0] % len(poses)]
        k[0] += 1
        images.append(studio.render(xpos, xmat, k[0], 0.1 * k[0]))

    ray_ms = float(np.median(median_times(ray, 5 if quick else 20, warmup=3)))
    colour_ms = float(np.median(median_times(colour, 3 if quick else 8, warmup=1)))

    sil_cfg = dataclasses.replace(SilhouettesConfig(), mode="bgsub")
    model = BackgroundSubtraction(sil_cfg, cfg.count)
    model.prime(empty.plates(sil_cfg.bgsub_prime_frames, poses[0][0], poses[0][1]))
    j = [0]

    def bgsub():
        model.segment(images[j[0] % len(images)])
        j[0] += 1

    bgsub_ms = float(np.median(median_times(bgsub, 10 if quick else 40, warmup=3)))
    base = f"ray-cast silhouettes ({raycast.variant})"
    views = f"{cfg.count} views {cfg.width}x{cfg.height}"
    return [
        {"name": f"colour studio {views} ({st.integrator}, {st.spp} spp, {studio.variant})", "median_ms": colour_ms,
         "target_ms": 3000.0, "baseline": base, "baseline_ms": ray_ms, "ratio": ray_ms / colour_ms},
        {"name": f"bgsub {sil_cfg.bgsub_method} + morphology {views}", "median_ms": bgsub_ms, "target_ms": 30.0,
         "baseline": base, "baseline_ms": ray_ms, "ratio": ray_ms / bgsub_ms},
    ]
