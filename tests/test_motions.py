"""Ground-truth motions: physical checks on every kind, gait realism, free fall, sitting,
acquisition segment, determinism, sampling-rate independence, truth files."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pandas as pd
import pytest

from bench.world.checks import SLIP_MAX_M, box_corners, geom_lowest_z
from conftest import needs_clips
from bench.errors import InputError
from bench.world.motions import motion_kinds
from bench.scenario import ScenarioError, load_scenario, scenario_from_dict
from bench.world.sequence import generate_sequence, truth_frame, write_truth
from tracker.body import ANGLES, ANGLE_NAMES, POINT_NAMES, STATE_NAMES, angle_limits
from tracker.kinematics import points

PROCEDURAL = ("static", "walk", "run", "jump", "sit", "dance")
IDX = {n: 7 + i for i, n in enumerate(ANGLE_NAMES)}


def _seq(kind, frames=60, fps=10.0, seed=0, **motion):
    return generate_sequence(scenario_from_dict({"frames": frames, "fps": fps, "seed": seed,
                                                 "motion": {"kind": kind, **motion}}))


@pytest.fixture(scope="module")
def seqs():
    return {k: _seq(k, frames=80, fps=15.0) for k in PROCEDURAL}


def test_every_kind_is_registered_and_unknown_kind_lists_them():
    assert set(PROCEDURAL) | {"bvh"} <= set(motion_kinds())
    with pytest.raises(ScenarioError, match="walk"):
        scenario_from_dict({"motion": {"kind": "moonwalk"}})


@pytest.mark.parametrize("kind", PROCEDURAL)
def test_physical_checks_hold_on_every_kind(seqs, kind):
    seq = seqs[kind]
    lo, hi = angle_limits()
    assert np.all(seq.states[:, ANGLES] >= lo - 1e-12) and np.all(seq.states[:, ANGLES] <= hi + 1e-12)
    # MuJoCo's floor contacts, independent of the checks' support functions: depth < 1 cm
    h = seq.humanoid
    floor = h.model.geom("floor").id
    deepest = 0.0
    for x in seq.states:
        h.set_state(x)
        mujoco.mj_collision(h.model, h.data)
        for c in h.data.contact[:h.data.ncon]:
            if floor in (c.geom1, c.geom2):
                deepest = max(deepest, -c.dist)
    assert deepest < 0.01
    assert seq.checks["passed"] and seq.checks["self_max_penetration_m"] <= seq.checks["self_penetration_limit_m"]
    # the sites are the tracker's kinematics of the states (two independent computations)
    for i in range(0, len(seq.states), 17):
        np.testing.assert_allclose(seq.points[i], points(seq.subject.body, seq.states[i]), atol=1e-9)


def test_walk_knee_peak_and_stance_slip():
    seq = _seq("walk", frames=165, fps=30.0, path="line", speed_mps=1.0)
    # after acquisition (1 s), blend (0.8 s) and the one-cycle ramp-in (1.1 s at 108 steps/min)
    motion = seq.times >= 3.0
    for side in "lr":
        knee = np.degrees(seq.states[motion, IDX[f"{side}_knee_flex"]])
        assert 50.0 <= knee.max() <= 75.0          # issue: peak swing flexion 50-75 deg
        # stance foot: its lowest corner, while on the floor, stays put (computed here from
        # the geom poses, not by bench.world.checks)
        g = [x.name for x in seq.humanoid.geoms].index(f"{side}_foot_extra")
        c = box_corners(seq.humanoid.geoms[g].size, seq.geom_xpos[:, g], seq.geom_xmat[:, g])
        low = c[:, :, 2].argmin(1)
        on = (c[:, :, 2].min(1) < 1e-4) & motion
        moves = [np.linalg.norm(c[i + 1, low[i], :2] - c[i, low[i], :2])
                 for i in range(len(on) - 1) if on[i] and on[i + 1] and low[i] == low[i + 1]]
        assert moves and max(moves) < SLIP_MAX_M
    assert seq.checks["stance_slip"]["max_step_slip_m"] < 0.02
    # it walks at about the requested speed
    x = seq.states[motion, 0]
    t = seq.times[motion]
    assert 0.85 < (x[-1] - x[0]) / (t[-1] - t[0]) < 1.15


def test_run_has_flight_and_more_knee_flexion_than_walk(seqs):
    assert seqs["run"].checks["flight_frames"] > 0
    knee = lambda s: np.degrees(s.states[:, IDX["l_knee_flex"]]).max()
    assert knee(seqs["run"]) > knee(seqs["walk"]) + 15


def test_jump_flight_is_free_fall():
    seq = _seq("jump", frames=120, fps=30.0)
    geoms = seq.humanoid.geoms
    lowest = geom_lowest_z(geoms, seq.geom_xpos, seq.geom_xmat)
    flight = (lowest > 1e-3).all(1)
    runs, i = [], 0
    while i < len(flight):
        if flight[i]:
            j = i
            while j < len(flight) and flight[j]:
                j += 1
            runs.append((i, j))
            i = j
        i += 1
    long = [(a, b) for a, b in runs if b - a >= 5]
    assert long, "no flight of 5+ frames at 30 fps"
    for a, b in long:
        g = -2.0 * np.polyfit(seq.times[a:b], seq.states[a:b, 2], 2)[0]
        assert abs(g - 9.81) / 9.81 < 0.05
        rise = seq.states[a:b, 2].max() - seq.states[a, 2]
        assert 0.1 < rise < 0.3                     # default jump_height_m = 0.25


def test_sitting_reaches_hip_and_knee_flexion_and_rests_on_the_seat(seqs):
    seq = seqs["sit"]
    for n in ("l_hip_flex", "r_hip_flex", "l_knee_flex", "r_knee_flex"):
        assert np.degrees(seq.states[:, IDX[n]]).max() >= 80.0
    assert seq.humanoid.geoms[-1].name == "seat" and seq.seat_visible
    h = seq.humanoid
    seat = h.model.geom("seat").id
    thigh = h.model.geom("l_thigh").id
    i = int(np.argmax(seq.states[:, IDX["l_knee_flex"]]))
    h.set_state(seq.states[i])
    d = mujoco.mj_geomDistance(h.model, h.data, seat, thigh, 1.0, np.zeros(6))
    assert -0.01 < d < 0.015                        # seated on it, not floating, not inside


def test_acquisition_segment_and_turning_it_off():
    seq = _seq("walk", frames=30)
    assert seq.acquisition_frames == 10             # acquisition_s = 1 s at 10 fps
    x0 = np.degrees(seq.states[0])
    for s in "lr":
        assert -45.0 <= x0[IDX[f"{s}_shoulder_abd"]] <= -30.0
        assert 10.0 <= x0[IDX[f"{s}_hip_abd"]] <= 15.0
    np.testing.assert_array_equal(seq.states[0], seq.states[seq.acquisition_frames - 1])
    off = _seq("walk", frames=30, acquisition=False)
    assert off.acquisition_frames == 0
    assert np.degrees(off.states[0, IDX["l_shoulder_abd"]]) < -60.0       # arms down: no acquisition pose


def test_same_scenario_and_seed_are_bit_identical_and_seed_changes_subject():
    a, b = _seq("dance", frames=40, seed=3), _seq("dance", frames=40, seed=3)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.points, b.points)
    c = _seq("dance", frames=40, seed=4)
    assert a.subject.body != c.subject.body


def test_motion_is_continuous_time_whatever_the_rate():
    # same span (0 .. 3.9 s; the path is centred over the span it covers)
    slow, fast = _seq("walk", frames=40, fps=10.0), _seq("walk", frames=118, fps=30.0)
    np.testing.assert_allclose(slow.states, fast.states[::3], atol=1e-9)


def test_impossible_parameters_are_clear_errors():
    with pytest.raises(InputError, match="seat_height_m"):
        _seq("sit", seat_height_m=0.95)
    with pytest.raises(InputError, match="speed_mps"):
        _seq("walk", speed_mps=2.2, cadence_spm=60.0)


def test_truth_files(tmp_path, seqs):
    seq = seqs["sit"]
    paths = write_truth(seq, tmp_path)
    df = pd.read_parquet(paths["truth.parquet"])
    assert list(df.columns[:2]) == ["frame", "time_s"]
    assert all(n in df.columns for n in STATE_NAMES)
    np.testing.assert_array_equal(df[list(STATE_NAMES)].to_numpy(), seq.states)
    j = POINT_NAMES.index("l_knee")
    np.testing.assert_array_equal(df[["l_knee_x", "l_knee_y", "l_knee_z"]].to_numpy(), seq.points[:, j])
    checks = json.loads(paths["checks.json"].read_text())
    assert checks["passed"] and checks["kind"] == "sit"
    m = mujoco.MjModel.from_xml_path(str(paths["humanoid.xml"]))
    assert m.geom("seat").id >= 0
    for k in ("angles.png", "poses.png"):
        assert paths[k].stat().st_size > 10_000
    assert len(truth_frame(seq)) == len(seq.times)


@pytest.mark.parametrize("name", ["walking", "running", "jumping", "sitting", "dancing", "static"])
def test_shipped_scenarios_load(name):
    s = load_scenario(f"scenarios/{name}.toml")
    assert s.motion.kind in motion_kinds()


def test_simulate_cli_bad_input_exits_2(tmp_path, capsys):
    from bench.cli import main
    rc = main(["simulate", "scenarios/walking.toml", "--out", str(tmp_path), "--set",
               "motion.cadence_spm=60", "--set", "motion.speed_mps=2.2"])
    assert rc == 2
    assert "speed_mps" in capsys.readouterr().err


def test_simulate_reports_a_scene_that_leaves_the_capture_volume(tmp_path, capsys):
    # simulate writes the truth (a motion outside the volume is still ground truth) and says
    # where the scene leaves the volume; checks.json holds the same figures
    from bench.cli import main
    assert main(["simulate", "scenarios/walking.toml", "--out", str(tmp_path), "--set", "motion.radius_m=1.5"]) == 0
    out = capsys.readouterr().out
    assert "leaves the capture volume" in out and "voxbench run would refuse it" in out
    vol = json.loads((tmp_path / "checks.json").read_text())["capture_volume"]
    assert not vol["inside"] and vol["first_outside"]["axis"] in "xyz"
    o = vol["first_outside"]
    assert not (o["bounds_m"][0] - 0.01 <= o["coordinate_m"] <= o["bounds_m"][1] + 0.01)
    # the truth's own points reach past the bounds too (the sites, not the geoms' boxes)
    df = pd.read_parquet(tmp_path / "truth.parquet")
    ys = df[[f"{p}_y" for p in POINT_NAMES]].to_numpy()
    assert ys.min() < -1.5 or ys.max() > 1.5


def test_natural_walk_has_the_clinical_hip_and_knee_ranges():
    # the default walk (speed_mps = 0: the curves as tabulated) at the shortest and tallest
    # of Fig. 11's statures; after acquisition, blend and the one-cycle ramp-in (~2.9 s)
    for height in (1295.4, 1879.0):
        seq = generate_sequence(scenario_from_dict({"frames": 150, "fps": 30.0, "seed": 2,
                                                    "subject": {"height_mm": height},
                                                    "motion": {"kind": "walk", "path": "line"}}))
        m = seq.times >= 3.0
        for side in "lr":
            hip = np.degrees(seq.states[m, IDX[f"{side}_hip_flex"]])
            knee = np.degrees(seq.states[m, IDX[f"{side}_knee_flex"]])
            # issue: hip about +30 to -10 (the table's late-swing peak is +38, see gait.py)
            assert -12.0 <= hip.min() <= -8.0 and 30.0 <= hip.max() <= 40.0
            assert 60.0 <= knee.max() <= 70.5          # issue: knee peak swing 60-70 deg
        assert seq.checks["stance_slip"]["max_step_slip_m"] < SLIP_MAX_M


@pytest.mark.parametrize("frames, seed, acquisition", [(20, 0, True), (30, 1, True), (40, 4, True),
                                                       (60, 0, True), (30, 2, False), (45, 3, False)])
def test_sit_is_valid_however_the_sequence_is_cut(frames, seed, acquisition):
    # 30 frames once failed: the seat was placed from the path at the end of a short
    # sequence (still standing), so the seated frames of longer ones entered it
    seq = _seq("sit", frames=frames, seed=seed, acquisition=acquisition)
    assert seq.checks["passed"] and seq.checks["seat_max_penetration_m"] <= 0.01
    full = _seq("sit", frames=100, seed=seed, acquisition=acquisition)
    # the motion is causal: a shorter sequence is the start of the longer one, seat included,
    # up to one horizontal shift (each scene is centred in the capture volume over its span)
    d = full.states[0, :2] - seq.states[0, :2]
    np.testing.assert_allclose(seq.states[:, :2] + d, full.states[:frames, :2], atol=1e-12)
    np.testing.assert_array_equal(seq.states[:, 2:], full.states[:frames, 2:])
    np.testing.assert_allclose(seq.geom_xpos[0, -1, :2] + d, full.geom_xpos[0, -1, :2], atol=1e-12)
    h = full.humanoid
    i = int(np.argmax(full.states[:, IDX["l_knee_flex"]]))
    h.set_state(full.states[i])
    d = mujoco.mj_geomDistance(h.model, h.data, h.model.geom("seat").id, h.model.geom("l_thigh").id,
                               1.0, np.zeros(6))
    assert -0.01 < d < 0.015                        # seated on the seat, not inside it


# A representative subset of what sweeps vary (fps, stature, seed, path); the full grid
# (fps 5-30 x seeds 0-4 x 5 statures x line/circle) was run by hand, see the report.
@pytest.mark.parametrize("kind, fps, height, seed, extra", [
    ("walk", 5.0, 1295.4, 0, {"path": "line"}),
    ("walk", 30.0, 1879.0, 3, {"path": "circle"}),
    ("walk", 10.0, 1651.0, 4, {"path": "circle", "speed_mps": 1.0}),
    # runs that failed the slip check (a grazing foot) or missed 2.2 m/s before the contact
    # solver's takeoff and landing used the checks' contact tolerance
    ("run", 5.0, 1295.4, 2, {"path": "line"}),
    ("run", 20.0, 1295.4, 0, {"path": "circle"}),
    ("run", 20.0, 1498.6, 3, {"path": "circle"}),
    ("run", 20.0, 1651.0, 3, {"path": "circle"}),
    ("run", 30.0, 1879.0, 0, {"path": "circle"}),
    ("jump", 5.0, 1295.4, 1, {}),
    ("jump", 30.0, 1879.0, 2, {}),
    ("sit", 5.0, 1295.4, 0, {}),
    ("sit", 20.0, 1879.0, 3, {}),
    ("dance", 5.0, 1619.25, 4, {}),
    ("static", 30.0, 1295.4, 2, {}),
])
def test_kinds_pass_their_checks_across_rates_statures_and_seeds(kind, fps, height, seed, extra):
    seq = generate_sequence(scenario_from_dict({"frames": int(8 * fps), "fps": fps, "seed": seed,
                                                "subject": {"height_mm": height},
                                                "motion": {"kind": kind, **extra}}))
    assert seq.checks["passed"] and seq.checks["floor_max_penetration_m"] <= 0.01


def _fit_circle_radius(xy):
    # algebraic (Kasa) fit: x² + y² = 2 a x + 2 b y + c, r² = c + a² + b²
    A = np.c_[2 * xy, np.ones(len(xy))]
    a, b, c = np.linalg.lstsq(A, (xy ** 2).sum(1), rcond=None)[0]
    return float(np.sqrt(c + a * a + b * b))


@pytest.mark.parametrize("kind, radius, height", [("walk", 1.2, 1879.0), ("walk", 2.0, 1295.4),
                                                   ("run", 1.4, 1651.0), ("run", 3.0, 1295.4)])
def test_circle_path_has_the_asked_radius(kind, radius, height):
    seq = generate_sequence(scenario_from_dict({
        "frames": 360, "fps": 30.0, "seed": 1, "subject": {"height_mm": height},
        "motion": {"kind": kind, "path": "circle", "radius_m": radius}}))
    steady = seq.times >= 5.0                     # after acquisition, blend and ramp-in
    assert _fit_circle_radius(seq.states[steady, :2]) == pytest.approx(radius, rel=0.03)


def _surface_samples(info, c, R, n=4000, rng=np.random.default_rng(0)):
    # points on the geom's surface from its own parametrisation, world frame
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = np.asarray(info.size)
    if info.type == "sphere":
        local = s[0] * u
    elif info.type == "ellipsoid":
        local = s * u
    elif info.type == "capsule":
        local = s[0] * u + np.outer(np.sign(u[:, 2]) * s[1], [0, 0, 1])
    else:                                        # box: corners plus points on the faces
        from bench.world.checks import box_corners
        return np.concatenate([box_corners(s, c[None], R[None])[0],
                               c + (np.clip(2 * u, -1, 1) * s) @ R.T])
    return c + local @ R.T


def test_geom_boxes_hold_the_geoms_tightly(seqs):
    # each geom's axis-aligned box (support functions) against points sampled on its surface
    from bench.world.checks import geom_half_extents
    seq = seqs["dance"]
    ext = geom_half_extents(seq.humanoid.geoms, seq.geom_xmat)
    for f in (0, 37, 61):
        for g, info in enumerate(seq.humanoid.geoms):
            c = seq.geom_xpos[f, g]
            pts = _surface_samples(info, c, seq.geom_xmat[f, g])
            assert np.all(pts >= c - ext[f, g] - 1e-12) and np.all(pts <= c + ext[f, g] + 1e-12)
            # tight: sampled extremes come within 1.5 % of the geom's largest size
            tol = 0.015 * max(info.size)
            assert np.all(pts.min(0) <= c - ext[f, g] + tol) and np.all(pts.max(0) >= c + ext[f, g] - tol)


@pytest.mark.parametrize("name", ["walking", "running", "jumping", "sitting", "dancing", "static", "postures/head_bow",
                                  "postures/elbow_fold", "postures/arm_at_side", "postures/feet_together",
                                  pytest.param("cmu_walk", marks=needs_clips),
                                  pytest.param("cmu_hop", marks=needs_clips)])
def test_shipped_scenarios_fit_and_are_centred_in_the_capture_volume(name):
    # the whole scene over every frame, from the geoms' MuJoCo poses and sizes (a box per
    # frame: the geoms' surface samples would do the same, slower)
    from bench.world.checks import geom_half_extents
    s = load_scenario(f"scenarios/{name}.toml")
    seq = generate_sequence(s)
    ext = geom_half_extents(seq.humanoid.geoms, seq.geom_xmat)
    lo = (seq.geom_xpos - ext).min(axis=(0, 1))
    hi = (seq.geom_xpos + ext).max(axis=(0, 1))
    b_lo, b_hi = np.array(s.voxels.bounds)
    assert np.all(lo >= b_lo - 0.01) and np.all(hi <= b_hi + 0.01)
    # centred on the motion followed at 20 Hz: the frames' own box is within a few cm of it
    np.testing.assert_allclose((lo + hi)[:2] / 2, (b_lo + b_hi)[:2] / 2, atol=0.03)
    assert seq.checks["capture_volume"]["inside"]


def test_solver_holds_every_foot_the_checks_see_touching():
    # the solver's touch distance is at least the checks' contact tolerance: a foot the
    # checks count as on the floor is one the solver keeps in place (a smaller one let a
    # running foot hover 0.05 mm above the floor through a 'flight' and slide 4 cm)
    from bench.world.checks import CONTACT_TOL_M
    from bench.world.motions.base import TOUCH_M
    assert TOUCH_M >= CONTACT_TOL_M


def test_running_flights_are_ballistic():
    seq = _seq("run", frames=300, fps=60.0, seed=1, path="line")
    g = seq.checks["flight_g_fit"]
    assert len(g) >= 5 and np.allclose(g, 9.81, rtol=0.05)
    # about the requested 2.2 m/s, measured on the torso over the steady part
    m = seq.times >= 3.5
    d = np.linalg.norm(np.diff(seq.states[m, :2], axis=0), axis=1).sum()
    assert d / (seq.times[m][-1] - seq.times[m][0]) == pytest.approx(2.2, rel=0.1)


def test_slip_check_follows_the_motion_between_slow_frames():
    # At 5 fps a running foot can touch at one frame, fly, and touch again 20 cm further at
    # the next; the frames alone counted that as slip. The check follows the motion at
    # CHECK_HZ: the slip at 5 fps is the slip of the same motion captured at 60 fps.
    from bench.world.sequence import CHECK_HZ
    slow = _seq("run", frames=40, fps=5.0, seed=0, path="line")
    fast = _seq("run", frames=int(8 * CHECK_HZ), fps=CHECK_HZ, seed=0, path="line")
    assert slow.checks["stance_slip"]["max_step_slip_m"] < SLIP_MAX_M
    assert slow.checks["stance_slip"]["max_step_slip_m"] == pytest.approx(
        fast.checks["stance_slip"]["max_step_slip_m"], abs=1e-3)


@pytest.mark.parametrize("posture", ["head_bow", "elbow_fold", "arm_at_side", "feet_together"])
def test_each_hard_posture_reaches_its_angles_and_passes_the_physical_checks(posture):
    from bench.world.motions.posture import POSTURES_DEG
    seq = _seq("posture", frames=80, posture=posture)
    assert seq.checks["passed"], {k: v for k, v in seq.checks.items() if k != "capture_volume"}
    for name, deg in POSTURES_DEG[posture].items():
        a = np.degrees(seq.states[:, IDX[name]])
        assert np.min(np.abs(a - deg)) < 0.5, (name, deg)                   # reached and held
        assert np.sum(np.abs(a - deg) < 0.5) >= 5
    # feet on the floor throughout: the lowest point of the body's geoms at z = 0 (1 mm)
    body = [k for k, g in enumerate(seq.humanoid.geoms) if g.part != "seat"]
    low = geom_lowest_z([seq.humanoid.geoms[k] for k in body], seq.geom_xpos[:, body], seq.geom_xmat[:, body])
    np.testing.assert_allclose(low.min(axis=1), 0.0, atol=1e-3)
