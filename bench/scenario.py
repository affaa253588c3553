"""Scenario files: TOML loaded into frozen dataclasses, validated at the boundary.

A scenario is one TOML file. Its sections map one to one onto the dataclasses below;
defaults live only in these dataclasses. Unknown keys, wrong types and out-of-range
values raise ``ScenarioError`` with one line naming the file, the key, what was expected
and what came. ``--set dotted.key=value`` overrides go through the same validation.

Reading TOML, the ``--set`` overrides and the checks of each key against its field are
``bench.toml_schema``'s; sweep files (a base scenario and a grid of overrides) are
``bench.sweep_file``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from bench.run_folder import MAX_NAME
from bench.sensing.cameras import make_rig, volume_center, volume_corners
from bench.toml_schema import (ScenarioError, apply_overrides, describe, parse_set, plain, read_toml, toml_value,
                               validate_dataclass)
from bench.world.motions import motion_kinds, params_class
from bench.world.subject import LENGTH_KEYS
from tracker.body import PART_NAMES
from tracker.config import TrackerConfig

__all__ = [
    "ScenarioError", "Scenario", "SubjectConfig", "MotionConfig", "CamerasConfig",
    "SilhouettesConfig", "VoxelsConfig", "RenderConfig", "StudioConfig", "DEFAULT_CLOTHING", "ScoringConfig",
    "load_scenario", "scenario_from_dict", "scenario_to_dict", "scenario_to_toml",
    "scenario_hash", "parse_set", "validate_dataclass", "read_toml", "apply_overrides",
]


def _r(lo, hi, **kw):
    return {"range": (lo, hi), **kw}


@dataclass(frozen=True)
class SubjectConfig:
    """The person: stature, seeded per-segment variation, optional overrides."""

    #: stature, floor to vertex (mm); the paper's Fig. 11: 1295.4, 1619.25, 1651, 1816.1, 1879
    height_mm: float = field(default=1750.0, metadata=_r(1000.0, 2300.0))
    #: relative standard deviation of each segment around the anthropometric table
    variation: float = field(default=0.03, metadata=_r(0.0, 0.3))
    #: full lengths (mm) replacing the table's: head, torso, upper_arm, lower_arm, thigh, calf,
    #: hand, foot (bench.world.subject)
    length_mm: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class MotionConfig:
    """What the subject does. ``params`` is the kind's own frozen dataclass."""

    kind: str = "walk"
    #: start with the acquisition pose (limbs apart), blended into the motion
    acquisition: bool = True
    #: how long the acquisition pose is held before the motion (s)
    acquisition_s: float = field(default=1.0, metadata=_r(0.0, 10.0))
    params: Any = None


@dataclass(frozen=True)
class CamerasConfig:
    """The camera rig (OpenCV pinhole convention: x_cam = R x_world + t)."""

    #: number of cameras
    count: int = field(default=6, metadata=_r(1, 16))
    #: ring: evenly spaced azimuths at radius_m and height_m, looking at target; list: positions/targets
    layout: str = field(default="ring", metadata={"choices": ("ring", "list")})
    #: 4.5 m (not 4): the ring at 2.2 m with focal_px 420 then sees every corner of the default
    #: 3 x 3 x 2.4 m volume with >= 3 px to spare (bench.sensing.cameras.volume_margin_px)
    radius_m: float = field(default=4.5, metadata=_r(0.5, 50.0))
    height_m: float = field(default=2.2, metadata=_r(0.0, 20.0))
    #: point every ring camera looks at; empty: the centre of the capture volume
    target: tuple[float, ...] = ()
    #: explicit camera centres and targets for layout = "list" (count of each = count)
    positions: tuple[tuple[float, ...], ...] = ()
    targets: tuple[tuple[float, ...], ...] = ()
    #: image size in pixels (the paper's: 640 x 480) and focal length in pixels (fx = fy)
    width: int = field(default=640, metadata=_r(16, 8192))
    height: int = field(default=480, metadata=_r(16, 8192))
    focal_px: float = field(default=420.0, metadata=_r(10.0, 100000.0))
    #: the calibration handed to the tracker (render uses the true cameras): true (exact), perturbed (with
    #: the seeded error below), charuco (estimated from ChArUco board images, bench.sensing.calibration)
    calibration: str = field(default="true", metadata={"choices": ("true", "perturbed", "charuco")})
    #: perturbed: each camera turned by exactly this angle and moved by exactly this distance (seeded directions)
    rotation_error_deg: float = field(default=0.0, metadata=_r(0.0, 45.0))
    translation_error_mm: float = field(default=0.0, metadata=_r(0.0, 1000.0))
    #: lens distortion of every true camera, OpenCV's [k1, k2, p1, p2, k3]; renders are distorted through it
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SilhouettesConfig:
    """How the silhouettes handed to the tracker are made from the rendered masks."""

    #: exact: the rendered mask; noisy: with the seeded noise below; bgsub: background subtraction
    #: of the studio's colour images ([studio]; needs libLLVM 19, README "Colour sensing")
    mode: str = field(default="exact", metadata={"choices": ("exact", "noisy", "bgsub")})
    #: noisy: boundary erosion/dilation of up to this many pixels
    boundary_px: int = field(default=0, metadata=_r(0, 50))
    #: noisy: fraction of pixels flipped (salt and pepper)
    salt_pepper_rate: float = field(default=0.0, metadata=_r(0.0, 0.5))
    #: noisy: number of random holes per image and their radius
    holes: int = field(default=0, metadata=_r(0, 100))
    hole_radius_px: int = field(default=6, metadata=_r(1, 200))
    #: noisy: drop this body part from the silhouette of camera `drop_camera` ("" = none)
    drop_part: str = ""
    drop_camera: int = field(default=0, metadata=_r(0, 15))
    # --- bgsub (issue 15): OpenCV's subtractor primed on the empty studio, then morphology
    #: bgsub: cv2.createBackgroundSubtractorMOG2 or ...KNN
    bgsub_method: str = field(default="mog2", metadata={"choices": ("mog2", "knn")})
    #: bgsub: mark shadows (pixels darker than the background, same chroma) as background
    bgsub_shadows: bool = True
    #: bgsub: MOG2's varThreshold (squared Mahalanobis distance) or KNN's dist2Threshold;
    #: 0: OpenCV's default (16, 400)
    bgsub_threshold: float = field(default=0.0, metadata=_r(0.0, 10000.0))
    #: bgsub: MOG2's Gaussians per pixel (OpenCV's default 5); the primed studio is static, and
    #: one fits it (measured: the same IoU as 5, in about half the time)
    bgsub_mixtures: int = field(default=1, metadata=_r(1, 10))
    #: bgsub: a shadow is at least this fraction of the background's brightness (OpenCV's tau)
    bgsub_shadow_ratio: float = field(default=0.5, metadata=_r(0.0, 1.0))
    #: bgsub: the model's learning rate per frame after priming (0: frozen)
    bgsub_learning_rate: float = field(default=0.0, metadata=_r(0.0, 1.0))
    #: bgsub: empty-studio frames (fresh sensor noise each) the model is primed on
    bgsub_prime_frames: int = field(default=10, metadata=_r(1, 500))
    #: bgsub: radius (px) of the opening (removes specks); 0: none
    bgsub_open_px: int = field(default=1, metadata=_r(0, 20))
    #: bgsub: radius (px) of the closing after it (fills gaps, and those between arm and torso); 0: none
    bgsub_close_px: int = field(default=0, metadata=_r(0, 20))


@dataclass(frozen=True)
class VoxelsConfig:
    """The visual hull grid."""

    #: voxel edge length (mm)
    size_mm: float = field(default=25.0, metadata=_r(5.0, 200.0))
    #: [[xmin, ymin, zmin], [xmax, ymax, zmax]] in metres: the capture volume
    bounds: tuple[tuple[float, ...], ...] = ((-1.5, -1.5, 0.0), (1.5, 1.5, 2.4))
    #: a voxel is occupied when seen inside the silhouette by at least this many cameras;
    #: 0 means all cameras
    min_views: int = field(default=0, metadata=_r(0, 16))
    #: carve with the static seat's per-camera image masks (occluded pixels do not carve; false: naive)
    occluder_masks: bool = True
    #: remove specks from each silhouette before carving (tracker.silhouettes): foreground
    #: components and enclosed holes smaller than one voxel's footprint in that camera
    #: (false: carve the silhouettes as given)
    remove_specks: bool = True
    #: the most a camera's silhouette boundary may be offset (eroded or dilated as a whole, px):
    #: each camera's offset is estimated against the others and undone before carving
    #: (tracker.boundary_offsets; 0: carve the silhouettes as they are)
    boundary_offset_px: float = field(default=0.0, metadata=_r(0.0, 16.0))


@dataclass(frozen=True)
class RenderConfig:
    """Mitsuba settings."""

    #: Mitsuba variant; cuda_ad_rgb falls back to llvm_ad_rgb, that to scalar_rgb (warned)
    variant: str = field(default="llvm_ad_rgb",
                         metadata={"choices": ("llvm_ad_rgb", "cuda_ad_rgb", "scalar_rgb")})
    #: render the seat of a sitting motion (an occluder)
    show_seat: bool = True


#: the studio's default clothing colour (linear RGB reflectance) per part
DEFAULT_CLOTHING = {"torso": (0.10, 0.25, 0.60), "head": (0.70, 0.50, 0.38),
                    "l_upper_arm": (0.10, 0.25, 0.60), "r_upper_arm": (0.10, 0.25, 0.60),
                    "l_lower_arm": (0.70, 0.50, 0.38), "r_lower_arm": (0.70, 0.50, 0.38),
                    "l_thigh": (0.30, 0.08, 0.06), "r_thigh": (0.30, 0.08, 0.06),
                    "l_calf": (0.30, 0.08, 0.06), "r_calf": (0.30, 0.08, 0.06)}


@dataclass(frozen=True)
class StudioConfig:
    """The colour studio Mitsuba renders (bench.sensing.studio): images/cam<i>/<frame>.png, and
    the input of silhouettes.mode = "bgsub". Colours are linear RGB reflectances in [0, 1]."""

    #: render the colour images even when silhouettes.mode is not bgsub (bgsub always renders them)
    images: bool = False
    #: Mitsuba integrator: direct (one bounce, fast) or path (max_depth 3)
    integrator: str = field(default="direct", metadata={"choices": ("direct", "path")})
    #: samples per pixel
    spp: int = field(default=2, metadata=_r(1, 1024))
    #: clothing colour per part (parts not named keep DEFAULT_CLOTHING)
    clothing: dict[str, tuple[float, ...]] = field(default_factory=dict)
    #: the floor's two checker colours [[r, g, b], [r, g, b]]
    floor_colours: tuple[tuple[float, ...], ...] = ((0.45, 0.45, 0.42), (0.30, 0.30, 0.28))
    #: the edge of the floor's checker squares (m)
    floor_tile_m: float = field(default=0.5, metadata=_r(0.01, 10.0))
    #: the four walls' two checker colours [[r, g, b], [r, g, b]]
    wall_colours: tuple[tuple[float, ...], ...] = ((0.55, 0.52, 0.45), (0.50, 0.47, 0.40))
    #: the edge of the walls' checker squares (m)
    wall_tile_m: float = field(default=0.25, metadata=_r(0.01, 10.0))
    #: the walls' distance from the capture volume's centre (m; behind the cameras)
    wall_distance_m: float = field(default=6.0, metadata=_r(0.5, 100.0))
    #: the walls' height (m)
    wall_height_m: float = field(default=4.0, metadata=_r(0.5, 100.0))
    #: the position (m) of the point light casting the shadows
    light_position: tuple[float, ...] = (1.0, -0.8, 3.6)
    #: its intensity (W/sr, Mitsuba units)
    light_intensity: float = field(default=20.0, metadata=_r(0.0, 1e6))
    #: uniform ambient radiance, unoccluded (lights the shadows: on the floor below the light
    #: about as much as the point light does, so a shadow keeps about half its brightness)
    ambient: float = field(default=0.6, metadata=_r(0.0, 100.0))
    #: slow illumination change: the point light's intensity times 1 + this * t (t in s)
    illumination_change_per_s: float = field(default=0.0, metadata=_r(-0.5, 0.5))
    #: sensor noise: standard deviation of seeded Gaussian noise added to the 8-bit values
    noise_std: float = field(default=2.0, metadata=_r(0.0, 100.0))


@dataclass(frozen=True)
class ScoringConfig:
    """What the bench scores (the bench decides, never the tracker's mode)."""

    #: the first scored frame: every frame from it to the end is scored whatever the tracker's
    #: mode (1 = every frame but the first, the one acquisition sees with no past)
    from_frame: int = field(default=1, metadata=_r(0, 100000))
    #: score the paper's acquisition head finder on every scored frame, run over the whole
    #: volume independently of tracking (head_found_rate_acquisition; costs one finder per frame)
    acquisition_head: bool = True


@dataclass(frozen=True)
class Scenario:
    """One fully resolved scenario."""

    #: the scenario's name (run folders are named after it)
    name: str = "scenario"
    #: one line for the reports
    description: str = ""
    #: every random draw of the run (subject, motion, calibration error, noise) comes from it
    seed: int = field(default=0, metadata=_r(0, 2**63 - 1))
    #: number of frames captured
    frames: int = field(default=100, metadata=_r(1, 100000))
    #: capture rate, frames per second (the paper captured at 5-10)
    fps: float = field(default=10.0, metadata=_r(5.0, 60.0))
    subject: SubjectConfig = field(default_factory=SubjectConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    cameras: CamerasConfig = field(default_factory=CamerasConfig)
    silhouettes: SilhouettesConfig = field(default_factory=SilhouettesConfig)
    voxels: VoxelsConfig = field(default_factory=VoxelsConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    studio: StudioConfig = field(default_factory=StudioConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    #: the file it was loaded from (not part of the resolved scenario)
    source: str = field(default="", compare=False, metadata={"internal": True})


# ----------------------------------------------------------------------------- validation

def _motion_from_dict(d: Mapping, where: str, base_dir: Path | None) -> MotionConfig:
    d = dict(d)
    kind = d.pop("kind", MotionConfig.kind)
    if not isinstance(kind, str):
        raise ScenarioError(f"motion.kind must be a string, got {describe(kind)} ({where})")
    if kind not in motion_kinds():
        raise ScenarioError(f"motion.kind must be one of {sorted(motion_kinds())}, got {kind!r} ({where})")
    common = {k: d.pop(k) for k in ("acquisition", "acquisition_s") if k in d}
    base = validate_dataclass(MotionConfig, common, "motion", where)
    params = validate_dataclass(params_class(kind), d, "motion", where, base_dir)
    return dataclasses.replace(base, kind=kind, params=params)


#: the calibration error keys, which ``cameras.calibration = "perturbed"`` uses
_PERTURBATION_KEYS = ("rotation_error_deg", "translation_error_mm")


def _calibration_of_old_files(d: dict) -> None:
    """A file from before ``cameras.calibration`` that sets a calibration error meant a perturbed
    calibration: it says so now (resolved files name the calibration)."""
    cams = d.get("cameras")
    if isinstance(cams, Mapping) and "calibration" not in cams and any(cams.get(k) for k in _PERTURBATION_KEYS):
        d["cameras"] = {**cams, "calibration": "perturbed"}


def scenario_from_dict(d: Mapping, where: str = "<dict>", base_dir: Path | None = None) -> Scenario:
    """Returns the validated Scenario of a TOML-shaped dict; where names the file, base_dir
    is the folder relative paths in it are relative to."""
    d = dict(d)
    _calibration_of_old_files(d)
    motion = d.pop("motion", {})
    if not isinstance(motion, Mapping):
        raise ScenarioError(f"motion must be a table, got {describe(motion)} ({where})")
    s = validate_dataclass(Scenario, d, "", where)
    s = dataclasses.replace(s, motion=_motion_from_dict(motion, where, base_dir), source=str(where))
    _check_cross(s, where)
    return s


def _check_name(s: Scenario, where: str) -> None:
    if len(s.name) > MAX_NAME or not s.name.strip():
        raise ScenarioError(f"name must be 1 to {MAX_NAME} characters, got {len(s.name)} ({where})")
    ctrl = next((c for c in s.name if ord(c) < 32 or ord(c) == 127), None)
    if ctrl is not None:
        raise ScenarioError(f"name must not hold control characters, got {ctrl!r} in {describe(s.name)} ({where})")


def _check_subject(s: Scenario, where: str) -> None:
    for k, mm in s.subject.length_mm.items():
        if k not in LENGTH_KEYS:
            raise ScenarioError(f"subject.length_mm.{k} is not a segment; expected one of {sorted(LENGTH_KEYS)} "
                                f"({where})")
        if not 10.0 <= mm <= 1500.0:
            raise ScenarioError(f"subject.length_mm.{k} must be in [10, 1500] mm, got {describe(mm)} ({where})")


def _check_silhouettes(s: Scenario, where: str) -> None:
    sc = s.silhouettes
    if sc.drop_part and sc.drop_part not in PART_NAMES:
        raise ScenarioError(f"silhouettes.drop_part must be one of {list(PART_NAMES)} or \"\", got "
                            f"{sc.drop_part!r} ({where})")
    if sc.drop_part and sc.drop_camera >= s.cameras.count:
        raise ScenarioError(f"silhouettes.drop_camera must be below cameras.count = {s.cameras.count}, got "
                            f"{sc.drop_camera} ({where})")


def _check_studio(s: Scenario, where: str) -> None:
    st = s.studio
    for k, rgb in st.clothing.items():
        if k not in PART_NAMES:
            raise ScenarioError(f"studio.clothing.{k} is not a part; expected one of {list(PART_NAMES)} ({where})")
        if len(rgb) != 3 or not all(0.0 <= v <= 1.0 for v in rgb):
            raise ScenarioError(f"studio.clothing.{k} must be [r, g, b] in [0, 1], got {describe(list(rgb))} "
                                f"({where})")
    for key in ("floor_colours", "wall_colours"):
        rows = getattr(st, key)
        if len(rows) != 2 or any(len(r) != 3 or not all(0.0 <= v <= 1.0 for v in r) for r in rows):
            raise ScenarioError(f"studio.{key} must be two colours [[r, g, b], [r, g, b]] in [0, 1], got "
                                f"{describe(rows)} ({where})")
    if len(st.light_position) != 3:
        raise ScenarioError(f"studio.light_position must be [x, y, z], got {describe(st.light_position)} ({where})")
    if st.images or s.silhouettes.mode == "bgsub":
        # the walls stand around the volume's centre: a camera outside them sees a wall's back
        centre = volume_center(s.voxels.bounds)
        for i, cam in enumerate(make_rig(s.cameras, s.voxels.bounds)):
            if np.max(np.abs(cam.center[:2] - centre[:2])) >= st.wall_distance_m:
                raise ScenarioError(f"camera {i} (at {np.round(cam.center, 3).tolist()} m) stands outside the "
                                    f"studio's walls (studio.wall_distance_m = {st.wall_distance_m} from the "
                                    f"volume's centre): move the walls out or the camera in ({where})")


def _check_rig(s: Scenario, where: str) -> None:
    """Refuses a rig with a camera inside the capture volume or with part of the volume behind
    a camera: it cannot see the volume, and the hull (every camera must see a voxel) would
    be carved from what it happens to see. (A volume that is only partly inside an image is
    allowed, and said in checks.json, the report and on the console: ``bench.sensing.cameras.rig_view``.)"""
    c = s.cameras
    if c.layout == "list":
        for i, (p, t) in enumerate(zip(c.positions, c.targets)):
            if np.linalg.norm(np.subtract(p, t)) < 1e-9:
                raise ScenarioError(f"cameras.targets[{i}] must differ from cameras.positions[{i}], got both "
                                    f"{list(p)} ({where})")
    key = "cameras.radius_m / cameras.height_m" if c.layout == "ring" else "cameras.positions"
    lo, hi = np.asarray(s.voxels.bounds[0], float), np.asarray(s.voxels.bounds[1], float)
    corners = volume_corners(s.voxels.bounds)
    for i, cam in enumerate(make_rig(c, s.voxels.bounds)):
        centre = cam.center
        if np.all(centre > lo) and np.all(centre < hi):
            raise ScenarioError(f"camera {i} stands inside the capture volume (at {np.round(centre, 3).tolist()} m, "
                                f"voxels.bounds {list(map(list, s.voxels.bounds))}): it cannot see the volume; "
                                f"move it out ({key}) ({where})")
        _, z = cam.project(corners)
        if np.any(z <= 0):
            raise ScenarioError(f"camera {i} (at {np.round(centre, 3).tolist()} m) has part of the capture volume "
                                f"behind it: it cannot see the volume; move or aim it ({key}) ({where})")


#: largest |k1|, |k2|, |k3| and |p1|, |p2| of cameras.distortion
_MAX_RADIAL, _MAX_TANGENTIAL = 2.0, 0.05


def _check_calibration(s: Scenario, where: str) -> None:
    """Refuses a calibration error without the perturbed calibration, and a distortion that is
    not five bounded coefficients or that folds over (the distorted radius must grow with the
    true one out to 1.5 times the image corner's radius, or two rays share a pixel)."""
    c = s.cameras
    for k in _PERTURBATION_KEYS:
        if getattr(c, k) and c.calibration != "perturbed":
            raise ScenarioError(f"cameras.{k} applies only to cameras.calibration = \"perturbed\", got "
                                f"{getattr(c, k)} with calibration {c.calibration!r}; set the calibration to "
                                f"\"perturbed\" or the error to 0 ({where})")
    d = c.distortion
    if len(d) != 5:
        raise ScenarioError(f"cameras.distortion must be 5 numbers [k1, k2, p1, p2, k3], got {describe(list(d))} "
                            f"({where})")
    k1, k2, p1, p2, k3 = d
    if max(abs(k1), abs(k2), abs(k3)) > _MAX_RADIAL or max(abs(p1), abs(p2)) > _MAX_TANGENTIAL:
        raise ScenarioError(f"cameras.distortion must have |k1|, |k2|, |k3| <= {_MAX_RADIAL} and |p1|, |p2| <= "
                            f"{_MAX_TANGENTIAL}, got {list(d)} ({where})")
    r_corner = math.hypot(c.width / 2, c.height / 2) / c.focal_px
    r2 = np.linspace(0.0, (1.5 * r_corner) ** 2, 200)
    if np.any(1 + 3 * k1 * r2 + 5 * k2 * r2 ** 2 + 7 * k3 * r2 ** 3 <= 0):
        raise ScenarioError(f"cameras.distortion {list(d)} folds over inside the image (the distorted radius stops "
                            f"growing before 1.5 times the corner's, {1.5 * r_corner:.2f} focal lengths): two "
                            f"directions would share a pixel; use smaller coefficients ({where})")


def _check_cross(s: Scenario, where: str) -> None:
    _check_name(s, where)
    b = s.voxels.bounds
    if len(b) != 2 or any(len(r) != 3 for r in b) or any(b[0][i] >= b[1][i] for i in range(3)):
        raise ScenarioError(f"voxels.bounds must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] with min < max, "
                            f"got {describe(b)} ({where})")
    c = s.cameras
    if c.target and len(c.target) != 3:
        raise ScenarioError(f"cameras.target must be [x, y, z], got {describe(c.target)} ({where})")
    if c.layout == "list":
        for key, rows in (("positions", c.positions), ("targets", c.targets)):
            if len(rows) != c.count or any(len(r) != 3 for r in rows):
                raise ScenarioError(f"cameras.{key} must be {c.count} points [x, y, z] for layout 'list', "
                                    f"got {describe(rows)} ({where})")
    if s.voxels.min_views > c.count:
        raise ScenarioError(f"voxels.min_views must be at most cameras.count = {c.count}, "
                            f"got {s.voxels.min_views} ({where})")
    t = s.tracker
    if t.head_min_diameter_m >= t.head_max_diameter_m:
        raise ScenarioError(f"tracker.head_min_diameter_m must be below tracker.head_max_diameter_m, got "
                            f"{t.head_min_diameter_m} >= {t.head_max_diameter_m} ({where})")
    _check_subject(s, where)
    _check_silhouettes(s, where)
    _check_studio(s, where)
    _check_calibration(s, where)
    _check_rig(s, where)


def load_scenario(path, sets: list[str] | tuple[str, ...] = (), overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Returns the validated scenario of a TOML file, with ``--set`` items and overrides."""
    path = Path(path)
    d = read_toml(path)
    o = dict(overrides or {})
    for item in sets:
        k, v = parse_set(item)
        o[k] = v
    where = f"{path} with --set" if o else str(path)
    s = scenario_from_dict(apply_overrides(d, o, where), where, path.resolve().parent)
    return dataclasses.replace(s, source=str(path))


# ----------------------------------------------------------------------------- writing

def scenario_to_dict(s: Scenario) -> dict:
    """Returns the TOML-shaped dict of a scenario (motion params flattened into [motion])."""
    d = plain(s)
    m = d.pop("motion")
    params = m.pop("params", None) or {}
    d["motion"] = {**m, **params}
    return d


def scenario_to_toml(s: Scenario) -> str:
    """Returns the fully resolved scenario as TOML text that loads back to the same Scenario."""
    d = scenario_to_dict(s)
    lines = [f"{k} = {toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def scenario_hash(s: Scenario, n: int = 10) -> str:
    """Returns a short hash of the resolved scenario (same content, same hash)."""
    blob = json.dumps(scenario_to_dict(s), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:n]
