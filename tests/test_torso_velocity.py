"""The torso's velocity in the EKF's process model (switch ``torso_velocity``, tracker.ekf):
a subject turning at a constant rate is followed without the random walk's lag; the
generalised transition is the constant-velocity model's where every value moves and the
random walk's where none does; a quaternion sign flip flips its velocity too."""

from __future__ import annotations

import numpy as np

from tracker.anthropometry import average_body
from tracker.body import N_STATE, Q, zero_state
from tracker.config import TrackerConfig
from tracker.ekf import EKF, ekf_params
from tracker.kinematics import points
from tracker.rotations import quat_from_euler, quat_to_matrix

BODY = average_body(1.75)
NOISE_M = 0.015
P0 = np.diag(np.concatenate([np.full(3, 0.02 ** 2), np.full(4, 0.02 ** 2), np.full(16, 0.1 ** 2)]))


def _yaw_deg(q: np.ndarray) -> float:
    R = quat_to_matrix(q)
    return float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))


def _turning_yaw_errors(torso_velocity: bool, rate_deg: float = 7.0, frames: int = 40) -> np.ndarray:
    """Returns |yaw error| (deg) per frame of a filter fed the 23 points (+ noise) of a body
    standing still and turning about the vertical at rate_deg per frame."""
    rng = np.random.default_rng(4)
    cfg = TrackerConfig(torso_velocity=torso_velocity).resolved()
    x = zero_state((0.0, 0.0, 1.0))
    ekf = EKF(x, P0, **ekf_params(cfg))
    errs = []
    for k in range(1, frames + 1):
        truth = x.copy()
        truth[Q] = quat_from_euler(np.radians(rate_deg * k), 0.0, 0.0)
        ekf.predict()
        z = points(BODY, truth) + NOISE_M * rng.standard_normal((23, 3))
        est = ekf.update(BODY, z, np.ones(23, bool))
        errs.append(abs((_yaw_deg(est[Q]) - _yaw_deg(truth[Q]) + 180.0) % 360.0 - 180.0))
    return np.array(errs)


def test_a_turning_subject_is_followed_without_the_random_walks_lag():
    rw, tv = _turning_yaw_errors(False), _turning_yaw_errors(True)
    steady = slice(15, None)
    # the random walk's steady lag is a fixed fraction of the turn per frame; the velocity
    # model's vanishes once the rate is learned (noise only)
    assert np.mean(rw[steady]) > 1.0
    assert np.mean(tv[steady]) < 0.5 * np.mean(rw[steady])


def test_the_transition_is_the_constant_velocity_models_or_the_random_walks():
    kw = ekf_params(TrackerConfig(profile="paper").resolved())
    x0 = zero_state((0.0, 0.0, 1.0))
    cv = EKF(x0, P0, **{**kw, "process_model": "constant_velocity"})
    F, Qn = cv.transition()
    I, D = np.eye(N_STATE), np.diag(cv.q_diag)
    assert np.array_equal(F, np.block([[I, I], [np.zeros_like(I), I]]))
    assert np.allclose(Qn, np.block([[0.25 * D, 0.5 * D], [0.5 * D, D]]))
    rw = EKF(x0, P0, **kw)
    F, Qn = rw.transition()
    assert np.array_equal(F, I) and np.allclose(Qn, D)
    tv = EKF(x0, P0, **{**kw, "torso_velocity": True, "velocity_decay": TrackerConfig().torso_velocity_decay})
    F, Qn = tv.transition()
    n = N_STATE + 4
    assert F.shape == (n, n)
    # the quaternion's four values move with their velocity, nothing else does
    moved = np.flatnonzero(F[:N_STATE, N_STATE:].any(axis=1))
    assert np.array_equal(moved, np.arange(Q.start, Q.stop))
    # the velocity decays by the config's factor (a first-order Gauss-Markov velocity)
    assert np.allclose(np.diag(F)[N_STATE:], TrackerConfig().torso_velocity_decay)
    assert np.allclose(np.diag(Qn)[:N_STATE][Q], 0.25 * tv.q_diag[Q])
    assert np.allclose(np.diag(Qn)[:3], tv.q_diag[:3])


def test_a_quaternion_sign_flip_flips_its_velocity():
    kw = {**ekf_params(TrackerConfig().resolved()), "torso_velocity": True}
    ekf = EKF(zero_state((0.0, 0.0, 1.0)), P0, **kw)
    ekf.xa[N_STATE:] = [0.01, 0.02, 0.03, 0.04]
    ekf.xa[Q] = [-0.9, 0.1, 0.1, np.sqrt(1 - 0.81 - 0.02)]
    ekf._clamp()
    assert ekf.xa[Q.start] > 0
    assert np.allclose(ekf.xa[N_STATE:], [-0.01, -0.02, -0.03, -0.04])
