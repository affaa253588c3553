"""The shoulders' axial rotation (``twist_prior``, ``q_twist_scale``, tracker.ekf): held near
neutral where the points do not determine it (elbow straight), left to the points where they do
(elbow bent), the prior's update equal to the textbook Kalman update, and the paper profile's
filter the plain EKF it was."""

from __future__ import annotations

import numpy as np

from tracker.anthropometry import average_body
from tracker.body import ANGLES, N_POINTS, N_STATE, POINT_INDEX, angle_index, clamp_state, zero_state
from tracker.config import TrackerConfig
from tracker.ekf import EKF, TWIST_ANGLES, _angle_prior_update, ekf_params
from tracker.kinematics import points, points_and_jacobian

BODY = average_body(1.75)
PAPER, FULL = TrackerConfig(profile="paper").resolved(), TrackerConfig(profile="full").resolved()
TWIST = [angle_index(n) for n in TWIST_ANGLES]
ELBOW = [angle_index(n) for n in ("l_elbow_flex", "r_elbow_flex")]
NOISE_M = 0.015                     # per-coordinate point noise (m): the issue's, half the filter's r_point_m


def _arms_down(elbow_deg: float, twist_deg: tuple[float, float]) -> np.ndarray:
    """Returns a standing state, arms down at the sides (abduction -80 deg), elbows and twists as given."""
    x = zero_state((0.0, 0.0, 1.0))
    for side in "lr":
        x[angle_index(f"{side}_shoulder_abd")] = np.radians(-80.0)
    x[ELBOW] = np.radians(elbow_deg)
    x[TWIST] = np.radians(twist_deg)
    return x


def _track(cfg: TrackerConfig, truth: np.ndarray, x0: np.ndarray, rng: np.random.Generator,
           frames: int = 100, angle_sd: float = 0.1) -> np.ndarray:
    """Returns the (frames, 23) estimates of a filter with cfg's parameters fed the truth's 23
    points plus noise, every frame, from x0 (angles' initial std angle_sd, rad)."""
    P0 = np.diag(np.concatenate([np.full(3, 0.02 ** 2), np.full(4, 0.02 ** 2), np.full(16, angle_sd ** 2)]))
    ekf = EKF.from_config(x0, P0, cfg)
    z_true = points(BODY, truth)
    out = []
    for _ in range(frames):
        ekf.predict()
        z = z_true + rng.normal(0.0, NOISE_M, (N_POINTS, 3))
        out.append(ekf.update(BODY, z, np.ones(N_POINTS, bool), iterations=cfg.ekf_iterations))
    return np.array(out)


def test_a_straight_arm_keeps_its_twist_where_the_points_say_nothing():
    # elbow straight: the twist moves no point. Full profile: within 15 deg of the truth (0, also
    # its start and its prediction) in every one of 100 frames, both arms, three noise draws
    # (measured when written: 7.7 deg at worst). The same filter without the prior, on the same
    # noise, walks away (measured: to the 90 deg limit in every draw), and so does the paper's.
    truth = _arms_down(0.0, (0.0, 0.0))
    worst = {}
    no_prior = TrackerConfig(twist_prior=False).resolved()
    for name, cfg in (("full", FULL), ("no prior", no_prior), ("paper", PAPER)):
        runs = [_track(cfg, truth, truth, np.random.default_rng(seed)) for seed in (1, 2, 3)]
        worst[name] = max(np.degrees(np.abs(r[:, TWIST]).max()) for r in runs)
    assert worst["full"] < 15.0 and worst["no prior"] > 45.0 and worst["paper"] > 45.0, worst


def test_a_bent_arm_takes_its_twist_from_the_points_not_the_prior():
    # elbow bent 60 deg, twists +-40 deg, the filter started at twist 0 with a broad covariance
    # (0.5 rad, as after a re-acquisition): the points determine the twist better than
    # twist_prior_deg from the first update on, so the prior never acts: the run with it off, on
    # the same noise, is the same run; and the twists converge to the truth (measured when
    # written: mean error -0.4 and -0.5 deg over frames 50-99)
    truth = _arms_down(60.0, (40.0, -40.0))
    x0 = truth.copy()
    x0[TWIST] = 0.0
    on = _track(FULL, truth, x0, np.random.default_rng(4), angle_sd=0.5)
    off = _track(TrackerConfig(twist_prior=False).resolved(), truth, x0, np.random.default_rng(4), angle_sd=0.5)
    np.testing.assert_allclose(on, off, atol=1e-12)
    err = np.degrees(on[50:, TWIST] - truth[TWIST])
    assert np.all(np.abs(err.mean(axis=0)) < 3.0), err.mean(axis=0)


def test_the_prior_update_is_the_textbook_kalman_update_with_its_variance():
    # a random covariance, the twists' variances above the prior's: each is measured as 0 with
    # R = s^2 = sd^2 P_ii / (P_ii - sd^2), one after the other, by K = P H^T (H P H^T + R)^-1;
    # the last leaves its variance at sd^2, the first's is then at most that (the second update
    # also informs it through their correlation). An angle already inside is not touched.
    rng = np.random.default_rng(5)
    A = rng.normal(size=(N_STATE, N_STATE))
    P = A @ A.T / N_STATE + 0.5 * np.eye(N_STATE)
    x = rng.normal(size=N_STATE)
    sd = np.radians(20.0)
    idx = np.array(TWIST)
    xt, Pt = x.copy(), P.copy()
    for i in idx:
        s2 = sd ** 2 * Pt[i, i] / (Pt[i, i] - sd ** 2)
        H = np.zeros((1, N_STATE))
        H[0, i] = 1.0
        K = Pt @ H.T @ np.linalg.inv(H @ Pt @ H.T + s2)
        xt = xt + (K @ (0.0 - H @ xt)).ravel()
        Pt = (np.eye(N_STATE) - K @ H) @ Pt
    xp, Pp = _angle_prior_update(x, P, idx, np.zeros(2), np.full(2, sd))
    np.testing.assert_allclose(xp, xt, atol=1e-12)
    np.testing.assert_allclose(Pp, Pt, atol=1e-12)
    assert abs(Pp[idx[-1], idx[-1]] - sd ** 2) < 1e-12 and Pp[idx[0], idx[0]] <= sd ** 2 + 1e-12
    small = P.copy()
    small[idx, idx] = 0.5 * sd ** 2
    xs, Ps = _angle_prior_update(x, small, idx, np.zeros(2), np.full(2, sd))
    np.testing.assert_array_equal(xs, x)
    np.testing.assert_allclose(Ps, small, atol=1e-15)


def test_a_twist_nothing_measures_relaxes_to_neutral_as_the_scalar_recursion_says():
    # only the torso's own points measured: the twists are uncorrelated with everything
    # measured, so per frame P- = P + q^2 and, above the prior, m <- m sd^2 / P-, P <- sd^2
    cfg = FULL
    x0 = _arms_down(0.0, (50.0, -30.0))
    P0 = np.diag(np.concatenate([np.full(3, 0.02 ** 2), np.full(4, 0.02 ** 2), np.full(16, 0.1 ** 2)]))
    ekf = EKF.from_config(x0, P0, cfg)
    mask = np.zeros(N_POINTS, bool)
    mask[[POINT_INDEX[p] for p in ("torso_c", "neck", "l_hip", "r_hip")]] = True
    m, var = x0[TWIST].copy(), np.full(2, 0.1 ** 2)
    sd2, q2 = np.radians(cfg.twist_prior_deg) ** 2, (cfg.q_angle_rad * cfg.q_twist_scale) ** 2
    for _ in range(30):
        ekf.predict()
        x = ekf.update(BODY, points(BODY, x0), mask)
        var = var + q2
        above = var > sd2
        m = np.where(above, m * sd2 / var, m)
        var = np.where(above, sd2, var)
        np.testing.assert_allclose(x[TWIST], m, atol=1e-9)
        np.testing.assert_allclose(np.diag(ekf.P)[TWIST], var, rtol=1e-9)
    assert np.all(np.abs(np.degrees(m)) < np.abs([50.0, 30.0]))


def test_the_paper_profile_filter_is_the_plain_ekf():
    # switches off: one q for every angle, no prior, and one update is the textbook EKF step
    # (K = P H^T (H P H^T + R)^-1 at the prediction, then the angle limits), computed here
    kw = ekf_params(PAPER)
    assert "angle_prior" not in kw and np.ndim(kw["q_angle_rad"]) == 0
    assert "angle_prior" in ekf_params(FULL)
    rng = np.random.default_rng(6)
    x0 = _arms_down(30.0, (10.0, -10.0))
    P0 = np.diag(np.concatenate([np.full(3, 0.02 ** 2), np.full(4, 0.02 ** 2), np.full(16, 0.2 ** 2)]))
    ekf = EKF.from_config(x0, P0, PAPER)
    ekf.predict()
    Pm = P0 + np.diag(np.concatenate([np.full(3, PAPER.q_pos_m ** 2), np.full(4, PAPER.q_quat ** 2),
                                      np.full(16, PAPER.q_angle_rad ** 2)]))
    np.testing.assert_allclose(ekf.P, Pm, atol=1e-15)
    z = points(BODY, x0) + rng.normal(0.0, 0.02, (N_POINTS, 3))
    x = ekf.update(BODY, z, np.ones(N_POINTS, bool), iterations=PAPER.ekf_iterations)
    p, H = points_and_jacobian(BODY, x0)
    K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + PAPER.r_point_m ** 2 * np.eye(3 * N_POINTS))
    x_tb = clamp_state(x0 + K @ (z - p).ravel())
    P_tb = (np.eye(N_STATE) - K @ H) @ Pm
    np.testing.assert_allclose(x, x_tb, atol=1e-10)
    np.testing.assert_allclose(ekf.P[ANGLES, ANGLES], P_tb[ANGLES, ANGLES], atol=1e-10)
    # q_twist_scale: the twists' own process noise, the other angles' unchanged
    scaled = EKF.from_config(x0, P0, TrackerConfig(q_twist_scale=1 / 3).resolved())
    scaled.predict()
    q2 = np.diag(scaled.P - P0)
    np.testing.assert_allclose(q2[TWIST], (FULL.q_angle_rad / 3) ** 2)
    others = [i for i in range(ANGLES.start, N_STATE) if i not in TWIST]
    np.testing.assert_allclose(q2[others], FULL.q_angle_rad ** 2)
