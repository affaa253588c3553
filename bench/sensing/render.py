"""Mitsuba 3 silhouettes of the humanoid: which pixels the person covers, and which part.

The scene is built once per sequence from the humanoid's geoms (MuJoCo size conventions):
a sphere is Mitsuba's ``sphere``; a capsule a ``cylinder`` plus two ``sphere`` caps; an
ellipsoid an ``instance`` of its own ``shapegroup`` holding a unit-sphere triangle mesh (an
instance may scale non-uniformly, a sphere may not; see ``_unit_sphere_mesh`` for why not
the analytic sphere); a box an instance of a unit ``cube``. Per frame only
the ``to_world`` transforms change (``mi.traverse`` + ``params.update()``), never a reload.
Triangle meshes are avoided on purpose: here updating one mesh's vertices costs ~4 ms per
mesh in ``params.update()``, a transform ~0.2 ms.

Cameras are Mitsuba ``perspective`` sensors converted from OpenCV (``../shared/TECH-NOTES.md``).
On the JIT variants each pixel's ray is generated once by ``sensor.sample_ray`` at the pixel
centre, all cameras in one batch, and each frame is one ``scene.ray_intersect_preliminary``
of the rays that can meet a geom: those of the pixels inside each camera's image of the posed
geoms' bounding box (``_box_pixels``; a ray that meets a geom meets it inside the box, so the
others hit nothing and are not traced: the person covers a few per cent of each view); the hit shape
(or instance) pointer, mapped at run time to the geom, gives the part. The scalar fallback renders each camera with the ``aov`` integrator instead.

A pixel is silhouette when the first surface its centre ray meets belongs to the person;
the seat (part "seat") occludes the person but is not silhouette.
The capture pipeline that uses it (render, silhouettes, carve, voxel truth, files) is
``bench.sensing.capture``.

A process keeps the few scenes it built last (``cached_renderer``): the scene depends on the
cameras, the image size, the variant and the geoms' types, parts and visibility, not on their
sizes or poses (both are in the ``to_world`` set every frame), so the runs of one sweep worker
build it and trace its rays once, whatever their subjects and seeds.
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
from scipy.spatial import ConvexHull

from bench.sensing.geom_voxels import geom_aabb
from bench.sensing.llvm import prepare_environment
from tracker.body import PART_NAMES
from tracker.cameras import Camera

__all__ = ["Renderer", "cached_renderer", "choose_variant", "select_variant", "mitsuba_sensor", "mitsuba_modules",
           "geom_objects", "set_geom_transforms", "SEAT"]

#: the part name of the occluding seat geom
SEAT = "seat"
_PART_INDEX = {p: i for i, p in enumerate(PART_NAMES)}


def mitsuba_modules():
    """Returns the modules (mitsuba, drjit)."""
    # imported on first use: they take ~1 s to import and only rendering needs them; the
    # libLLVM Dr.Jit loads is chosen before (colour needs >= 19, bench.sensing.llvm)
    prepare_environment()
    import drjit
    import mitsuba
    return mitsuba, drjit


def choose_variant(requested: str, has_llvm: bool, has_cuda: bool) -> tuple[str, str | None]:
    """Returns (variant, warning or None): the Mitsuba variant to use for the requested one.

    cuda_ad_rgb falls back to llvm_ad_rgb without CUDA, llvm_ad_rgb to scalar_rgb without
    LLVM (each with a warning); scalar_rgb is always available.
    """
    if requested not in ("llvm_ad_rgb", "cuda_ad_rgb", "scalar_rgb"):
        raise ValueError(f"render.variant must be llvm_ad_rgb, cuda_ad_rgb or scalar_rgb, got {requested!r}")
    if requested == "cuda_ad_rgb":
        if has_cuda:
            return requested, None
        if has_llvm:
            return "llvm_ad_rgb", "cuda_ad_rgb asked for but no CUDA device: rendering with llvm_ad_rgb"
        return "scalar_rgb", "cuda_ad_rgb asked for but neither CUDA nor LLVM is available: rendering with scalar_rgb (slow)"
    if requested == "llvm_ad_rgb" and not has_llvm:
        return "scalar_rgb", ("llvm_ad_rgb asked for but no LLVM library was found (set DRJIT_LIBLLVM_PATH): "
                              "rendering with scalar_rgb (slow)")
    return requested, None


def select_variant(requested: str = "llvm_ad_rgb") -> str:
    """Returns the variant to use on this machine (choose_variant with probed backends),
    warning (warnings.warn) when it is not the requested one."""
    mi, dr = mitsuba_modules()
    avail = set(mi.variants())

    def has(backend, variant):
        if variant not in avail:
            return False
        try:
            return bool(dr.has_backend(backend))
        except Exception:       # a backend whose library fails to load is simply absent
            return False

    variant, warning = choose_variant(requested, has(dr.JitBackend.LLVM, "llvm_ad_rgb"),
                                      has(dr.JitBackend.CUDA, "cuda_ad_rgb"))
    if warning:
        warnings.warn(warning, RuntimeWarning, stacklevel=2)
    return variant


def mitsuba_sensor(cam: Camera) -> dict:
    """Returns the Mitsuba ``perspective`` sensor dict of an undistorted OpenCV camera.

    fov = 2 atan(W / (2 fx)) along x; principal point offsets (W/2 - (cx + 0.5)) / W and
    (H/2 - (cy + 0.5)) / H; to_world = inverse([R | t]) · diag(-1, -1, 1, 1) (Mitsuba's camera
    looks along +z with +x left and +y up). A box filter and a non-jittered 1-sample
    stratified sampler put each pixel's one sample at its centre.
    """
    mi, _ = mitsuba_modules()
    K, W, H = cam.K, cam.width, cam.height
    if np.any(cam.dist != 0):
        raise ValueError("the renderer needs undistorted cameras (distortion_coefficients all zero)")
    if not np.isclose(K[0, 0], K[1, 1]) or K[0, 1] != 0:
        raise ValueError(f"the renderer needs square pixels without skew, got camera_matrix {K.tolist()}")
    T_cam_world = np.eye(4)
    T_cam_world[:3, :3] = cam.R_cam_world
    T_cam_world[:3, 3] = cam.t_cam_world
    to_world = np.linalg.inv(T_cam_world) @ np.diag([-1.0, -1.0, 1.0, 1.0])
    return {
        "type": "perspective",
        "fov": float(np.degrees(2 * np.arctan(W / (2 * K[0, 0])))),
        "fov_axis": "x",
        "principal_point_offset_x": float((W / 2 - (K[0, 2] + 0.5)) / W),
        "principal_point_offset_y": float((H / 2 - (K[1, 2] + 0.5)) / H),
        "near_clip": 0.01,
        "far_clip": 1000.0,
        "to_world": mi.ScalarTransform4f(to_world.tolist()),
        "film": {"type": "hdrfilm", "width": int(W), "height": int(H), "rfilter": {"type": "box"},
                 "pixel_format": "rgb"},
        "sampler": {"type": "stratified", "sample_count": 1, "jitter": False},
    }


def _affine(M: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = M
    T[:3, 3] = p
    return T


def _shape_transforms(gtype: str, size, xpos: np.ndarray, xmat: np.ndarray) -> list[np.ndarray]:
    """Returns the 4x4 to_world of each Mitsuba object of one posed geom (see geom_objects)."""
    s = np.asarray(size, float)
    if gtype == "sphere":
        return [_affine(np.eye(3) * s[0], xpos)]
    if gtype == "capsule":
        r, h = s[0], s[1]
        axis = xmat[:, 2]
        caps = [_affine(np.eye(3) * r, xpos + axis * h), _affine(np.eye(3) * r, xpos - axis * h)]
        if h <= 0:
            return caps
        # Mitsuba's unit cylinder runs from z = 0 to z = 1 with radius 1
        return [_affine(xmat @ np.diag([r, r, 2 * h]), xpos - axis * h)] + caps
    if gtype in ("ellipsoid", "box"):
        return [_affine(xmat @ np.diag(s), xpos)]
    raise ValueError(f"unsupported geom type {gtype!r}")


def _unit_sphere_mesh(n: int = 2000, bsdf: dict | None = None):
    """Returns a Mitsuba triangle mesh of the unit sphere (n vertices on a Fibonacci lattice).

    Ellipsoids are instances of this mesh, not of Mitsuba's analytic ``sphere``: a scaled
    analytic sphere is intersected in its local frame in float32 on the AD variants, and a
    thin one far from the camera (a hand, 1.6 cm thick at 4.5 m: ~280 radii away) loses
    whole pixels to cancellation (speckled silhouettes). Triangle tests do not. The
    facets' largest radial error is below 0.1% of the radius. bsdf: its material (a plugin
    dict; the colour studio's clothing), Mitsuba's default diffuse when None.
    """
    mi, _ = mitsuba_modules()
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    P = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    F = ConvexHull(P).simplices.copy()
    normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    inward = (normal * P[F].mean(1)).sum(1) < 0
    F[inward] = F[inward][:, ::-1]
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh("unit_sphere", len(P), len(F), props)
    params = mi.traverse(mesh)
    # the buffers' own types: dynamic arrays on every variant, scalar_rgb included
    params["vertex_positions"] = type(params["vertex_positions"])(P.ravel().astype(np.float32))
    params["faces"] = type(params["faces"])(F.ravel().astype(np.uint32))
    params.update()
    return mesh


def set_geom_transforms(mi, params, geoms, keys, xpos: np.ndarray, xmat: np.ndarray) -> None:
    """Sets params[<key>.to_world] of every geom's objects (keys: per geom its objects' keys,
    empty for a geom left out of the scene) to the geoms posed at xpos (G, 3), xmat (G, 3, 3);
    the caller calls params.update()."""
    for gi, g in enumerate(geoms):
        if keys[gi]:
            for k, T in zip(keys[gi], _shape_transforms(g.type, g.size, xpos[gi], xmat[gi])):
                params[f"{k}.to_world"] = mi.Transform4f(T.tolist())   # 4x faster than from numpy


def geom_objects(name: str, gtype: str, size, bsdf: dict | None = None) -> dict:
    """Returns the scene-dict entries (key -> plugin dict) of one geom, in _shape_transforms order;
    bsdf: every object's material (a plugin dict), Mitsuba's default when None."""
    mat = {} if bsdf is None else {"bsdf": bsdf}
    if gtype == "sphere":
        return {f"{name}__0": {"type": "sphere", **mat}}
    if gtype == "capsule":
        out = {f"{name}__0": {"type": "cylinder", **mat}} if size[1] > 0 else {}
        out.update({f"{name}__{len(out)}": {"type": "sphere", **mat},
                    f"{name}__{len(out) + 1}": {"type": "sphere", **mat}})
        return out
    inner = _unit_sphere_mesh(bsdf=bsdf) if gtype == "ellipsoid" else {"type": "cube", **mat}
    return {f"{name}__group": {"type": "shapegroup", "inner": inner},
            f"{name}__0": {"type": "instance", "shapegroup": {"type": "ref", "id": f"{name}__group"}}}


class Renderer:
    """Silhouettes and part maps of posed geoms, seen by a fixed rig.

    cameras : sequence of tracker.cameras.Camera (undistorted, square pixels), each W x H;
    geoms : bench.world.humanoid GeomInfo-like objects (name, part, type, size); part is a PART_NAMES
    name or "seat"; visible : optional (G,) bool, geoms left out of the scene (a hidden seat).
    """

    def __init__(self, cameras: Sequence[Camera], width: int, height: int, geoms, variant: str = "llvm_ad_rgb",
                 visible: Sequence[bool] | None = None):
        mi, dr = mitsuba_modules()
        if len(cameras) == 0:
            raise ValueError("the renderer needs at least one camera, got none")
        for i, c in enumerate(cameras):
            if (c.width, c.height) != (width, height):
                raise ValueError(f"camera {i} is {c.width}x{c.height}, expected {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.geoms = tuple(geoms)
        self.visible = np.ones(len(self.geoms), bool) if visible is None else np.asarray(visible, bool)
        for g in self.geoms:
            if g.part not in _PART_INDEX and g.part != SEAT:
                raise ValueError(f"geom {g.name!r} has part {g.part!r}, expected one of {list(PART_NAMES) + [SEAT]}")
        self.variant = select_variant(variant)
        mi.set_variant(self.variant)
        self._mi, self._dr = mi, dr
        self.n_cameras = len(cameras)
        self.cameras = tuple(cameras)
        #: trace only the rays of the pixels inside the geoms' bounding box (the same silhouettes)
        self.cull = True

        scene: dict = {"type": "scene"}
        self._keys: list[list[str]] = []             # per geom: its objects' keys with a to_world
        owner: dict[str, int] = {}
        for gi, g in enumerate(self.geoms):
            if not self.visible[gi]:
                self._keys.append([])
                continue
            name = f"g{gi}"
            objs = geom_objects(name, g.type, g.size)
            scene.update(objs)
            keys = [k for k in objs if not k.endswith("__group")]
            self._keys.append(keys)
            owner.update({k: gi for k in keys})
        for i, c in enumerate(cameras):
            scene[f"camera{i}"] = mitsuba_sensor(c)
        if not self.jit:
            scene["integrator"] = {"type": "aov", "aovs": "sid:shape_index"}
        self.scene = mi.load_dict(scene)
        self.params = mi.traverse(self.scene)

        # the seat's pixels get -1 like the background: they occlude, they are not silhouette
        label = np.array([_PART_INDEX.get(g.part, -1) for g in self.geoms], np.int8)
        shapes = list(self.scene.shapes())
        if self.jit:
            ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in shapes]
        else:
            ids = [k + 1 for k in range(len(shapes))]    # scalar aov shape_index: 1 + position in shapes()
        # every hit is on a scene shape, so every id indexes the table; 0 (no hit) maps to -1
        assert 0 not in ids
        self._lut = np.full(max(ids, default=0) + 1, -1, np.int8)
        self._occluder_lut = np.zeros(len(self._lut), bool)
        for s, sid in zip(shapes, ids):
            gi = owner.get(s.id())
            if gi is not None:
                self._lut[sid] = label[gi]
                self._occluder_lut[sid] = self.geoms[gi].part == SEAT
        if self.jit:
            self._rays = self._pixel_rays()

    @property
    def jit(self) -> bool:
        return not self.variant.startswith("scalar")

    def _pixel_rays(self):
        """Returns one Ray3f holding every camera's pixel-centre rays (camera, row, col order)."""
        mi = self._mi
        W, H = self.width, self.height
        col, row = np.meshgrid(np.arange(W), np.arange(H))
        pos = mi.Point2f(((col.ravel() + 0.5) / W).astype(np.float32), ((row.ravel() + 0.5) / H).astype(np.float32))
        o, d = [], []
        for sensor in self.scene.sensors():
            ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
            o.append(np.asarray(ray.o))          # (3, H W)
            d.append(np.asarray(ray.d))
        o, d = np.concatenate(o, axis=1), np.concatenate(d, axis=1)
        return mi.Ray3f(mi.Point3f(o), mi.Vector3f(d))

    def set_pose(self, xpos: np.ndarray, xmat: np.ndarray) -> None:
        """Moves the geoms to xpos (G, 3), xmat (G, 3, 3) (world, in geoms order)."""
        mi = self._mi
        xpos = np.asarray(xpos, float)
        xmat = np.asarray(xmat, float).reshape(-1, 3, 3)
        if xpos.shape != (len(self.geoms), 3) or xmat.shape[0] != len(self.geoms):
            raise ValueError(f"expected poses of {len(self.geoms)} geoms, got xpos {xpos.shape}, xmat {xmat.shape}")
        set_geom_transforms(mi, self.params, self.geoms, self._keys, xpos, xmat)
        self.params.update()

    def render(self, xpos: np.ndarray, xmat: np.ndarray, frame: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Returns (masks (C, H, W) bool, part_ids (C, H, W) int8: PART_NAMES index or -1) of the
        geoms posed at xpos (G, 3), xmat (G, 3, 3). frame seeds the renderer (results do not
        depend on it: every pixel is sampled at its centre)."""
        part_ids = self._hit_map(self._lut, -1, xpos, xmat, frame)
        return part_ids >= 0, part_ids

    def render_occluders(self, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
        """Returns (C, H, W) bool: the pixels whose centre ray first meets the seat (an occluder)."""
        return self._hit_map(self._occluder_lut, False, xpos, xmat, 0)

    def _box_pixels(self, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray | None:
        """Returns the flat (C H W) indices of the pixels whose centre ray can meet a visible geom
        posed at xpos, xmat: per camera the pixel rectangle round the image of the geoms' bounding
        box, two pixels wider each way; None when every pixel can (a box corner behind a camera)."""
        lo, hi = _geoms_box(self.geoms, self.visible, xpos, xmat)
        if lo is None:
            return np.zeros(0, np.int64)
        corners = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
        W, H = self.width, self.height
        out = []
        for ci, cam in enumerate(self.cameras):
            uv, z = cam.project(corners)
            if np.any(z <= 0.05):
                return None
            c0, r0 = np.maximum(np.floor(uv.min(0)).astype(int) - 2, 0)
            c1, r1 = np.minimum(np.ceil(uv.max(0)).astype(int) + 2, (W - 1, H - 1))
            if c0 > c1 or r0 > r1:
                continue
            rows = np.arange(r0, r1 + 1)
            out.append((ci * H * W + rows[:, None] * W + np.arange(c0, c1 + 1)[None, :]).ravel())
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    def _hit_map(self, lut: np.ndarray, miss, xpos, xmat, frame: int) -> np.ndarray:
        """Returns (C, H, W) lut[id of the shape each pixel's centre ray meets first], miss where
        it meets none (lut[0] is miss too: id 0 is no hit)."""
        self.set_pose(xpos, xmat)
        shape = (self.n_cameras, self.height, self.width)
        if not self.jit:
            ids = np.stack([np.asarray(self._mi.render(self.scene, sensor=i, spp=1, seed=int(frame)))[..., 0]
                            for i in range(self.n_cameras)]).round().astype(np.int64)
            return lut[ids]
        mi, dr = self._mi, self._dr
        pick = self._box_pixels(np.asarray(xpos, float), np.asarray(xmat, float).reshape(-1, 3, 3)) \
            if self.cull else None
        out = np.full(shape, miss, lut.dtype)
        if pick is not None and len(pick) == 0:
            return out
        rays = self._rays if pick is None else dr.gather(mi.Ray3f, self._rays, mi.UInt32(pick.astype(np.uint32)))
        pi = self.scene.ray_intersect_preliminary(rays)
        inst = dr.reinterpret_array(mi.UInt32, pi.instance)
        ids = np.asarray(dr.select(inst != 0, inst, dr.reinterpret_array(mi.UInt32, pi.shape)))
        if pick is None:
            return lut[ids].reshape(shape)
        out.reshape(-1)[pick] = lut[ids]
        return out


def _geoms_box(geoms, visible, xpos: np.ndarray, xmat: np.ndarray):
    """Returns (lo (3,), hi (3,)) of a box holding every visible geom posed at xpos (G, 3),
    xmat (G, 3, 3) (the union of their ``geom_aabb``), or (None, None) when none is visible."""
    boxes = [geom_aabb(g.type, g.size, p, R) for g, v, p, R in zip(geoms, visible, xpos, xmat) if v]
    if not boxes:
        return None, None
    return np.min([lo for lo, _ in boxes], 0), np.max([hi for _, hi in boxes], 0)


#: scenes a process keeps (a run needs at most two: the person's and the seat's background plate)
_CACHE_SIZE = 4
_cache: dict[tuple, Renderer] = {}


def _scene_key(cameras: Sequence[Camera], width: int, height: int, geoms, variant: str, visible) -> tuple:
    """Returns what a Renderer's scene depends on: the cameras, the image size, the variant,
    and per geom its type, part, visibility and whether a capsule has a cylinder."""
    cams = tuple((c.K.tobytes(), c.dist.tobytes(), c.R_cam_world.tobytes(), c.t_cam_world.tobytes(),
                  c.width, c.height) for c in cameras)
    vis = (True,) * len(geoms) if visible is None else tuple(bool(v) for v in visible)
    shapes = tuple((g.type, g.part, v, g.type == "capsule" and float(g.size[1]) > 0) for g, v in zip(geoms, vis))
    return cams, int(width), int(height), variant, shapes


def cached_renderer(cameras: Sequence[Camera], width: int, height: int, geoms, variant: str = "llvm_ad_rgb",
                    visible: Sequence[bool] | None = None) -> Renderer:
    """Returns a Renderer of these arguments (see Renderer), the one this process built last
    for the same scene when there is one, with these geoms' sizes: only they and the poses
    change between the runs of a sweep (the last ``_CACHE_SIZE`` scenes are kept)."""
    geoms = tuple(geoms)
    key = _scene_key(cameras, width, height, geoms, variant, visible)
    r = _cache.pop(key, None)
    if r is None:
        r = Renderer(cameras, width, height, geoms, variant, visible)
        while len(_cache) >= _CACHE_SIZE:
            _cache.pop(next(iter(_cache)))
    else:
        r.geoms = geoms                 # the sizes; names, types and parts are the key's
    _cache[key] = r                     # most recent last
    return r
