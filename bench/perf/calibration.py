"""Benchmark: ChArUco calibration of the default 6 cameras with lens distortion (target <= 60 s:
images formed, detected, calibrated), against the ray-cast render of the 6 views measured in the
same run; and the visual hull's per-rig lookups and carve with distortion against without (the
carve's speed holds: its lookups are built once)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from bench.perf.render import walking_poses
from bench.perf.timing import median_times
from bench.scenario import CamerasConfig, VoxelsConfig
from bench.sensing.calibration import HANDHELD_VIEWS, calibrate_rig
from bench.sensing.cameras import make_rig
from bench.sensing.lens import LensRenderer
from bench.sensing.render import Renderer
from tracker.visual_hull import VisualHull

#: a moderate barrel lens with tangential terms (about 13 px at the image corners)
DISTORTION = (-0.1, 0.02, 0.0005, -0.0003, 0.0)


def run(quick: bool) -> list[dict]:
    bounds = VoxelsConfig().bounds
    cfg = dataclasses.replace(CamerasConfig(), distortion=DISTORTION)
    rig = make_rig(cfg, bounds)
    pinhole = [dataclasses.replace(c, dist=np.zeros(5)) for c in rig]
    hum, poses = walking_poses()
    plain = Renderer(pinhole, cfg.width, cfg.height, hum.geoms)
    render_ms = float(np.median(median_times(lambda: plain.render(*poses[0]), 3 if quick else 10, warmup=2)))

    times, report = [], None
    for rep in range(1 if quick else 3):
        t0 = time.perf_counter()
        _, report = calibrate_rig(rig, bounds, np.random.default_rng(rep))
        times.append(1e3 * (time.perf_counter() - t0))
    cal_ms = float(np.median(times))
    w = report["worst"]
    rows = [{"name": f"charuco calibration of {len(rig)} cameras ({HANDHELD_VIEWS} hand-held views each + floor board)",
             "median_ms": cal_ms, "target_ms": 60_000.0, "baseline": "ray-cast render of the 6 views (1 frame)",
             "baseline_ms": render_ms, "ratio": render_ms / cal_ms,
             "note": f"worst camera: rms {w['rms_px']:.2f} px, focal {w['focal_pct']:.3f} %, principal point "
                     f"{w['principal_point_px']:.2f} px, rotation {w['rotation_deg']:.3f} deg, centre "
                     f"{w['center_mm']:.1f} mm; calibration = {cal_ms / render_ms:.0f} renders"}]

    lens = LensRenderer(rig, cfg.width, cfg.height, hum.geoms)
    lens_ms = float(np.median(median_times(lambda: lens.render(*poses[0]), 3 if quick else 10, warmup=2)))
    rows.append({"name": f"render {len(rig)} views through the lens (pinhole canvas + cv2.remap)",
                 "median_ms": lens_ms, "target_ms": None, "baseline": "pinhole render", "baseline_ms": render_ms,
                 "ratio": render_ms / lens_ms})
    sil_pin = plain.render(*poses[0])[0]
    sil_lens = lens.render(*poses[0])[0]
    built, carve = {}, {}
    for name, cams, sil in (("pinhole", pinhole, sil_pin), ("lens", rig, sil_lens)):
        t0 = time.perf_counter()
        vh = VisualHull(cams, bounds, 0.025)
        built[name] = time.perf_counter() - t0
        carve[name] = float(np.median(median_times(lambda: vh.carve(sil), 10 if quick else 40, warmup=2)))
    rows.append({"name": f"carve {len(rig)} cams 25 mm through the lens", "median_ms": carve["lens"],
                 "target_ms": 5.0, "baseline": "pinhole carve", "baseline_ms": carve["pinhole"],
                 "ratio": carve["pinhole"] / carve["lens"],
                 "note": f"lookups built once per rig: {built['lens']:.2f} s with distortion, "
                         f"{built['pinhole']:.2f} s without"})
    return rows
