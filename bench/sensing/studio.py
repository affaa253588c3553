"""The colour studio: what a real camera of the rig would record, rendered with Mitsuba 3.

The scene (``[studio]``, bench.scenario.StudioConfig): a checkered floor at z = 0 and four
checkered walls around the volume's centre (``twosided`` diffuse), a point light that casts
hard shadows on the floor, an ambient light filling them, and the humanoid's geoms
(the same objects as the ray-cast silhouettes, bench.sensing.render) in a diffuse clothing
colour per part; the seat, when rendered, is part of the studio (it is in the empty studio too).
Each camera is rendered with the ``direct`` or ``path`` integrator at ``studio.spp`` samples
per pixel (a box filter over the pixel, independent sampler seeded per scenario, frame and
camera), converted to 8-bit sRGB, and seeded Gaussian sensor noise (``noise_std``, in 8-bit
units) is added. The point light's intensity follows ``1 + illumination_change_per_s * t``.

The ambient light is uniform and unoccluded: ``ambient`` times each pixel's albedo (Mitsuba's
``aov`` integrator, the same pixel samples), added to the point light's render. It is what a
Lambertian surface under a constant sky reflects without occlusion; lit by a ``constant``
emitter instead, a few samples per pixel came out speckled far beyond any sensor noise
(measured: at 2 spp the floor's 8-bit values spread by tens), which no background model
separates from a person.

``StudioRenderer.empty(...)`` renders the studio without the person (the background plates
a background subtractor is primed on). The ray-cast silhouettes stay the exact reference.

Colour on ``llvm_ad_rgb`` needs libLLVM >= 19 (bench.sensing.llvm.require_colour: one line
saying what to install otherwise); ``cuda_ad_rgb`` is used when asked for (``render.variant``)
and a CUDA device is present.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from bench.errors import InputError
from bench.scenario import DEFAULT_CLOTHING
from bench.sensing.llvm import require_colour
from bench.sensing.render import (SEAT, geom_objects, mitsuba_modules, mitsuba_sensor, select_variant,
                                  set_geom_transforms)
from tracker.cameras import Camera

__all__ = ["StudioRenderer", "studio_renders", "check_colour", "linear_to_srgb8", "SEAT_COLOUR"]

#: the seat's colour (linear RGB reflectance)
SEAT_COLOUR = (0.35, 0.22, 0.12)


def studio_renders(scenario) -> bool:
    """Returns whether a run of the scenario renders the colour studio."""
    return bool(scenario.studio.images or scenario.silhouettes.mode == "bgsub")


def check_colour(scenario) -> None:
    """Raises InputError (one line: what to install) when the scenario renders the studio and
    this machine cannot: call it before a run writes anything."""
    if studio_renders(scenario):
        mitsuba_modules()          # first: the libLLVM is chosen before drjit is imported
        if select_variant(scenario.render.variant) == "llvm_ad_rgb":
            require_colour()


def linear_to_srgb8(rgb: np.ndarray) -> np.ndarray:
    """Returns linear RGB in [0, 1] (any shape) as 8-bit sRGB (IEC 61966-2-1), clipped."""
    x = np.clip(np.asarray(rgb, np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(255.0 * s).astype(np.uint8)


def _diffuse(rgb) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [float(v) for v in rgb]}}


def _checker(colours, edge_m: float, extent_m: tuple[float, float]) -> dict:
    """Returns a two-sided diffuse checkerboard for a rectangle of half-extents extent_m whose
    squares are edge_m wide (Mitsuba's checkerboard has squares of 1/2 in uv; a rectangle's
    uv spans [0, 1] over its full width)."""
    su, sv = (2 * e / (2 * edge_m) for e in extent_m)
    tex = {"type": "checkerboard", "color0": {"type": "rgb", "value": [float(v) for v in colours[0]]},
           "color1": {"type": "rgb", "value": [float(v) for v in colours[1]]}}
    mi, _ = mitsuba_modules()
    tex["to_uv"] = mi.ScalarTransform4f().scale([su, sv, 1.0])
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": tex}}


class StudioRenderer:
    """Colour images of the humanoid's geoms in the studio, seen by a fixed rig.

    cameras : the true cameras (undistorted, square pixels), each W x H; geoms : the
    humanoid's GeomInfo; visible : (G,) bool, geoms in the scene (a hidden seat); studio :
    bench.scenario.StudioConfig; centre : (3,) the point the walls stand around (the volume's
    centre); seed : the scenario seed (Monte Carlo sampling and sensor noise); variant : the
    requested Mitsuba variant (render.variant); person : False leaves every geom but the seat
    out (the empty studio).
    """

    def __init__(self, cameras: Sequence[Camera], width: int, height: int, geoms, studio, centre, seed: int,
                 variant: str = "llvm_ad_rgb", visible: Sequence[bool] | None = None, person: bool = True):
        mi, dr = mitsuba_modules()
        self.variant = select_variant(variant)
        if self.variant == "llvm_ad_rgb":
            require_colour()
        mi.set_variant(self.variant)
        self._mi = mi
        self.studio, self.seed = studio, int(seed)
        self.width, self.height, self.n_cameras = int(width), int(height), len(cameras)
        self.geoms = tuple(geoms)
        vis = np.ones(len(self.geoms), bool) if visible is None else np.asarray(visible, bool)
        if not person:
            vis = vis & np.array([g.part == SEAT for g in self.geoms], bool)
        clothing = {**DEFAULT_CLOTHING, **studio.clothing}
        c = np.asarray(centre, float)
        D, Hw = float(studio.wall_distance_m), float(studio.wall_height_m)

        scene: dict = {"type": "scene"}
        scene["integrator"] = ({"type": "direct"} if studio.integrator == "direct"
                               else {"type": "path", "max_depth": 3})
        scene["floor"] = {"type": "rectangle",
                          "to_world": mi.ScalarTransform4f().translate([c[0], c[1], 0.0]).scale([D, D, 1.0]),
                          "bsdf": _checker(studio.floor_colours, studio.floor_tile_m, (D, D))}
        for k, az in enumerate((0.0, 90.0, 180.0, 270.0)):
            # a rectangle's normal is +z: turned to face the centre from azimuth az at distance D
            T = (mi.ScalarTransform4f().translate([c[0], c[1], Hw / 2]).rotate([0, 0, 1], az)
                 .translate([D, 0.0, 0.0]).rotate([0, 1, 0], -90.0).scale([Hw / 2, D, 1.0]))
            scene[f"wall{k}"] = {"type": "rectangle", "to_world": T,
                                 "bsdf": _checker(studio.wall_colours, studio.wall_tile_m, (Hw / 2, D))}
        scene["light"] = {"type": "point", "position": [float(v) for v in studio.light_position],
                          "intensity": {"type": "rgb", "value": float(studio.light_intensity)}}
        self._keys: list[list[str]] = []
        for gi, g in enumerate(self.geoms):
            if not vis[gi]:
                self._keys.append([])
                continue
            colour = SEAT_COLOUR if g.part == SEAT else clothing[g.part]
            objs = geom_objects(f"g{gi}", g.type, g.size, _diffuse(colour))
            scene.update(objs)
            self._keys.append([k for k in objs if not k.endswith("__group")])
        for i, cam in enumerate(cameras):
            if (cam.width, cam.height) != (width, height):
                raise ValueError(f"camera {i} is {cam.width}x{cam.height}, expected {width}x{height}")
            sensor = mitsuba_sensor(cam)
            sensor["sampler"] = {"type": "independent", "sample_count": int(studio.spp)}
            scene[f"camera{i}"] = sensor
        try:
            self.scene = mi.load_dict(scene)
        except RuntimeError as e:
            raise InputError(f"the studio scene could not be built ([studio]): {str(e).splitlines()[0][:200]}") \
                from None
        self.params = mi.traverse(self.scene)
        self._light_key = "light.intensity.value"
        self._albedo = mi.load_dict({"type": "aov", "aovs": "albedo:albedo"}) if studio.ambient > 0 else None

    def _rng(self, stream: int, index: int, cam: int) -> np.random.Generator:
        """The generator of one camera's draw: stream 0 a frame's pixel samples, 1 its sensor
        noise, 2 the sensor noise of the index-th empty-studio priming frame."""
        return np.random.default_rng((self.seed, 0x57D10, stream, int(index), cam))

    def render(self, xpos: np.ndarray, xmat: np.ndarray, frame: int, time_s: float) -> np.ndarray:
        """Returns (C, H, W, 3) uint8 sRGB images of the geoms posed at xpos (G, 3), xmat
        (G, 3, 3) at time time_s (the illumination change), with frame's sensor noise."""
        self.pose(xpos, xmat, time_s)
        return self.noisy(np.stack([self.render_linear(i, frame) for i in range(self.n_cameras)]), 1, frame)

    def pose(self, xpos: np.ndarray, xmat: np.ndarray, time_s: float) -> None:
        """Moves the geoms to xpos (G, 3), xmat (G, 3, 3) and sets the light of time time_s (s)."""
        if any(self._keys):
            set_geom_transforms(self._mi, self.params, self.geoms, self._keys, np.asarray(xpos, float),
                                np.asarray(xmat, float).reshape(-1, 3, 3))
        gain = max(0.0, 1.0 + self.studio.illumination_change_per_s * float(time_s))
        self.params[self._light_key] = type(self.params[self._light_key])(self.studio.light_intensity * gain)
        self.params.update()

    def plates(self, n: int, xpos: np.ndarray, xmat: np.ndarray, time_s: float = 0.0):
        """Yields n frames (C, H, W, 3) uint8 of the scene posed at xpos, xmat (the seat; an
        empty studio has no person) at time_s: one render, each frame with its own sensor
        noise (the frames a background model is primed on)."""
        self.pose(xpos, xmat, time_s)
        linear = np.stack([self.render_linear(i, 0) for i in range(self.n_cameras)])
        for k in range(int(n)):
            yield self.noisy(linear, 2, k)

    def render_linear(self, cam: int, frame: int) -> np.ndarray:
        """Returns camera cam's (H, W, 3) linear RGB render of the scene as posed last."""
        mi, spp = self._mi, int(self.studio.spp)
        seed = int(self._rng(0, frame, cam).integers(0, 2**31 - 1))
        img = np.asarray(mi.render(self.scene, sensor=cam, spp=spp, seed=seed))[..., :3]
        if self._albedo is not None:      # the ambient light: same seed, so the same pixel samples
            img = img + self.studio.ambient * np.asarray(mi.render(self.scene, sensor=cam, integrator=self._albedo,
                                                                   spp=spp, seed=seed))[..., :3]
        return img

    def noisy(self, linear: np.ndarray, stream: int, index: int) -> np.ndarray:
        """Returns (C, H, W, 3) linear renders as 8-bit sRGB with seeded sensor noise (_rng's
        stream and index: a frame's or a priming frame's)."""
        img = linear_to_srgb8(linear)
        if self.studio.noise_std <= 0:
            return img
        out = np.empty_like(img)
        for c in range(len(img)):
            n = self._rng(stream, index, c).normal(0.0, self.studio.noise_std, img[c].shape)
            out[c] = np.clip(np.round(img[c] + n), 0, 255).astype(np.uint8)
        return out
