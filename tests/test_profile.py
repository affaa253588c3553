"""The tracker's profiles: ``paper`` differs from ``full`` in exactly the documented switches, an
explicit switch overrides its profile, a scenario round-trips with them, and each switch turns
its addition on and off (checked against the geoms' truth or an independent computation)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.sensing.geom_voxels import voxelize_geoms
from bench.reference import field_docs
from bench.scenario import (MotionConfig, Scenario, ScenarioError, scenario_from_dict, scenario_hash,
                            scenario_to_dict, scenario_to_toml)
from bench.world.sequence import generate_sequence
from tracker import Tracker, TrackerConfig
from tracker import acquisition as acq_mod
from tracker import labeling as lab_mod
from tracker import tracker as trk_mod
from tracker.body import PART_NAMES, POINT_INDEX, Q, angle_index
from tracker.config import BENCH_KEYS, PROFILES, SWITCHES
from tracker.grid import VoxelGrid
from tracker.head import find_head
from tracker.kinematics import points as model_points
from tracker.rotations import matrix_to_quat, quat_to_matrix
from tracker.ekf import ekf_params
from tracker.voxels import VoxelSet

#: the walking frames' voxel size: the paper's 25 mm (at 30 mm this walk's acquisition now misfits
#: the legs, test_acquisition_steps.test_at_30_mm_the_legs_are_fitted_too, and the repair test
#: started from that model; the figures in comments were measured at 30 mm)
VOXEL = 0.025
PAPER, FULL = TrackerConfig(profile="paper").resolved(), TrackerConfig(profile="full").resolved()


# ----------------------------------------------------------------------------- the contract

def test_paper_and_full_differ_in_exactly_the_documented_switches():
    differ = {f.name for f in dataclasses.fields(TrackerConfig)
              if getattr(PAPER, f.name) != getattr(FULL, f.name)} - {"profile"}
    assert differ == set(SWITCHES)
    # the switches are the fields that default to None ("as the profile says"), each in both
    # profiles, and nothing else is
    none_fields = {f.name for f in dataclasses.fields(TrackerConfig) if f.default is None} - set(BENCH_KEYS)
    assert none_fields == set(SWITCHES)
    assert all(set(v) == set(SWITCHES) for v in PROFILES.values())
    assert set(PROFILES) == set(dataclasses.fields(TrackerConfig)[
        [f.name for f in dataclasses.fields(TrackerConfig)].index("profile")].metadata["choices"])
    # the profile's values are what resolved() gives, and every switch says it is beyond the paper
    for prof, cfg in (("paper", PAPER), ("full", FULL)):
        assert {k: getattr(cfg, k) for k in SWITCHES} == PROFILES[prof]
    docs = field_docs(TrackerConfig)
    assert all(docs.get(k, "").startswith("beyond the paper") for k in SWITCHES)
    assert PAPER.ekf_iterations == 1 and FULL.ekf_iterations == 2
    # resolving twice changes nothing; the default config is the full profile
    assert PAPER.resolved() == PAPER and TrackerConfig().resolved() == FULL


@pytest.mark.parametrize("switch", SWITCHES)
def test_an_explicit_switch_overrides_its_profile(switch):
    for prof, other in (("paper", "full"), ("full", "paper")):
        value = PROFILES[other][switch]
        cfg = TrackerConfig(profile=prof, **{switch: value}).resolved()
        diff = {k for k in SWITCHES if getattr(cfg, k) != PROFILES[prof][k]}
        assert diff == {switch} and getattr(cfg, switch) == value


def test_scenario_with_switches_round_trips_and_validates():
    d = {"name": "t", "tracker": {"profile": "paper", "limb_repair": True, "ekf_iterations": 3}}
    s = scenario_from_dict(d)
    assert s.tracker.limb_repair is True and s.tracker.head_fallback is None
    # unresolved: the None switches are not written, and it reloads to the same scenario and hash
    t = scenario_to_dict(s)["tracker"]
    assert t["profile"] == "paper" and "head_fallback" not in t and t["limb_repair"] is True
    import tomllib
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    assert back == s and scenario_hash(back) == scenario_hash(s)
    # resolved: every switch written, and it reloads to the same (resolved) config and hash
    r = dataclasses.replace(s, tracker=s.tracker.resolved())
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(r)))
    assert back == r and scenario_hash(back) == scenario_hash(r)
    assert back.tracker.limb_repair is True and back.tracker.head_fallback is False
    assert back.tracker.ekf_iterations == 3
    for bad in ({"limb_repair": 1}, {"ekf_iterations": 0}, {"profile": "fast"}):
        with pytest.raises(ScenarioError, match="tracker"):
            scenario_from_dict({"tracker": bad})


def test_the_tracker_runs_the_resolved_config():
    assert Tracker(TrackerConfig(profile="paper", limb_repair=True)).config == \
        TrackerConfig(profile="paper", limb_repair=True).resolved()
    assert Tracker().config == FULL


# ----------------------------------------------------------------------------- fixtures

def _bounds(c):
    return np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])


@pytest.fixture(scope="module")
def frames():
    """(grid, true part per occupied voxel, true points (23, 3), true state) of 4 walking frames."""
    seq = generate_sequence(Scenario(frames=4, fps=10.0, motion=MotionConfig(kind="walk")))
    out = []
    for i in range(4):
        grid, lab = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i],
                                   _bounds(seq.states[i, :3]), VOXEL)
        out.append((grid, lab[tuple(grid.occupied_indices().T)], seq.points[i], seq.states[i]))
    return out


@pytest.fixture(scope="module")
def acquired(frames):
    """A full-profile tracker after the first two frames (acquisition, one tracked frame)."""
    tr = Tracker(TrackerConfig())
    for g, *_ in frames[:2]:
        tr.step(g)
    return tr


def _label(vs, body, x_pred, cfg, **kw):
    return lab_mod.label_paper(vs, body, x_pred, head_search_radius=cfg.head_search_radius_m,
                               limb_gate=cfg.limb_gate, switches=cfg, **kw)


def _off(switch, **more):
    return dataclasses.replace(FULL, **{switch: PROFILES["paper"][switch]}, **more)


# ----------------------------------------------------------------------------- each switch

def test_ekf_iterations_is_the_number_of_tracking_relinearisations(frames, monkeypatch):
    # the tracking update is linearised ekf_iterations times: count the Jacobians it evaluates
    from tracker import ekf as ekf_mod
    calls = []
    real = ekf_mod.points_and_jacobian
    monkeypatch.setattr(ekf_mod, "points_and_jacobian", lambda *a: calls.append(1) or real(*a))
    for n in (1, 2, 4):
        tr = Tracker(TrackerConfig(profile="paper", ekf_iterations=n))
        tr.step(frames[0][0])
        calls.clear()
        tr.step(frames[1][0])
        assert len(calls) == n


def test_ekf_converge_follows_a_jumps_take_off():
    # A jump at 10 fps on the geoms' voxels (25 mm, paper.toml's): between the crouch and the
    # take-off frame the torso rises about 0.2 m, the knees straighten and the arms swing up.
    # The labeling measures the take-off well; two EKF iterations from the crouched prediction
    # leave the model far from those points, iterated to convergence it reaches them
    # (tracker.ekf). On this sequence: 24 mm against 85 mm at the take-off (measured).
    n = 30
    seq = generate_sequence(Scenario(frames=n, fps=10.0, motion=MotionConfig(kind="jump")))
    lo, hi = np.array([-1.5, -1.5, -0.05]), np.array([1.5, 1.5, 2.4])
    grids = [voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[i], seq.geom_xmat[i], (lo, hi), 0.025)[0]
             for i in range(n)]
    take_off = int(np.argmax(np.diff(seq.states[:, 2]))) + 1           # the torso's largest rise
    assert np.diff(seq.states[:, 2])[take_off - 1] > 0.1
    err = {}
    for cfg in (FULL, _off("ekf_converge")):
        tr = Tracker(cfg)
        for g in grids[:take_off + 1]:
            est = tr.step(g)
        err[cfg.ekf_converge] = 1e3 * np.mean(np.linalg.norm(model_points(est.body, est.x) - seq.points[take_off], axis=1))
    assert err[True] < 40.0, err                  # the bound on a run's MPJPE
    assert err[False] > 2 * err[True], err


def test_limb_repair_repose_a_limb_the_ekf_left_on_the_wrong_side(frames, acquired):
    # The left arm predicted raised above the head (abduction +80 deg) with a tight covariance,
    # the voxels showing it lowered: the EKF alone stays near the prediction, the repair
    # re-poses the arm onto its measured points (truth: the geoms' sites).
    grid, _, truth, _ = frames[2]
    hands = []
    for cfg in (FULL, _off("limb_repair")):
        tr = Tracker(cfg)
        tr.body = acquired.body
        tr.ekf = trk_mod.EKF(acquired.ekf.x, acquired.ekf.P, **tr._ekf_kwargs)
        tr.refining, tr.lost = False, False
        i = angle_index("l_shoulder_abd")
        tr.ekf.xa[i] = np.radians(80.0)
        tr.ekf.Pa[i, :] = tr.ekf.Pa[:, i] = 0.0
        tr.ekf.Pa[i, i] = np.radians(2.0) ** 2
        tr.ekf.q_diag[i] = np.radians(2.0) ** 2
        est = tr.step(grid)
        hands.append(np.linalg.norm(model_points(est.body, est.x)[POINT_INDEX["l_hand"]] - truth[POINT_INDEX["l_hand"]]))
    with_repair, without = hands
    # measured when written: 0.033 m with the repair, 0.33 m without; 0.29 m without once the
    # twist prior (acting in the acquisition's fit) and the learning length network changed
    # the acquired pose and lengths a little
    assert with_repair < 0.10 and without > 0.2, hands


def test_limb_attachment_finds_a_limb_far_from_its_prediction(frames, acquired):
    # the left arm predicted raised above the head (abduction +80 deg, truth about -35): its
    # voxels lie beyond the gate of every predicted limb part and stay unassigned; attached
    # where their component meets the torso, they are the left arm's (geom truth)
    grid, truth_lab, _, _ = frames[2]
    vs = VoxelSet(grid)
    x = acquired.ekf.x
    x[angle_index("l_shoulder_abd")] = np.radians(80.0)
    arm = np.isin(truth_lab, [PART_NAMES.index("l_upper_arm"), PART_NAMES.index("l_lower_arm")])
    got = {}
    for name, cfg in (("on", FULL), ("off", _off("limb_attachment"))):
        fl = _label(vs, acquired.body, x, cfg)
        got[name] = float(np.mean(fl.limb_masks["l_arm"][arm]))
    assert got["on"] > 0.8 and got["off"] < got["on"] - 0.3, got


def test_head_fallback_searches_the_whole_volume(frames, acquired):
    # the prediction 0.6 m to the side: nothing head-like within the search radius
    grid, _, truth, _ = frames[2]
    vs = VoxelSet(grid)
    x = acquired.ekf.x
    x[1] += 0.6
    on = _label(vs, acquired.body, x, FULL)
    off = _label(vs, acquired.body, x, _off("head_fallback"))
    assert on.measured[POINT_INDEX["head_c"]] and np.linalg.norm(on.points[POINT_INDEX["head_c"]] - truth[POINT_INDEX["head_c"]]) < 0.03
    assert not off.measured[POINT_INDEX["head_c"]] or np.linalg.norm(off.points[POINT_INDEX["head_c"]] - truth[POINT_INDEX["head_c"]]) > 0.1


def test_lost_track_off_tracks_through_a_frame_it_cannot_explain(frames):
    rng = np.random.default_rng(3)
    g0 = frames[0][0]
    noise = VoxelGrid(rng.random(g0.occupancy.shape) < 0.01, g0.origin, g0.voxel_size)
    modes = {}
    for name, cfg in (("on", FULL), ("off", _off("lost_track"))):
        tr = Tracker(cfg)
        modes[name] = [tr.step(g).mode for g in (frames[0][0], frames[1][0], noise, frames[2][0])]
    assert modes["on"][2] == "lost" and modes["on"][3] == "acquiring"
    assert modes["off"][0] == "acquiring" and "lost" not in modes["off"] and "acquiring" not in modes["off"][1:]


def test_cheap_reacquisition_recovers_without_full_acquisition(frames, monkeypatch):
    calls = []
    real = trk_mod.acquire
    monkeypatch.setattr(trk_mod, "acquire", lambda *a, **k: calls.append(1) or real(*a, **k))
    empty = VoxelGrid(np.zeros((8, 8, 8), bool), np.zeros(3), VOXEL)
    n = {}
    for name, cfg in (("on", FULL), ("off", _off("cheap_reacquisition"))):
        tr = Tracker(cfg)
        tr.step(frames[0][0])
        tr.step(frames[1][0])
        calls.clear()
        assert tr.step(empty).mode == "lost"
        est = tr.step(frames[2][0])
        assert est.mode == "acquiring"
        n[name] = len(calls)
    assert n == {"on": 0, "off": 1}


def test_torso_start_from_prediction_or_from_the_non_head_centroid(frames, acquired, monkeypatch):
    # the first torso template's axis: the predicted torso's down axis, or (the paper) the
    # direction from the neck to the centroid of the non-head voxels, computed here
    grid = frames[2][0]
    vs = VoxelSet(grid)
    x = acquired.ekf.x
    starts = []
    real = lab_mod.tp.fit
    monkeypatch.setattr(lab_mod.tp, "fit", lambda pts, t, *a, **k: starts.append((pts, t)) or real(pts, t, *a, **k))
    fl_on = _label(vs, acquired.body, x, FULL)
    pts_on, t_on = starts[0]
    np.testing.assert_allclose(t_on.axis, -quat_to_matrix(x[Q])[:, 2], atol=1e-12)
    starts.clear()
    _label(vs, acquired.body, x, _off("torso_from_prediction"))
    pts_off, t_off = starts[0]
    a = pts_off.mean(axis=0) - fl_on.points[POINT_INDEX["neck"]]
    np.testing.assert_allclose(t_off.axis, a / np.linalg.norm(a), atol=1e-9)


def test_torso_elliptic_measures_the_twist_the_prediction_lacks(frames, acquired):
    # the predicted torso twisted 30 deg about its long axis: the elliptic cross-section turns
    # the measured torso back to the true facing; the paper's round template keeps the twist
    grid, _, _, x_true = frames[2]
    vs = VoxelSet(grid)
    x = acquired.ekf.x
    R = quat_to_matrix(x[Q])
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    x[Q] = matrix_to_quat(R @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))
    left_true = quat_to_matrix(x_true[Q])[:, 1]
    err = {}
    for name, cfg in (("on", FULL), ("off", _off("torso_elliptic"))):
        fl = _label(vs, acquired.body, x, cfg)
        err[name] = np.degrees(np.arccos(np.clip(fl.torso_R[:, 1] @ left_true, -1, 1)))
    # measured when written: 13.2 deg with the cross-section, 30.0 deg (the whole twist) without
    assert err["on"] < 16.0 and err["off"] > 25.0, err


def test_joint_flesh_goes_to_the_torso_and_is_torso(frames, acquired):
    # the voxels the addition relabels are the torso's own (shoulder girdle, pelvis) by the
    # geoms' truth, and it changes no other label
    grid, truth_lab, _, _ = frames[2]
    vs = VoxelSet(grid)
    x = acquired.ekf.x
    on = _label(vs, acquired.body, x, FULL).labels
    off = _label(vs, acquired.body, x, _off("joint_flesh_to_torso")).labels
    changed = on != off
    assert changed.sum() >= 5
    assert np.all(on[changed] == PART_NAMES.index("torso"))
    assert np.mean(truth_lab[changed] == PART_NAMES.index("torso")) > 0.5


def test_part_fit_restart_recovers_a_part_predicted_off_its_voxels():
    # a solid cylinder along +x from the anchor, predicted along +y: from the prediction the
    # template holds none of it beyond the joint's flesh (skip, which does not steer) and
    # cannot turn; restarted from the voxels' direction it does
    rng = np.random.default_rng(5)
    n = 4000
    along = rng.uniform(0, 0.3, n)
    r, phi = 0.05 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    pts = np.stack([along, r * np.cos(phi), r * np.sin(phi)], axis=1)
    a_pred = np.array([0.0, 1.0, 0.0])
    on, _ = lab_mod._fit_part(pts, np.zeros(3), a_pred, 0.3, 0.06, skip=0.12, restart=True)
    off, _ = lab_mod._fit_part(pts, np.zeros(3), a_pred, 0.3, 0.06, skip=0.12, restart=False)
    assert on.axis @ [1.0, 0.0, 0.0] > np.cos(np.radians(5))
    assert off.axis @ [1.0, 0.0, 0.0] < np.cos(np.radians(45))


def test_head_centre_cuts_off_is_the_head_spheres_mean(frames):
    # without the cuts the centre is the mean of the head voxels (the paper); with them it is
    # nearer the true head centre (geom truth)
    grid, _, truth, _ = frames[0]
    vs = VoxelSet(grid)
    on = find_head(vs, 0.07, 0.125, up=np.array([0.0, 0.0, 1.0]), label_radius=0.125 + VOXEL)
    off = find_head(vs, 0.07, 0.125, up=np.array([0.0, 0.0, 1.0]), label_radius=0.125 + VOXEL,
                    centre_cuts=False)
    np.testing.assert_allclose(off.centre, vs.pts[off.mask].mean(axis=0), atol=1e-12)
    t = truth[POINT_INDEX["head_c"]]
    assert np.linalg.norm(on.centre - t) < np.linalg.norm(off.centre - t)


@pytest.mark.parametrize("switch, module, helper, more", [
    ("head_profile", "acquisition", "head_profile", {}),
    # the growth bound measures the same runs before growth: off with it
    ("torso_width_run", "acquisition", "_half_width", {"torso_growth_bound": False}),
    ("joined_limbs", "limb_acquisition", "_joined", {})])
def test_acquisition_switches_gate_their_step(frames, monkeypatch, switch, module, helper, more):
    # the step runs only with the switch on (counted); the head profile changes the head here
    # (the half-width and the join change nothing on this frame: its torso grows to its width
    # and its limbs are apart)
    import importlib
    mod = importlib.import_module(f"tracker.{module}")
    calls = []
    real = getattr(mod, helper)
    monkeypatch.setattr(mod, helper, lambda *a, **k: calls.append(1) or real(*a, **k))
    vs = VoxelSet(frames[0][0])
    kw = dict(head_min_diameter=FULL.head_min_diameter_m, head_max_diameter=FULL.head_max_diameter_m,
              ekf_kwargs=ekf_params(TrackerConfig()))
    on = acq_mod.acquire(vs, switches=FULL, **kw)
    n_on = len(calls)
    off = acq_mod.acquire(vs, switches=_off(switch, **more), **kw)
    assert n_on >= 1 and len(calls) == n_on
    if switch == "head_profile":
        assert on.body.lam[PART_NAMES.index("head")] != off.body.lam[PART_NAMES.index("head")]


def test_joint_on_limb_axis_moves_only_the_joints_onto_the_limbs(frames):
    # off, each shoulder / hip is the centroid of its limb's border with the torso (the paper);
    # on, it moves onto the limb's axis, nearer the true joint (geom truth), by at most a few cm
    grid, _, truth, _ = frames[0]
    vs = VoxelSet(grid)
    kw = dict(head_min_diameter=FULL.head_min_diameter_m, head_max_diameter=FULL.head_max_diameter_m,
              ekf_kwargs=ekf_params(TrackerConfig()))
    on = acq_mod.acquire(vs, switches=FULL, **kw)
    off = acq_mod.acquire(vs, switches=_off("joint_on_limb_axis"), **kw)
    joints = [POINT_INDEX[j] for j in ("l_shoulder", "r_shoulder", "l_hip", "r_hip")]
    move = np.linalg.norm(on.points[joints] - off.points[joints], axis=1)
    assert np.all(move > 0) and np.all(move < 0.08), move
    e_on = np.linalg.norm(on.points[joints] - truth[joints], axis=1).mean()
    e_off = np.linalg.norm(off.points[joints] - truth[joints], axis=1).mean()
    assert e_on < e_off, (e_on, e_off)
