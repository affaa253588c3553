"""The Mitsuba renderer against OpenCV: surface points of every geom projected through the
written camera files fall inside the rendered silhouette; a sphere's silhouette is centred
on its projected centre; the seat occludes but is not silhouette; variant selection."""

from types import SimpleNamespace

import numpy as np
import pytest

from bench.sensing.cameras import make_rig
from bench.world.humanoid import Seat, build_humanoid
from bench.sensing.render import Renderer, choose_variant
from bench.scenario import CamerasConfig, SubjectConfig, VoxelsConfig
from bench.world.subject import make_subject
from tracker.body import ANGLES, ANGLE_NAMES, PART_NAMES, zero_state
from tracker.cameras import read_rig, write_rig

BOUNDS = VoxelsConfig().bounds


def sample_surface(gtype: str, size, n: int, rng) -> np.ndarray:
    """Returns (n, 3) points on a MuJoCo geom's surface in its own frame (test oracle,
    written apart from the renderer's shape construction)."""
    s = np.asarray(size, float)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if gtype == "sphere":
        return u * s[0]
    if gtype == "ellipsoid":
        return u * s
    if gtype == "capsule":        # points on the cylinder and on the two caps
        p = u * s[0]
        p[:, 2] += rng.uniform(-s[1], s[1], n)
        cap = rng.random(n) < 0.3
        p[cap] = u[cap] * s[0] + np.where(u[cap, 2:3] > 0, 1, -1) * np.array([0, 0, s[1]])
        return p
    if gtype == "box":
        p = rng.uniform(-1, 1, size=(n, 3))
        face = rng.integers(0, 3, n)
        p[np.arange(n), face] = np.sign(rng.normal(size=n))
        return p * s
    raise ValueError(gtype)


@pytest.fixture(scope="module")
def humanoid_pose():
    subject = make_subject(SubjectConfig(), seed=3)
    hum = build_humanoid(subject, Seat(height_m=0.45, x=-0.45))
    x = zero_state((0.3, -0.2, subject.standing_tz()))
    angles = dict.fromkeys(ANGLE_NAMES, 0.0)
    angles.update(l_shoulder_abd=-1.2, r_shoulder_abd=-0.6, r_shoulder_flex=0.8, l_elbow_flex=1.0,
                  l_hip_flex=0.5, l_knee_flex=0.8, neck_flex=0.3)
    x[ANGLES] = [angles[a] for a in ANGLE_NAMES]
    hum.set_state(x)
    return hum, *hum.geom_poses()


def test_choose_variant_falls_back_with_a_warning():
    assert choose_variant("llvm_ad_rgb", has_llvm=True, has_cuda=False) == ("llvm_ad_rgb", None)
    v, w = choose_variant("llvm_ad_rgb", has_llvm=False, has_cuda=False)
    assert v == "scalar_rgb" and "LLVM" in w
    assert choose_variant("cuda_ad_rgb", has_llvm=True, has_cuda=True) == ("cuda_ad_rgb", None)
    v, w = choose_variant("cuda_ad_rgb", has_llvm=True, has_cuda=False)
    assert v == "llvm_ad_rgb" and "CUDA" in w
    v, w = choose_variant("cuda_ad_rgb", has_llvm=False, has_cuda=False)
    assert v == "scalar_rgb" and w
    assert choose_variant("scalar_rgb", has_llvm=False, has_cuda=False) == ("scalar_rgb", None)
    with pytest.raises(ValueError):
        choose_variant("gpu", True, True)


def test_surface_points_fall_inside_the_rendered_silhouette(tmp_path, humanoid_pose):
    hum, xpos, xmat = humanoid_pose
    rig = make_rig(CamerasConfig(), BOUNDS)
    write_rig(rig, tmp_path)
    cams = read_rig(tmp_path)                      # project through the written files
    person = [g.part != "seat" for g in hum.geoms]
    r = Renderer(rig, 640, 480, hum.geoms, visible=person)
    masks, parts = r.render(xpos, xmat)
    rng = np.random.default_rng(11)
    import cv2
    inside = total = 0
    for gi, g in enumerate(hum.geoms):
        if not person[gi]:
            continue
        X = sample_surface(g.type, g.size, 400, rng) @ xmat[gi].T + xpos[gi]
        for c, cam in enumerate(cams):
            uv, _ = cv2.projectPoints(X, cam.rvec, cam.t_cam_world, cam.K, cam.dist)
            col = np.floor(uv[:, 0, 0] + 0.5).astype(int)
            row = np.floor(uv[:, 0, 1] + 0.5).astype(int)
            # a surface point projects onto the silhouette's edge: allow the 3x3 neighbourhood
            near = np.zeros(len(X), bool)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    near |= masks[c, np.clip(row + dr, 0, 479), np.clip(col + dc, 0, 639)]
            inside += near.sum()
            total += len(X)
    assert inside / total >= 0.999
    # pixels are labelled with the parts of the person only
    assert set(np.unique(parts[masks])) <= set(range(len(PART_NAMES)))
    assert np.all(parts[~masks] == -1)


def test_sphere_silhouette_centroid_is_its_projected_centre():
    rng = np.random.default_rng(5)
    rig = make_rig(CamerasConfig(), BOUNDS)
    geoms = [SimpleNamespace(name="ball", part="head", type="sphere", size=(0.12, 0, 0))]
    r = Renderer(rig, 640, 480, geoms)
    worst = 0.0
    for _ in range(4):
        centre = rng.uniform([-1, -1, 0.3], [1, 1, 1.9])
        masks, _ = r.render(centre[None], np.eye(3)[None])
        for c, cam in enumerate(rig):
            rows, cols = np.nonzero(masks[c])
            uv, _ = cam.project(centre[None])
            # a sphere's image is an ellipse whose centre lies slightly off the projected centre
            # (perspective); for r = 0.12 m at >= 2.5 m it is < 0.05 px, so the bound is the render's
            worst = max(worst, np.hypot(cols.mean() - uv[0, 0], rows.mean() - uv[0, 1]))
    assert worst < 0.5


def test_pose_updates_without_reload_and_seat_occludes(humanoid_pose):
    hum, xpos, xmat = humanoid_pose
    rig = make_rig(CamerasConfig(count=2), BOUNDS)
    r = Renderer(rig, 640, 480, hum.geoms)
    scene = r.scene
    m0, p0 = r.render(xpos, xmat, frame=0)
    moved = xpos.copy()
    person = np.array([g.part != "seat" for g in hum.geoms])
    moved[person] += [0.3, 0.0, 0.0]
    m1, _ = r.render(moved, xmat, frame=1)
    assert r.scene is scene and not np.array_equal(m0, m1)
    m2, p2 = r.render(xpos, xmat, frame=2)
    np.testing.assert_array_equal(m2, m0)               # same pose, same pixels
    # the seat is visible but never silhouette; without it, more person pixels show
    r_noseat = Renderer(rig, 640, 480, hum.geoms, visible=person)
    m3, _ = r_noseat.render(xpos, xmat)
    assert np.all(m0 <= m3)
    assert m3.sum() > m0.sum()


_SMALL_SCENE = """
import sys, dataclasses, numpy as np
from types import SimpleNamespace as G
from bench.sensing.cameras import make_rig
from bench.sensing.render import Renderer
from bench.scenario import CamerasConfig, VoxelsConfig
cfg = dataclasses.replace(CamerasConfig(), count=2, width=96, height=72, focal_px=63)
geoms = [G(name="s", part="head", type="sphere", size=(0.25, 0, 0)),
         G(name="b", part="torso", type="box", size=(0.2, 0.3, 0.4)),
         G(name="c", part="l_thigh", type="capsule", size=(0.15, 0.3, 0)),
         G(name="e", part="r_calf", type="ellipsoid", size=(0.1, 0.2, 0.4)),
         G(name="seat", part="seat", type="box", size=(0.2, 0.2, 0.2))]
xpos = np.array([[0.3, 0.2, 1.5], [0, 0, 1], [-0.5, 0.3, 0.6], [0.4, -0.5, 0.4], [0.0, 1.0, 0.2]])
r = Renderer(make_rig(cfg, VoxelsConfig().bounds), 96, 72, geoms, variant=sys.argv[1])
np.save(sys.argv[2], r.render(xpos, np.stack([np.eye(3)] * 5))[1])
"""


def test_scalar_fallback_renders_what_llvm_renders(tmp_path):
    # each variant in its own process: Mitsuba's variant is global to a process
    import subprocess
    import sys
    parts = {}
    for v in ("scalar_rgb", "llvm_ad_rgb"):
        subprocess.run([sys.executable, "-c", _SMALL_SCENE, v, str(tmp_path / f"{v}.npy")], check=True,
                       capture_output=True, timeout=300)
        parts[v] = np.load(tmp_path / f"{v}.npy")
    # identical up to a few pixels whose centre ray grazes an edge (float rounding)
    assert np.mean(parts["scalar_rgb"] != parts["llvm_ad_rgb"]) < 1e-3
    assert set(np.unique(parts["scalar_rgb"])) == {-1, 0, 1, 6, 9}


def test_rendered_parts_equal_an_analytic_ray_march(humanoid_pose):
    # Independent oracle: march each pixel-centre ray through the geoms' exact inside-tests
    # (bench.sensing.geom_voxels) and take the first part it enters. Thin geoms (the hands, 1.6 cm
    # half-thick ellipsoids) came out speckled when ellipsoids were Mitsuba's analytic sphere.
    from bench.sensing.geom_voxels import geom_labels
    hum, xpos, xmat = humanoid_pose
    rig = make_rig(CamerasConfig(count=2), BOUNDS)
    person = [g.part != "seat" for g in hum.geoms]
    _, parts = Renderer(rig, 640, 480, hum.geoms, visible=person).render(xpos, xmat)
    for c, cam in enumerate(rig):
        rows, cols = np.nonzero(parts[c] >= 0)
        V, U = np.mgrid[rows.min() - 3:rows.max() + 4, cols.min() - 3:cols.max() + 4]
        pix = np.stack([U.ravel(), V.ravel(), np.ones(U.size)], 1)
        d = (cam.R_cam_world.T @ np.linalg.solve(cam.K, pix.T)).T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        dist = np.linalg.norm(xpos.mean(0) - cam.center)
        first = np.full(len(d), -1)
        for t in np.arange(dist - 1.2, dist + 1.2, 0.004):     # 4 mm steps, below every geom's half-size
            lab = geom_labels(cam.center + t * d, hum.geoms, xpos, xmat)
            new = (first < 0) & (lab >= 0)
            first[new] = lab[new]
        got = parts[c][V, U].ravel()
        # rays that graze an outline may differ; 0.5% of the person's pixels allows for that
        assert np.mean(got != first) * got.size / max((first >= 0).sum(), 1) < 0.005
        hand = (first == PART_NAMES.index("l_lower_arm")) | (first == PART_NAMES.index("r_lower_arm"))
        assert np.mean(got[hand] == first[hand]) > 0.97


def test_a_cached_renderer_reused_for_another_subject_renders_as_a_fresh_one():
    # the cache keys a scene by cameras, image size, variant and geom types/parts/visibility:
    # after rendering a tall subject, the scene reused for a short one (other sizes, other
    # pose) must give the same pixels as a scene built for the short one alone
    from bench.sensing.render import cached_renderer
    rig = make_rig(CamerasConfig(width=160, height=120, focal_px=105.0), BOUNDS)
    poses = []
    for height_mm, seed, tx in ((1900.0, 1, 0.2), (1500.0, 2, -0.3)):
        subject = make_subject(SubjectConfig(height_mm=height_mm), seed=seed)
        hum = build_humanoid(subject)
        x = zero_state((tx, 0.1, subject.standing_tz()))
        x[ANGLES] = np.random.default_rng(seed).uniform(-0.3, 0.3, len(ANGLE_NAMES))
        hum.set_state(x)
        poses.append((hum.geoms, *hum.geom_poses()))
    (geoms_a, xpos_a, xmat_a), (geoms_b, xpos_b, xmat_b) = poses
    first = cached_renderer(rig, 160, 120, geoms_a)
    first.render(xpos_a, xmat_a)
    again = cached_renderer(rig, 160, 120, geoms_b)
    assert again is first                            # the same scene, not a new one
    masks, parts = again.render(xpos_b, xmat_b)
    fresh_masks, fresh_parts = Renderer(rig, 160, 120, geoms_b).render(xpos_b, xmat_b)
    assert masks.any() and np.array_equal(masks, fresh_masks) and np.array_equal(parts, fresh_parts)
    assert cached_renderer(rig, 160, 120, geoms_b, visible=[False] * len(geoms_b)) is not first


def test_tracing_only_the_boxed_pixels_renders_what_tracing_every_pixel_does(humanoid_pose):
    # the renderer traces only the pixels round each camera's image of the geoms' bounding box;
    # every other ray must miss. Cross-check: the same frames with every ray traced, on the
    # shipped rig plus a camera that sees the person cut by its image's edge, on a rig with a
    # camera close enough to have box corners behind it (every ray traced), with the person
    # and with the seat plate alone.
    from tracker.cameras import Camera
    hum, xpos, xmat = humanoid_pose
    shipped = list(make_rig(CamerasConfig(), BOUNDS))
    c0 = shipped[0]
    K = c0.K.copy()
    K[0, 2] += c0.width - 1 - c0.project(xpos.mean(0)[None])[0][0, 0]    # the person's middle on the edge
    edge = Camera(K, c0.dist, c0.R_cam_world, c0.t_cam_world, c0.width, c0.height)
    middle = xpos.mean(0)
    toward = (c0.center - middle) / np.linalg.norm(c0.center - middle)
    near = Camera(c0.K, c0.dist, c0.R_cam_world, -c0.R_cam_world @ (middle + 0.4 * toward), c0.width, c0.height)
    seat = [g.part == "seat" for g in hum.geoms]
    for rig, boxed in ((shipped + [edge], True), ([edge, near], False)):
        for visible in (None, seat):
            r = Renderer(rig, 640, 480, hum.geoms, visible=visible)
            for shift in (0.0, 0.4, -0.9):
                moved = xpos + np.array([shift, -shift / 2, 0.0])
                picked = r._box_pixels(moved, xmat)
                if boxed or (visible is None and shift == 0):
                    assert (picked is not None) == boxed
                r.cull = True
                culled = r.render(moved, xmat)[1], r.render_occluders(moved, xmat)
                r.cull = False
                full = r.render(moved, xmat)[1], r.render_occluders(moved, xmat)
                assert np.array_equal(culled[0], full[0]) and np.array_equal(culled[1], full[1])
                seen = full[1] if visible else full[0] >= 0
                full = full[0]
                if boxed:
                    assert picked is not None and seen.any(axis=(1, 2))[:6].all()       # every shipped camera sees something
                    assert len(picked) < 0.5 * full.size         # far fewer rays traced
                    if visible is None and shift == 0:           # the edge camera: cut by the edge
                        assert (full[-1][:, -1] >= 0).any()
