"""The colour studio (bench.sensing.studio), the libLLVM it needs (bench.sensing.llvm) and
background subtraction (silhouettes.mode = "bgsub"), cross-checked against the ray-cast
silhouettes, which stay the exact reference."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.errors import InputError
from bench.scenario import ScenarioError, load_scenario
from bench.sensing import llvm
from bench.sensing.silhouettes import BackgroundSubtraction, silhouette_scores

REPO = Path(__file__).resolve().parents[1]
WALK = REPO / "scenarios" / "walking.toml"
HAS_COLOUR = llvm.find_libllvm() is not None
needs_colour = pytest.mark.skipif(not HAS_COLOUR, reason="colour rendering needs libLLVM >= 19 (apt-get install "
                                                         "libllvm19)")
#: frames past the acquisition pose, where the subject walks
FRAMES = (14, 17)


# ----------------------------------------------------------------------------- libLLVM

def test_llvm_version_from_file_names():
    assert llvm.llvm_major("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1") == 19
    assert llvm.llvm_major("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1") == 15
    assert llvm.llvm_major("/usr/lib/llvm-20/lib/libLLVM.so") == 20
    assert llvm.llvm_major("/opt/libLLVM.so") is None


def test_find_libllvm_picks_the_newest_suitable(tmp_path):
    for name in ("libLLVM-14.so.1", "libLLVM-15.so", "libLLVM.so.19.1", "libLLVM-19.so", "libLLVM.so.21.1"):
        (tmp_path / name).write_bytes(b"")
    pats = (str(tmp_path / "libLLVM*.so*"),)
    assert llvm.find_libllvm(19, pats) == str(tmp_path / "libLLVM.so.21.1")
    assert llvm.find_libllvm(22, pats) is None
    (tmp_path / "libLLVM.so.21.1").unlink()
    assert llvm.find_libllvm(19, pats) == str(tmp_path / "libLLVM-19.so")     # the shorter name of 19


def test_require_colour_refuses_an_old_libllvm(monkeypatch):
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
    with pytest.raises(InputError, match="libllvm19"):
        llvm.require_colour()


def _run_cli(args, env_extra, cwd):
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg", **env_extra}
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=600)


OLD_LLVM = next((p for p in ("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1", "/usr/lib/x86_64-linux-gnu/libLLVM-14.so.1")
                 if os.path.isfile(p)), None)


@pytest.mark.skipif(OLD_LLVM is None, reason="no libLLVM 14/15 here to stand for a machine without 19")
def test_without_libllvm19_raycast_runs_and_colour_is_one_line(tmp_path):
    """A machine whose Dr.Jit loads libLLVM 15 (DRJIT_LIBLLVM_PATH): the default ray-cast
    render works, a bgsub render stops with one line saying what to install (exit 2)."""
    small = ["--set", "frames=2", "--set", "cameras.width=64", "--set", "cameras.height=48",
             "--set", "cameras.focal_px=42", "--set", "voxels.size_mm=100"]
    env = {"DRJIT_LIBLLVM_PATH": OLD_LLVM}
    ok = _run_cli(["render", str(WALK), "--out", str(tmp_path / "exact"), *small], env, tmp_path)
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert (tmp_path / "exact" / "silhouettes" / "cam0" / "00001.png").is_file()
    bad = _run_cli(["render", str(WALK), "--out", str(tmp_path / "bgsub"), *small, "--set", "silhouettes.mode=bgsub"],
                   env, tmp_path)
    assert bad.returncode == 2
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "apt-get install -y libllvm19" in lines[0], bad.stderr
    assert not (tmp_path / "bgsub" / "images").exists()


# ----------------------------------------------------------------------------- scores

def test_silhouette_scores_are_the_set_definitions():
    rng = np.random.default_rng(3)
    exact = rng.random((4, 30, 40)) < 0.2
    sil = rng.random((4, 30, 40)) < 0.2
    exact[1] = False                       # nothing to see: no false-negative rate
    exact[2] = sil[2] = False              # nothing seen either: no IoU
    sil[3] = exact[3]                      # perfect
    sc = silhouette_scores(exact, sil)
    for c in range(4):
        e, s = exact[c], sil[c]
        union = (e | s).sum()
        assert np.isclose(sc["iou"][c], (e & s).sum() / union if union else np.nan, equal_nan=True)
        assert np.isclose(sc["fp_rate"][c], (s & ~e).sum() / (~e).sum())
        assert np.isclose(sc["fn_rate"][c], (e & ~s).sum() / e.sum() if e.any() else np.nan, equal_nan=True)
    assert sc["iou"][3] == 1.0 and sc["fp_rate"][3] == 0.0 and sc["fn_rate"][3] == 0.0


# ----------------------------------------------------------------------------- keys

@pytest.mark.parametrize("item, match", [
    ("studio.clothing.tail=[0.1, 0.1, 0.1]", "studio.clothing.tail is not a part"),
    ("studio.clothing.torso=[0.1, 2.0, 0.1]", r"studio.clothing.torso must be \[r, g, b\] in \[0, 1\]"),
    ("studio.wall_colours=[[0.1, 0.1, 0.1]]", "studio.wall_colours must be two colours"),
    ("studio.spp=0", r"studio.spp must be in \[1, 1024\]"),
    ("studio.integrator=\"bidir\"", "studio.integrator must be one of"),
    ("silhouettes.bgsub_method=\"gmg\"", "silhouettes.bgsub_method must be one of"),
    ("studio.light_position=[1.0, 2.0]", r"studio.light_position must be \[x, y, z\]"),
    ("studio.images=true\0studio.wall_distance_m=4.0", "camera 0 .* stands outside the studio's walls"),
])
def test_bad_studio_keys_are_one_line(item, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(WALK, item.split("\0"))


# ----------------------------------------------------------------------------- the studio

@pytest.fixture(scope="module")
def studio():
    """The default walking scenario's rig at 640 x 480, the studio renderer, the empty-studio
    renderer, and per frame of FRAMES the exact masks, part ids, colour images."""
    if not HAS_COLOUR:
        pytest.skip("colour rendering needs libLLVM >= 19")
    from bench.sensing.cameras import make_rig, volume_center
    from bench.sensing.render import cached_renderer
    from bench.sensing.studio import StudioRenderer
    from bench.world.sequence import generate_sequence
    s = load_scenario(WALK, ["frames=18"])
    seq = generate_sequence(s)
    cc = s.cameras
    rig = make_rig(cc, s.voxels.bounds)
    geoms = seq.humanoid.geoms
    centre = volume_center(s.voxels.bounds)
    exact = cached_renderer(rig, cc.width, cc.height, geoms)
    r = StudioRenderer(rig, cc.width, cc.height, geoms, s.studio, centre, s.seed)
    empty = StudioRenderer(rig, cc.width, cc.height, geoms, s.studio, centre, s.seed, person=False)
    frames = {}
    for f in FRAMES:
        masks, parts = exact.render(seq.geom_xpos[f], seq.geom_xmat[f])
        frames[f] = (masks, parts, r.render(seq.geom_xpos[f], seq.geom_xmat[f], f, seq.times[f]))
    plates = list(empty.plates(s.silhouettes.bgsub_prime_frames, seq.geom_xpos[0], seq.geom_xmat[0]))
    return dict(s=s, seq=seq, rig=rig, r=r, empty=empty, frames=frames, centre=centre, plates=plates)


def _bgsub(st, **keys):
    s = st["s"]
    cfg = dataclasses.replace(s.silhouettes, mode="bgsub", **keys)
    m = BackgroundSubtraction(cfg, len(st["rig"]))
    m.prime(st["plates"])
    return m


@needs_colour
def test_studio_images_are_srgb_and_deterministic(studio):
    f = FRAMES[0]
    masks, _, img = studio["frames"][f]
    assert img.dtype == np.uint8 and img.shape == (6, 480, 640, 3)
    seq = studio["seq"]
    again = studio["r"].render(seq.geom_xpos[f], seq.geom_xmat[f], f, seq.times[f])
    assert np.array_equal(img, again)
    # the person is where the ray caster says: the images differ from the empty studio there
    plate = studio["plates"][0].astype(int)
    diff = np.abs(img.astype(int) - plate).max(axis=-1)
    assert np.median(diff[masks]) > 20 > np.median(diff[~masks])


@needs_colour
def test_bgsub_on_a_clean_studio_matches_the_exact_silhouettes(studio):
    m = _bgsub(studio)
    ious, fns = [], []
    for f in FRAMES:
        masks, _, img = studio["frames"][f]
        sc = silhouette_scores(masks, m.segment(img))
        ious += list(sc["iou"])
        fns += list(sc["fn_rate"])
    assert np.mean(ious) >= 0.95, ious
    assert np.mean(fns) < 0.05


def _shadow_region(st, f):
    """Pixels outside the person that the person darkens (its shadow), from noise-free linear
    renders of the scene with and without the person: an independent measurement of the shadow."""
    seq, r, e = st["seq"], st["r"], st["empty"]
    r.pose(seq.geom_xpos[f], seq.geom_xmat[f], seq.times[f])
    with_person = np.stack([r.render_linear(c, f) for c in range(len(st["rig"]))]).mean(-1)
    e.pose(seq.geom_xpos[0], seq.geom_xmat[0], seq.times[f])
    without = np.stack([e.render_linear(c, f) for c in range(len(st["rig"]))]).mean(-1)
    masks = st["frames"][f][0]
    return (with_person < 0.7 * without) & ~masks


@needs_colour
def test_floor_shadow_is_in_the_silhouette_without_shadow_detection(studio):
    f = FRAMES[0]
    masks, _, img = studio["frames"][f]
    shadow = _shadow_region(studio, f)
    assert shadow.sum() > 500                       # the point light casts a shadow on the floor
    on = _bgsub(studio, bgsub_shadows=True).segment(img)
    off = _bgsub(studio, bgsub_shadows=False).segment(img)
    share_on, share_off = on[shadow].mean(), off[shadow].mean()
    assert share_off > 0.8 and share_on < 0.1, (share_on, share_off)
    iou_on = np.nanmean(silhouette_scores(masks, on)["iou"])
    iou_off = np.nanmean(silhouette_scores(masks, off)["iou"])
    assert iou_off < iou_on - 0.2


@needs_colour
def test_camouflage_torso_like_the_wall_is_lost(studio):
    """The torso in the wall's colour: background subtraction misses much of it, and not the
    rest of the body (the same frame, the same rig)."""
    from bench.sensing.studio import StudioRenderer
    from tracker.body import PART_NAMES
    s, seq = studio["s"], studio["seq"]
    wall = s.studio.wall_colours[0]
    camo = dataclasses.replace(s.studio, clothing={"torso": wall, "l_upper_arm": wall, "r_upper_arm": wall})
    r = StudioRenderer(studio["rig"], s.cameras.width, s.cameras.height, seq.humanoid.geoms, camo, studio["centre"],
                       s.seed)
    f = FRAMES[0]
    masks, parts, img = studio["frames"][f]
    img_camo = r.render(seq.geom_xpos[f], seq.geom_xmat[f], f, seq.times[f])
    torso = parts == PART_NAMES.index("torso")
    legs = np.isin(parts, [PART_NAMES.index(p) for p in ("l_thigh", "r_thigh", "l_calf", "r_calf")])
    plain = _bgsub(studio).segment(img)
    hidden = _bgsub(studio).segment(img_camo)
    miss = lambda sil, region: 1.0 - sil[region].mean()
    assert miss(plain, torso) < 0.05
    assert miss(hidden, torso) > 0.3, miss(hidden, torso)
    assert abs(miss(hidden, legs) - miss(plain, legs)) < 0.05


@needs_colour
def test_illumination_change_brightens_the_lit_floor(studio):
    """illumination_change_per_s scales the point light: the lit floor's linear radiance grows
    by the predicted part (its ambient share stays)."""
    from bench.sensing.studio import StudioRenderer
    s, seq = studio["s"], studio["seq"]
    st = dataclasses.replace(s.studio, illumination_change_per_s=0.2, noise_std=0.0, ambient=0.0)
    e = StudioRenderer(studio["rig"][:1], s.cameras.width, s.cameras.height, seq.humanoid.geoms, st,
                       studio["centre"], s.seed, person=False)
    e.pose(seq.geom_xpos[0], seq.geom_xmat[0], 0.0)
    lin0 = e.render_linear(0, 0)
    e.pose(seq.geom_xpos[0], seq.geom_xmat[0], 2.5)
    lin1 = e.render_linear(0, 0)
    lit = lin0.mean(-1) > 0.05
    assert lit.mean() > 0.3
    assert np.allclose(lin1[lit] / lin0[lit], 1.5, rtol=0.02)


# ----------------------------------------------------------------------------- end to end

@pytest.mark.slow
@needs_colour
def test_walking_with_bgsub_runs_and_is_scored_beside_exact(tmp_path):
    from bench.runner import run_scenario
    small = {"frames": 10, "cameras.width": 320, "cameras.height": 240, "cameras.focal_px": 210.0, "studio.spp": 1}
    runs = {}
    for name, mode, calibration in (("exact", "exact", "true"), ("bgsub", "bgsub", "true")):
        s = load_scenario(WALK, overrides={**small, "silhouettes.mode": mode, "cameras.calibration": calibration})
        runs[name] = run_scenario(s, tmp_path / name, figures="none")
    # the whole studio chain: silhouettes from background subtraction carved with the cameras
    # calibrated from rendered ChArUco boards (at the rig's own 640 x 480: at 320 x 240 the floor
    # board's squares are too small to detect), scored like the others
    s = load_scenario(WALK, overrides={"frames": 10, "studio.spp": 1, "silhouettes.mode": "bgsub",
                                       "cameras.calibration": "charuco"})
    runs["charuco"] = run_scenario(s, tmp_path / "charuco", figures="none")
    ex, bg, ch = runs["exact"], runs["bgsub"], runs["charuco"]
    print(f"MPJPE exact {ex['mpjpe_mm']:.1f} mm, bgsub {bg['mpjpe_mm']:.1f} mm (320 x 240), bgsub + charuco "
          f"{ch['mpjpe_mm']:.1f} mm (640 x 480); bgsub silhouette IoU mean {bg['silhouette_iou']:.3f}, min "
          f"{bg['silhouette_iou_min']:.3f}")
    assert np.isfinite(ch["mpjpe_mm"]) and ch["lost_frames"] == 0 and ch["silhouette_iou"] > 0.9
    cal = json.loads((tmp_path / "charuco" / "cameras" / "calibration.json").read_text())
    assert len(cal["cameras"]) == 6
    assert ex["silhouette_iou"] == 1.0 and ex["silhouette_iou_min"] == 1.0 and ex["silhouette_fp_rate"] == 0.0
    assert 0.6 < bg["silhouette_iou_min"] <= bg["silhouette_iou"] < 1.0
    assert np.isfinite(bg["mpjpe_mm"]) and np.isfinite(ex["mpjpe_mm"])
    d = tmp_path / "bgsub"
    assert (d / "images" / "cam5" / "00009.png").is_file() and (d / "images" / "empty" / "cam0.png").is_file()
    metrics = json.loads((d / "metrics.json").read_text())
    assert metrics["silhouette_iou"] == bg["silhouette_iou"]
    import pandas as pd
    t = pd.read_parquet(d / "silhouette_scores.parquet")
    assert len(t) == 10 * 6 and np.isclose(t["iou"].mean(), bg["silhouette_iou"])


@needs_colour
def test_the_studio_through_a_lens_undistorts_to_the_pinhole_studio():
    # the colour images through the lens (bench.sensing.lens.LensStudio), undistorted by OpenCV
    # (initUndistortRectifyMap, an independent inverse), are the pinhole studio's images but for
    # the renders' own sample noise (1 spp); the distorted images themselves are not.
    # Measured when written: 2.4 grey levels mean against 12 for the distorted ones.
    import cv2
    from bench.sensing.cameras import make_rig, volume_center
    from bench.sensing.lens import LensStudio, studio_renderer
    from bench.sensing.studio import StudioRenderer
    from bench.world.sequence import generate_sequence
    s = load_scenario(WALK, overrides={"frames": 2, "cameras.width": 320, "cameras.height": 240, "cameras.focal_px": 210.0,
                                       "studio.spp": 1, "studio.noise_std": 0.0,
                                       "cameras.distortion": [-0.3, 0.1, 0.0, 0.0, 0.0]})
    seq = generate_sequence(s)
    cc = s.cameras
    rig = make_rig(cc, s.voxels.bounds)[:2]
    pinhole = [dataclasses.replace(c, dist=np.zeros(5)) for c in rig]
    args = (cc.width, cc.height, seq.humanoid.geoms, s.studio, volume_center(s.voxels.bounds), s.seed)
    lens = studio_renderer(rig, *args)
    assert isinstance(lens, LensStudio) and not isinstance(studio_renderer(pinhole, *args), LensStudio)
    pose = (seq.geom_xpos[0], seq.geom_xmat[0], 0, 0.0)
    img, ref = lens.render(*pose), StudioRenderer(pinhole, *args).render(*pose)
    for k, cam in enumerate(rig):
        m1, m2 = cv2.initUndistortRectifyMap(cam.K, np.asarray(cam.dist, float), None, cam.K, (cc.width, cc.height),
                                             cv2.CV_32FC1)
        undistorted = cv2.remap(img[k], m1, m2, cv2.INTER_LINEAR)
        after = np.abs(undistorted.astype(int) - ref[k]).mean()
        before = np.abs(img[k].astype(int) - ref[k]).mean()
        assert after < 4.0 and after < 0.35 * before, (after, before)
