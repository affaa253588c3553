"""Metrics on hand-made truth/estimate pairs whose answers are worked out by hand."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bench.judge import metrics as M
from tracker.body import (ANGLES, ANGLE_NAMES, PART_NAMES, POINT_NAMES, Q, STATE_NAMES, BodyModel,
                         angle_index, zero_state)
from tracker.kinematics import points


def _body() -> BodyModel:
    # An adult-sized model: torso 0.6 m, head 0.24 m, upper arm 0.3 m, ... (half-dimensions)
    lam = ((0.1, 0.15, 0.3), (0.09, 0.09, 0.12),
           (0.05, 0.05, 0.15), (0.05, 0.05, 0.15), (0.04, 0.04, 0.13), (0.04, 0.04, 0.13),
           (0.07, 0.07, 0.22), (0.07, 0.07, 0.22), (0.05, 0.05, 0.22), (0.05, 0.05, 0.22))
    return BodyModel(lam=lam)


def _angle(name: str) -> int:
    return STATE_NAMES.index(name)


def test_scored_mask_is_every_frame_from_from_frame_whatever_the_modes():
    assert M.scored_mask(7).tolist() == [False, True, True, True, True, True, True]
    assert M.scored_mask(4, from_frame=0).all()
    assert M.scored_mask(4, from_frame=3).tolist() == [False, False, False, True]


def test_hold_last_estimate_fills_gaps_with_the_previous_estimate_and_leaves_the_start_empty():
    x = np.arange(6.0)[:, None] * np.ones((6, 2))
    x[[0, 3, 4]] = np.nan                           # nothing at frame 0 (no model yet) and at 3-4
    p = x[:, :1] * 10.0
    (xh, ph), held, estimated = M.hold_last_estimate(x, p)
    assert held.tolist() == [False, False, False, True, True, False]
    assert estimated.tolist() == [False, True, True, True, True, True]
    np.testing.assert_array_equal(xh[3:5], [[2.0, 2.0], [2.0, 2.0]])     # frame 2's estimate
    np.testing.assert_array_equal(ph[:, 0], [np.nan, 10, 20, 20, 20, 50])
    assert np.isnan(xh[0]).all()


def test_lost_frames_and_reacquisitions_counted_by_hand():
    modes = ["acquiring", "tracking", "lost", "lost", "acquiring", "refining", "tracking",
             "acquiring", "tracking"]
    assert M.lost_frames(modes) == 2
    # lost -> acquiring (frame 4) and tracking -> acquiring without a lost frame (frame 7)
    assert M.reacquisitions(modes) == 2
    assert M.reacquisitions(["acquiring", "refining", "tracking"]) == 0


def test_mpjpe_is_the_mean_over_scored_frames_and_all_points():
    n = 3
    p_true = np.zeros((n, 23, 3))
    p_est = np.zeros((n, 23, 3))
    p_est[0, :, 0] = 1.0                 # frame 0 unscored: 1000 mm everywhere, must not count
    p_est[1, 0] = (0.003, 0.004, 0.0)    # 5 mm on one point
    p_est[2, 5] = (0.0, 0.0, 0.023)      # 23 mm on another
    scored = np.array([False, True, True])
    err = M.point_errors_mm(p_true, p_est)
    assert err[1, 0] == pytest.approx(5.0)
    # (5 + 23) mm over 2 frames x 23 points
    assert M.mpjpe_mm(err, scored) == pytest.approx(28.0 / 46.0)
    per = M.mpjpe_mm_per_point(err, scored)
    assert per[POINT_NAMES[0]] == pytest.approx(2.5)
    assert per[POINT_NAMES[5]] == pytest.approx(11.5)
    assert per[POINT_NAMES[1]] == 0.0
    assert M.mpjpe_mm(err, np.zeros(n, bool)) is None


def test_angle_errors_are_wrapped():
    x_true = np.zeros((2, 23))
    x_est = np.zeros((2, 23))
    x_true[:, 7] = math.radians(179.0)
    x_est[:, 7] = math.radians(-179.0)       # 2 degrees away across the ±180 seam
    x_est[1, 8] = math.radians(-4.0)
    err = M.angle_errors_deg(x_true, x_est)
    assert err[0, 0] == pytest.approx(2.0)
    scored = np.array([True, True])
    mae, per = M.joint_angle_mae_deg(err, scored)
    # |2| + |2| + |-4| over 2 frames x 16 angles
    assert mae == pytest.approx(8.0 / 32.0)
    assert per[ANGLE_NAMES[0]] == pytest.approx(2.0)
    assert per[ANGLE_NAMES[1]] == pytest.approx(2.0)
    rmse, rper = M.joint_angle_rmse_deg(err, scored)
    assert rmse == pytest.approx(math.sqrt((4 + 4 + 16) / 32.0))
    assert rper[ANGLE_NAMES[1]] == pytest.approx(math.sqrt(16 / 2))


def test_rotation_angle_of_a_known_rotation():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rv = rng.normal(size=3)
        rv *= rng.uniform(0, math.pi) / np.linalg.norm(rv)
        Ra = Rotation.random(random_state=rng).as_matrix()
        Rb = Ra @ Rotation.from_rotvec(rv).as_matrix()
        assert M.rotation_angle_deg(Ra, Rb) == pytest.approx(math.degrees(np.linalg.norm(rv)), abs=1e-6)


def test_joint_rotation_error_is_relative_to_the_parent_part():
    body = _body()
    x_true = zero_state((0.0, 0.0, 1.0))
    x_true[_angle("l_shoulder_abd")] = math.radians(-80)
    x_true[_angle("l_elbow_flex")] = math.radians(30)
    x_est = x_true.copy()
    # 10 degrees more elbow flexion: only the elbow's relative rotation changes
    x_est[_angle("l_elbow_flex")] += math.radians(10)
    # and a torso turned 25 degrees about z: no joint's relative rotation changes
    x_est[Q] = Rotation.from_euler("z", 25, degrees=True).as_quat(scalar_first=True)
    err = M.joint_rotation_errors_deg(body, x_true[None], body, x_est[None])[0]
    joints = list(M.ROTATION_JOINTS)
    expect = np.zeros(len(joints))
    expect[joints.index("l_elbow")] = 10.0
    np.testing.assert_allclose(err, expect, atol=1e-6)
    assert M.torso_orientation_errors_deg(x_true[None], x_est[None])[0] == pytest.approx(25.0)


def test_shoulder_rotation_error_combines_its_three_axes():
    # Two shoulder angles off by a and b about the perpendicular axes x (abd) and -z (flex):
    # the error is the angle of Rx(a)·Rz(-b)'s difference, cross-checked with scipy.
    body = _body()
    x_true = zero_state((0.0, 0.0, 1.0))
    x_est = x_true.copy()
    a, b = math.radians(12), math.radians(9)
    x_est[_angle("l_shoulder_abd")] = a
    x_est[_angle("l_shoulder_flex")] = b
    err = M.joint_rotation_errors_deg(body, x_true[None], body, x_est[None])[0]
    # chain order abd then flex: R = Rx(a) Rz(-b) (AXES: abd ω=(1,0,0), flex ω=(0,0,-1))
    R = Rotation.from_rotvec([a, 0, 0]) * Rotation.from_rotvec([0, 0, -b])
    assert err[list(M.ROTATION_JOINTS).index("l_shoulder")] == pytest.approx(math.degrees(R.magnitude()), abs=1e-6)
    assert err[list(M.ROTATION_JOINTS).index("l_elbow")] == pytest.approx(0.0, abs=1e-6)


def test_torso_position_error():
    x_true = np.zeros((1, 23))
    x_est = np.zeros((1, 23))
    x_est[0, :3] = (0.01, 0.02, -0.02)           # 30 mm
    assert M.torso_position_errors_mm(x_true, x_est)[0] == pytest.approx(30.0)


def test_size_errors_and_convergence_frame():
    len_true = np.ones(10)
    len_est = np.ones((6, 10))
    len_est[0] = 1.3                      # frame 0: 30% off
    len_est[1, 2] = 0.94                  # frame 1: one part 6% off
    len_est[2, 4] = 1.04                  # frame 2: 4%, inside 5%
    len_est[3, 4] = 1.07                  # frame 3: out again
    len_est[4, 1] = 0.951                 # frames 4, 5 inside
    np.testing.assert_allclose(M.size_errors_pct(len_true, len_est)[1, 2], 6.0)
    assert M.size_accurate_frame(len_true, len_est) == 4
    assert M.size_accurate_frame(len_true, np.ones((3, 10))) == 0
    never = np.ones((3, 10))
    never[-1, 0] = 2.0
    assert M.size_accurate_frame(len_true, never) is None
    missing = np.ones((3, 10))
    missing[1] = np.nan                   # no body at frame 1: not converged there
    assert M.size_accurate_frame(len_true, missing) == 2


def test_head_found_rate_counts_missing_heads_as_misses():
    head_true = np.zeros((4, 3))
    head_est = np.array([[0.0, 0.0, 0.01], [0.0, 0.06, 0.0], [np.nan] * 3, [0.03, 0.04, 0.0]])
    # hits: 10 mm and exactly 50 mm; misses: 60 mm and not found
    assert M.head_found_rate(head_true, head_est) == pytest.approx(0.5)


def test_label_accuracy_pools_voxels_of_true_parts():
    true = [np.array([0, 0, 1, -1]), np.array([2, 2, 2])]
    est = [np.array([0, 1, 1, 0]), np.array([2, -1, 2])]
    # correct: 2 of 3 part voxels in frame 0 (the -1 voxel ignored), 2 of 3 in frame 1
    assert M.label_accuracy(true, est) == pytest.approx(4 / 6)
    assert M.label_accuracy([np.array([-1])], [np.array([0])]) is None


def test_compute_metrics_on_a_perfect_estimate_is_zero_and_on_a_shifted_one_is_the_shift():
    rng = np.random.default_rng(7)
    body = _body()
    n = 5
    x = np.tile(zero_state((0.0, 0.0, 1.0)), (n, 1))
    x[:, ANGLES] = rng.uniform(-0.3, 0.3, size=(n, 16))
    x[:, angle_index("l_knee_flex")] = 0.5
    x[:, angle_index("r_knee_flex")] = 0.5
    x[:, angle_index("l_elbow_flex")] = 0.5
    x[:, angle_index("r_elbow_flex")] = 0.5
    p = np.array([points(body, xi) for xi in x])
    lengths = np.tile([body.length(q) for q in PART_NAMES], (n, 1))
    modes = ["acquiring", "tracking", "tracking", "lost", "tracking"]
    head = p[:, POINT_NAMES.index("head_c")]
    m, per = M.compute_metrics(body_true=body, x_true=x, p_true=p, x_est=x, p_est=p, len_est=lengths,
                               modes=modes, head_est=head,
                               timings={"render": np.array([1.0, 2, 3, 4, 5])})
    assert m["mpjpe_mm"] == 0.0 and m["joint_angle_mae_deg"] == 0.0
    assert m["joint_rotation_error_deg_mean"] == pytest.approx(0.0, abs=1e-5)
    assert m["size_error_pct_max"] == 0.0 and m["size_accurate_frame"] == 0 and m["size_stable_frame"] == 0
    assert m["dimension_error_pct_max"] is None            # half-dimensions not given
    assert m["head_found_rate"] == 1.0 and m["lost_frames"] == 1 and m["reacquisitions"] == 1
    assert m["scored_frames"] == 4 and m["first_scored_frame"] == 1 and m["first_tracking_frame"] == 1
    assert m["acquisition_frames"] == 1 and m["acquisition_mpjpe_mm"] == 0.0
    assert m["shoulder_twist_error_deg"]["l"] == pytest.approx(0.0, abs=1e-5)
    assert m["timing_ms"] == {"render": 3.0}
    assert m["label_accuracy"] is None

    # The whole body shifted 20 mm along y: every point and the torso are 20 mm off, no angle is.
    x2 = x.copy()
    x2[:, 1] += 0.02
    p2 = p + [0.0, 0.02, 0.0]
    m2, per2 = M.compute_metrics(body_true=body, x_true=x, p_true=p, x_est=x2, p_est=p2, len_est=lengths,
                                 modes=modes, head_est=p2[:, 1])
    assert m2["mpjpe_mm"] == pytest.approx(20.0)
    assert m2["torso_position_error_mm"] == pytest.approx(20.0)
    assert m2["joint_angle_mae_deg"] == 0.0
    assert m2["head_found_rate"] == 1.0
    np.testing.assert_allclose(per2["mpjpe_mm"], 20.0)
    flat = M.scalar_metrics(m2)
    assert flat["mpjpe_mm"] == pytest.approx(20.0) and "mpjpe_mm_per_point" not in flat
    assert flat["size_error_pct.torso"] == 0.0


def test_compute_metrics_scores_a_tracker_that_never_reports_tracking():
    body = _body()
    x = np.tile(zero_state((0.0, 0.0, 1.0)), (3, 1))
    p = np.array([points(body, xi) for xi in x])
    m, _ = M.compute_metrics(body_true=body, x_true=x, p_true=p, x_est=x, p_est=p + [0.0, 0.0, 0.01],
                             len_est=np.full((3, 10), np.nan), modes=["acquiring", "refining", "refining"],
                             head_est=np.full((3, 3), np.nan))
    assert m["scored_frames"] == 2 and m["first_tracking_frame"] is None
    assert m["mpjpe_mm"] == pytest.approx(10.0)                # scored although never "tracking"
    assert m["size_accurate_frame"] is None and m["size_error_pct_max"] is None
    assert m["head_found_rate"] == 0.0


def test_compute_metrics_without_any_estimate_scores_nothing_and_counts_it():
    body = _body()
    x = np.tile(zero_state((0.0, 0.0, 1.0)), (3, 1))
    p = np.array([points(body, xi) for xi in x])
    m, _ = M.compute_metrics(body_true=body, x_true=x, p_true=p, x_est=np.full_like(x, np.nan),
                             p_est=np.full_like(p, np.nan), len_est=np.full((3, 10), np.nan),
                             modes=["lost"] * 3, head_est=np.full((3, 3), np.nan))
    assert m["mpjpe_mm"] is None and m["unestimated_frames"] == 2 and m["held_frames"] == 0
