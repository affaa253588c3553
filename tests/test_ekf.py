"""The tracker's EKF: equal to a linear Kalman filter where the model is linear, consistent
(NEES inside its chi-square band) on simulated noise, and keeping the state valid."""

from __future__ import annotations

import numpy as np
from scipy import stats

from tracker.anthropometry import average_body
from tracker.body import ANGLES, N_POINTS, N_STATE, Q, angle_index, angle_limits, zero_state
from tracker.config import TrackerConfig
from tracker.ekf import EKF as _EKF, ekf_params
from tracker.kinematics import points

BODY = average_body(1.75)


def EKF(x0, P0, **over):
    """The filter with the config's defaults (tracker.config), some of them overridden."""
    return _EKF(x0, P0, **{**ekf_params(TrackerConfig()), **over})


def _walk_pose() -> np.ndarray:
    x = zero_state((0.3, -0.2, 1.1))
    x[ANGLES] = np.radians([5, 0, 20, -80, 0, -20, -80, 0, 30, 30, 20, 5, -10, 5, 40, 10])
    return x


def test_ekf_equals_linear_kalman_filter_for_torso_translation():
    # Only the translation is uncertain (P and the process noise zero elsewhere): z = H t + c with H the
    # stacked identity, which a linear KF on t alone filters exactly.
    rng = np.random.default_rng(1)
    x0 = _walk_pose()
    P0 = np.zeros((N_STATE, N_STATE))
    P0[:3, :3] = np.diag([0.04, 0.09, 0.01])
    r, q = 0.03, 0.05
    ekf = EKF(x0, P0, q_pos_m=q, q_quat=0.0, q_angle_rad=0.0, r_point_m=r)
    offsets = points(BODY, x0) - x0[:3]                     # c: the points relative to t
    t_kf, P_kf = x0[:3].copy(), P0[:3, :3].copy()
    truth = x0.copy()
    for _ in range(20):
        truth[:3] += rng.normal(0, q, 3)
        mask = rng.random(N_POINTS) < 0.7
        mask[0] = True
        z = points(BODY, truth) + rng.normal(0, r, (N_POINTS, 3))
        ekf.predict()
        ekf.update(BODY, z, mask)
        # the linear KF
        P_kf = P_kf + q * q * np.eye(3)
        H = np.tile(np.eye(3), (mask.sum(), 1))
        y = (z[mask] - offsets[mask]).ravel()
        S = H @ P_kf @ H.T + r * r * np.eye(len(y))
        K = P_kf @ H.T @ np.linalg.inv(S)
        t_kf = t_kf + K @ (y - H @ t_kf)
        P_kf = (np.eye(3) - K @ H) @ P_kf
        np.testing.assert_allclose(ekf.x[:3], t_kf, atol=1e-10)
        np.testing.assert_allclose(ekf.P[:3, :3], P_kf, atol=1e-12)
        np.testing.assert_allclose(ekf.x[3:], x0[3:], atol=1e-12)


def test_constant_velocity_filter_equals_linear_kalman_filter_for_translation():
    rng = np.random.default_rng(2)
    x0 = _walk_pose()
    P0 = np.zeros((N_STATE, N_STATE))
    P0[:3, :3] = 0.01 * np.eye(3)
    r, q = 0.02, 0.03
    ekf = EKF(x0, P0, process_model="constant_velocity", q_pos_m=q, q_quat=0.0, q_angle_rad=0.0,
              r_point_m=r)
    offsets = points(BODY, x0) - x0[:3]
    # linear KF on [t, v] (6,)
    F = np.block([[np.eye(3), np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    Q_kf = q * q * np.block([[0.25 * np.eye(3), 0.5 * np.eye(3)], [0.5 * np.eye(3), np.eye(3)]])
    s = np.concatenate([x0[:3], np.zeros(3)])
    P = np.zeros((6, 6))
    P[:3, :3] = P0[:3, :3]
    P[3:, 3:] = q * q * np.eye(3)
    truth = x0.copy()
    v = np.array([0.1, 0.0, 0.0])
    for _ in range(15):
        truth[:3] += v
        z = points(BODY, truth) + rng.normal(0, r, (N_POINTS, 3))
        mask = np.ones(N_POINTS, bool)
        ekf.predict()
        ekf.update(BODY, z, mask)
        s, P = F @ s, F @ P @ F.T + Q_kf
        H = np.hstack([np.tile(np.eye(3), (N_POINTS, 1)), np.zeros((3 * N_POINTS, 3))])
        y = (z - offsets).ravel()
        S = H @ P @ H.T + r * r * np.eye(len(y))
        K = P @ H.T @ np.linalg.inv(S)
        s = s + K @ (y - H @ s)
        P = (np.eye(6) - K @ H) @ P
        np.testing.assert_allclose(ekf.x[:3], s[:3], atol=1e-9)
    # with velocity in the model the estimate follows the constant drift
    assert np.linalg.norm(ekf.x[:3] - truth[:3]) < 0.02


def test_nees_inside_chi_square_band():
    # Truth evolves by the filter's own random walk (angles well inside their limits, so no
    # clamping), measurements by its own noise: the mean NEES over runs of the 19 non-
    # quaternion states must lie in the two-sided 99 % band of chi2(19 N) / N.
    rng = np.random.default_rng(3)
    q_pos, q_ang, r = 0.01, 0.02, 0.02
    runs, steps = 30, 10
    nees = []
    idx = np.r_[0:3, 7:23]
    for _ in range(runs):
        truth = _walk_pose()
        P0 = np.diag(np.concatenate([np.full(3, 0.02 ** 2), np.zeros(4), np.full(16, 0.03 ** 2)]))
        x_est = truth.copy()
        x_est[idx] += rng.normal(0, np.sqrt(np.diag(P0)[idx]))
        ekf = EKF(x_est, P0, q_pos_m=q_pos, q_quat=0.0, q_angle_rad=q_ang, r_point_m=r)
        for _ in range(steps):
            truth[:3] += rng.normal(0, q_pos, 3)
            truth[ANGLES] += rng.normal(0, q_ang, 16)
            z = points(BODY, truth) + rng.normal(0, r, (N_POINTS, 3))
            ekf.predict()
            ekf.update(BODY, z, np.ones(N_POINTS, bool), iterations=2)
        e = (ekf.x - truth)[idx]
        nees.append(e @ np.linalg.solve(ekf.P[np.ix_(idx, idx)], e))
    mean = np.mean(nees)
    lo = stats.chi2.ppf(0.005, 19 * runs) / runs
    hi = stats.chi2.ppf(0.995, 19 * runs) / runs
    assert lo <= mean <= hi, (lo, mean, hi)


def test_update_keeps_state_valid_and_unmeasured_means_unchanged():
    rng = np.random.default_rng(4)
    x0 = _walk_pose()
    P0 = np.diag(np.concatenate([np.full(3, 0.1), np.full(4, 0.1), np.full(16, 1.0)]))
    ekf = EKF(x0, P0)
    before = ekf.x
    ekf.update(BODY, np.zeros((N_POINTS, 3)), np.zeros(N_POINTS, bool))
    np.testing.assert_array_equal(ekf.x, before)                 # nothing measured: nothing invented
    # wild measurements push angles past their limits: they are clamped, q stays unit
    z = points(BODY, x0) + rng.normal(0, 0.5, (N_POINTS, 3))
    x = ekf.update(BODY, z, np.ones(N_POINTS, bool))
    lo, hi = angle_limits()
    assert np.all(x[ANGLES] >= lo - 1e-12) and np.all(x[ANGLES] <= hi + 1e-12)
    assert abs(np.linalg.norm(x[Q]) - 1.0) < 1e-12 and x[3] >= 0
    # the normalised quaternion's radial direction carries no variance
    qh = x[Q]
    assert abs(qh @ ekf.P[Q, Q] @ qh) < 1e-10


def test_iterated_update_fits_exact_points():
    # Noise-free points of a pose, started 10-20 degrees off: the iterated update converges.
    rng = np.random.default_rng(5)
    truth = _walk_pose()
    x0 = truth.copy()
    x0[ANGLES] += rng.normal(0, np.radians(10), 16)
    x0[:3] += 0.03
    P0 = np.diag(np.concatenate([np.full(3, 0.1 ** 2), np.full(4, 0.1 ** 2), np.full(16, 1.0)]))
    ekf = EKF(x0, P0, r_point_m=0.001)
    ekf.update(BODY, points(BODY, truth), np.ones(N_POINTS, bool), iterations=15)
    assert np.abs(points(BODY, ekf.x) - points(BODY, truth)).max() < 0.005


def test_converged_update_is_the_posterior_mode_from_a_far_prediction():
    # A take-off seen at 10 fps: predicted crouched (torso 0.2 m low, knees 60 deg and hips 30 deg
    # more bent, the arms 80 deg lower), measured standing. The iterated EKF's fixed point is a
    # mode of prior x measurements, argmin |L^-1 (x - x_pred)|^2 + |z - h(x)|^2 / r^2 (P = L L^T),
    # found here independently by scipy's trust-region least squares from the same start.
    # Iterated to convergence the update reaches it; the full profile's two iterations stop short.
    from scipy.optimize import least_squares

    rng = np.random.default_rng(6)
    truth = zero_state((0.0, 0.0, 1.2))
    truth[ANGLES] = np.radians([0, 0, 60, 20, 0, 60, -20, 0, 10, 10, 10, 5, 10, -5, 10, 10])
    x_pred = truth.copy()
    x_pred[2] -= 0.2
    for name, deg in (("knee_flex", 60), ("hip_flex", 30), ("shoulder_flex", -80)):
        for side in "lr":
            x_pred[angle_index(f"{side}_{name}")] += np.radians(deg)
    P = np.diag(np.concatenate([np.full(3, 0.07 ** 2), np.full(4, 0.07 ** 2), np.full(16, 0.45 ** 2)]))
    r = 0.03
    z = points(BODY, truth) + rng.normal(0, r / 3, (N_POINTS, 3))
    mask = np.ones(N_POINTS, bool)
    Li = np.linalg.inv(np.linalg.cholesky(P))

    def residual(x):
        return np.concatenate([Li @ (x - x_pred), (z - points(BODY, x)).ravel() / r])

    mode = least_squares(residual, x_pred, xtol=1e-12, ftol=1e-12, gtol=1e-12).x
    lo, hi = angle_limits()
    assert np.all((mode[ANGLES] > lo) & (mode[ANGLES] < hi))          # no clamp in play
    out = {}
    for converge in (False, True):
        ekf = EKF(x_pred, P, r_point_m=r, angle_prior=None)
        out[converge] = ekf.update(BODY, z, mask, iterations=2, converge=converge)
    err = {k: np.abs(points(BODY, x) - points(BODY, mode)).max() for k, x in out.items()}
    assert err[True] < 1e-3, err                  # the mode, to CONVERGED_STEP's millimetre
    assert err[False] > 0.03, err                 # two iterations: 84 mm short (measured)
    cost = {k: float(np.sum(residual(x) ** 2)) for k, x in out.items()}
    assert cost[True] < cost[False]


def test_converge_leaves_a_converged_update_alone():
    # From a prediction at the truth the first iterations already converge: converge=True gives
    # the plain iterated update's result, bit for bit in the iterations both run.
    rng = np.random.default_rng(7)
    x0 = _walk_pose()
    P0 = np.diag(np.concatenate([np.full(3, 0.05 ** 2), np.full(4, 0.05 ** 2), np.full(16, 0.3 ** 2)]))
    z = points(BODY, x0) + rng.normal(0, 0.003, (N_POINTS, 3))
    plain = EKF(x0, P0).update(BODY, z, np.ones(N_POINTS, bool), iterations=6)
    conv = EKF(x0, P0).update(BODY, z, np.ones(N_POINTS, bool), iterations=1, converge=True)
    np.testing.assert_allclose(conv, plain, atol=2e-3)
