"""The capture pipeline of one scenario's sequence: render, silhouettes, carve, voxel truth.

``Capture(scenario, seq).frames()`` yields one CaptureFrame per frame (what the true cameras
saw, the silhouettes handed to the tracker, the visual hull carved with the tracker's
cameras, the true part of every occupied voxel, and the wall time of each stage);
``open_capture`` and ``write_capture_frame`` write ``voxbench render``'s files, which the
runner (``voxbench run``) writes too.

Static occluders: the seat is static, so a real capture system knows its image mask in each
camera from the empty scene (a background plate). With ``[voxels] occluder_masks = true``
(the default) and a visible seat, the Capture renders the seat alone once per sequence with
the true cameras (``occluder_masks``), writes the masks as ``cameras/occluders/cam<i>.png``
(0/255) beside the tracker's camera files, reads them back as the tracker would, and hands
them to the visual hull (tracker.visual_hull: occluded pixels do not carve, the seat's own
hull is removed). With false the hull is carved naively: the seat carves away whatever it
hides in any camera.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import cv2
import numpy as np

from bench.errors import InputError
from bench.fileio import atomic_path
from bench.plotting import pyplot
from bench.progress import report
from bench.run_folder import frame_file, silhouette_file, write_voxel_truth
from bench.fileio import write_json_atomic
from bench.sensing.calibration import tracker_rig
from bench.sensing.cameras import make_rig, read_rig_files
from bench.sensing.lens import lens_renderer
from bench.sensing.render import SEAT
from bench.sensing.silhouettes import RenderedView, make_silhouette_model
from bench.sensing.voxel_truth import voxel_truth
from tracker.body import PART_NAMES
from tracker.cameras import Camera, write_rig
from tracker.errors import TrackerInputError
from tracker.visual_hull import OCCLUDER_FOLDER, VisualHull, read_occluder_masks, write_occluder_masks

#: the ChArUco calibration's report beside the tracker's camera files
CALIBRATION_FILE = "calibration.json"

__all__ = ["CALIBRATION_FILE", "Capture", "CaptureFrame", "write_capture", "open_capture", "write_capture_frame",
           "hull_from_tracker_cameras", "occluder_masks", "seat_is_rendered", "plot_views"]


@dataclass(frozen=True, eq=False)
class CaptureFrame:
    """One captured frame.

    view : what the true cameras saw (bench.sensing.silhouettes.RenderedView); silhouettes : (C, H, W)
    bool, as handed to the tracker; hull : tracker.visual_hull.HullResult carved with the
    tracker's cameras; truth : (M,) int8 part label of each occupied voxel (-1 inside no geom),
    in ``hull.grid.occupied_indices()`` order; ms : wall time of each stage (render,
    silhouettes, carve, truth) in ms.
    """

    frame: int
    view: object
    silhouettes: np.ndarray
    hull: object
    truth: np.ndarray
    ms: dict


class Capture:
    """The cameras, renderer, silhouette model and visual hull of one scenario's sequence.

    Built once per sequence (the hull's lookups are made here, the Mitsuba scene is this process's
    ``cached_renderer`` of the true cameras and the sequence's geoms, seen through their lens
    distortion by bench.sensing.lens); ``frames()`` then yields CaptureFrame in order.
    true_cameras render; tracker_cameras (``cameras.calibration``'s,
    bench.sensing.calibration.tracker_rig, unless given, e.g. as read back from the written
    files) carve. occluders : the occluder masks (C, H, W) bool handed
    to the hull (e.g. as read back from the written files); by default rendered here
    (``occluder_masks``) when the seat is rendered and ``[voxels] occluder_masks`` is true.
    """

    def __init__(self, scenario, seq, tracker_cameras: Sequence[Camera] | None = None, occluders=None):
        cc, vc = scenario.cameras, scenario.voxels
        self.scenario, self.seq = scenario, seq
        self.true_cameras = make_rig(cc, vc.bounds)
        if tracker_cameras is None:
            tracker_cameras, _ = tracker_rig(scenario, self.true_cameras)
        self.tracker_cameras = list(tracker_cameras)
        geoms = seq.humanoid.geoms
        visible = [g.part != SEAT or seat_is_rendered(scenario, seq) for g in geoms]
        self.renderer = lens_renderer(self.true_cameras, cc.width, cc.height, geoms, scenario.render.variant,
                                        visible)
        self.silhouette_model = make_silhouette_model(scenario.silhouettes, scenario.seed, cc.count)
        if occluders is None and vc.occluder_masks:
            occluders = occluder_masks(scenario, seq, self.true_cameras)
        self.occluders = occluders
        self.hull = hull_from_tracker_cameras(self.tracker_cameras, vc, occluders)

    def frames(self, indices: Iterable[int] | None = None) -> Iterator[CaptureFrame]:
        """Yields the CaptureFrame of each frame index (default: all, in order)."""
        seq = self.seq
        for i in (range(len(seq.times)) if indices is None else indices):
            t0 = time.perf_counter()
            masks, part_ids = self.renderer.render(seq.geom_xpos[i], seq.geom_xmat[i], frame=i)
            view = RenderedView(masks, part_ids)
            t1 = time.perf_counter()
            sil = self.silhouette_model(i, view)
            t2 = time.perf_counter()
            hull = self.hull.carve(sil)
            t3 = time.perf_counter()
            truth = voxel_truth(hull.grid, seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i])
            t4 = time.perf_counter()
            ms = {"render": 1e3 * (t1 - t0), "silhouettes": 1e3 * (t2 - t1), "carve": 1e3 * (t3 - t2),
                  "truth": 1e3 * (t4 - t3)}
            yield CaptureFrame(i, view, sil, hull, truth, ms)


def seat_is_rendered(scenario, seq) -> bool:
    """Returns whether the sequence's seat is in the rendered scene (an occluder)."""
    return bool(seq.seat_visible and scenario.render.show_seat
                and any(g.part == SEAT for g in seq.humanoid.geoms))


def occluder_masks(scenario, seq, cameras) -> np.ndarray | None:
    """Returns each camera's mask (C, H, W) bool of the static seat seen alone (the empty
    scene's background plate), or None when the seat is not rendered. The seat is static:
    its pose at frame 0 is its pose throughout."""
    if not seat_is_rendered(scenario, seq):
        return None
    geoms = seq.humanoid.geoms
    cc = scenario.cameras
    r = lens_renderer(cameras, cc.width, cc.height, geoms, scenario.render.variant, [g.part == SEAT for g in geoms])
    return r.render_occluders(seq.geom_xpos[0], seq.geom_xmat[0])


def hull_from_tracker_cameras(cameras, voxels_cfg, occluders=None):
    """Returns the tracker's VisualHull for ``[voxels]`` with the occluder masks (C, H, W) bool or
    None (bad input raises bench InputError)."""
    try:
        return VisualHull(cameras, voxels_cfg.bounds, voxels_cfg.size_mm * 1e-3, voxels_cfg.min_views or None,
                          occluders=occluders)
    except TrackerInputError as e:
        raise InputError(f"{e} ([voxels] / cameras)") from None


def open_capture(scenario, seq, out_dir) -> Capture:
    """Writes the rigs and returns the Capture that writes into out_dir.

    cameras/true/cam<i>.yml are the rendering cameras, cameras/cam<i>.yml the ones handed to
    the tracker (``cameras.calibration``: true, perturbed, or estimated from ChArUco images,
    whose report is cameras/calibration.json, bench.sensing.calibration); the hull is carved with the
    latter as read back from the files, as a real system would have them. With a rendered seat
    and ``[voxels] occluder_masks``, cameras/occluders/cam<i>.png are the seat's masks seen
    alone by the true cameras, read back the same way (stale ones from an earlier run are removed).
    """
    out = Path(out_dir)
    cc = scenario.cameras
    true_cams = make_rig(cc, scenario.voxels.bounds)
    write_rig(true_cams, out / "cameras" / "true")
    tracker_cams, calibration = tracker_rig(scenario, true_cams)
    write_rig(tracker_cams, out / "cameras")
    (out / "cameras" / CALIBRATION_FILE).unlink(missing_ok=True)
    if calibration is not None:
        write_json_atomic(out / "cameras" / CALIBRATION_FILE, calibration)
    for c in range(cc.count):
        (out / "silhouettes" / f"cam{c}").mkdir(parents=True, exist_ok=True)
    (out / "voxels").mkdir(exist_ok=True)
    (out / "voxel_truth").mkdir(exist_ok=True)
    stale = out / "cameras" / OCCLUDER_FOLDER
    if stale.is_dir():
        for p in stale.glob("cam*.png"):
            p.unlink()
        if not any(stale.iterdir()):
            stale.rmdir()
    masks = occluder_masks(scenario, seq, true_cams) if scenario.voxels.occluder_masks else None
    if masks is not None:
        write_occluder_masks(masks, out / "cameras")
    cams = read_rig_files(out / "cameras")
    try:
        occluders = read_occluder_masks(out / "cameras", cams)
    except TrackerInputError as e:
        raise InputError(str(e)) from None
    if occluders is None:
        occluders = np.zeros((len(cams), cc.height, cc.width), bool)    # none: Capture must not render them
    return Capture(scenario, seq, tracker_cameras=cams, occluders=occluders)


def write_capture_frame(out_dir, f: CaptureFrame) -> None:
    """Writes one frame's silhouettes/cam<i>/<frame>.png (0/255), voxels/<frame>.npz
    (tracker.grid.VoxelGrid) and voxel_truth/<frame>.npz (bench.sensing.voxel_truth), atomically."""
    out = Path(out_dir)
    for c in range(len(f.silhouettes)):
        with atomic_path(silhouette_file(out, c, f.frame)) as tmp:
            if not cv2.imwrite(str(tmp), f.silhouettes[c].astype(np.uint8) * 255):
                raise OSError(f"could not write {tmp}")
    with atomic_path(frame_file(out, "voxels", f.frame)) as tmp:
        with open(tmp, "wb") as fh:
            f.hull.grid.save(fh)
    write_voxel_truth(frame_file(out, "voxel_truth", f.frame), f.hull.grid, f.truth)


def write_capture(scenario, seq, out_dir, progress=None, views_frame: int | None = None) -> dict:
    """Writes the capture of a sequence into out_dir; returns a summary (per-stage median ms).

    Files: those of open_capture and write_capture_frame, and views.png (views_frame,
    default the middle).
    """
    out = Path(out_dir)
    capture = open_capture(scenario, seq, out)
    n = len(seq.times)
    views_frame = n // 2 if views_frame is None else views_frame
    ms = {k: [] for k in ("render", "silhouettes", "carve", "truth")}
    report(progress, "render", 0, n)
    for f in capture.frames():
        write_capture_frame(out, f)
        if f.frame == views_frame:
            with atomic_path(out / "views.png") as tmp:
                plot_views(f, tmp)
        for k, v in f.ms.items():
            ms[k].append(v)
        report(progress, "render", f.frame + 1, n)
    return {"frames": n, "variant": capture.renderer.variant,
            "median_ms": {k: float(np.median(v)) for k, v in ms.items() if v}}


def plot_views(f: CaptureFrame, path) -> None:
    """Draws one frame: each camera's silhouette (person pixels coloured by part where the
    renderer saw them) side by side, and a 3D view of the hull's voxels coloured by truth label."""
    plt = pyplot()
    C = f.silhouettes.shape[0]
    cols = min(C, 4)
    rows = -(-C // cols)
    palette = np.array(plt.get_cmap("tab10").colors)
    palette[7] = (0.0, 0.0, 0.5)                  # tab10's grey would read as "no geom"
    fig = plt.figure(figsize=(3.2 * cols + 6, 2.6 * rows + 0.6))
    gs = fig.add_gridspec(rows, cols + 2)
    for c in range(C):
        ax = fig.add_subplot(gs[c // cols, c % cols])
        img = np.ones(f.silhouettes[c].shape + (3,))
        part = f.view.part_ids[c]
        sil = f.silhouettes[c]
        img[sil] = 0.25
        seen = sil & (part >= 0)
        img[seen] = palette[part[seen] % 10]
        rr, cc_ = np.nonzero(f.view.masks[c])       # crop to the rendered person, not to the noise
        H, W = sil.shape
        ax.imshow(img, interpolation="nearest")
        if rr.size:     # crop to the person with a margin, keeping the image's aspect
            half = max(np.ptp(rr), np.ptp(cc_) * H / W) / 2 + 0.08 * H
            r0, q0 = (rr.min() + rr.max()) / 2, (cc_.min() + cc_.max()) / 2
            ax.set_ylim(r0 + half, r0 - half)
            ax.set_xlim(q0 - half * W / H, q0 + half * W / H)
        ax.set_title(f"camera {c} (cropped)", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    ax = fig.add_subplot(gs[:, cols:], projection="3d")
    g = f.hull.grid
    pts = g.occupied_points()
    colours = np.where(f.truth[:, None] >= 0, palette[np.maximum(f.truth, 0) % 10], 0.75)
    step = max(1, len(pts) // 40000)
    ax.scatter(pts[::step, 0], pts[::step, 1], pts[::step, 2], c=colours[::step], s=2, depthshade=False)
    if len(pts):
        mid = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        half = 0.5 * np.max(pts.max(axis=0) - pts.min(axis=0)) + g.voxel_size
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(max(0.0, mid[2] - half), mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    excess = float(np.mean(f.truth < 0)) if len(f.truth) else 0.0
    ax.set_title(f"{len(pts)} voxels of {g.voxel_size * 1e3:.0f} mm, {100 * excess:.0f}% in no geom (grey)",
                 fontsize=9)
    handles = [plt.Line2D([], [], ls="", marker="s", color=palette[i % 10], label=p)
               for i, p in enumerate(PART_NAMES)]
    fig.legend(handles=handles, loc="lower center", ncol=10, fontsize=8, frameon=False)
    fig.suptitle(f"frame {f.frame}: silhouettes as handed to the tracker, coloured by the part the renderer saw "
                 f"(dark grey: silhouette where the renderer saw no person)",
                 fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)
