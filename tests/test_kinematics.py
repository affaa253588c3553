"""Cross-checks of the twist kinematics: MuJoCo's sites, finite differences, the table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.world.humanoid import build_humanoid
from tests.conftest import random_states
from tracker import kinematics as K
from tracker.body import (ANGLES, AXES, POINT_NAMES, Q, BodyModel, angle_index, angle_limits, clamp_state,
                         zero_state)


def test_points_equal_mujoco_sites(fig11_subjects):
    # 1000 random states within the limits per subject; the issue asks for agreement to 1e-9 m.
    rng = np.random.default_rng(11)
    for subject in fig11_subjects:
        h = build_humanoid(subject)
        worst = 0.0
        for x in random_states(rng, 1000):
            h.set_state(x)
            worst = max(worst, np.abs(h.site_positions() - K.points(subject.body, x)).max())
        assert worst < 1e-9, (subject.height_m, worst)


def _central_difference(body, x, eps=1e-6):
    J = np.zeros((69, 23))
    for j in range(23):
        d = np.zeros(23)
        d[j] = eps
        J[:, j] = (K.points(body, x + d).ravel() - K.points(body, x - d).ravel()) / (2 * eps)
    return J


def test_jacobian_equals_finite_differences(fig11_subjects):
    rng = np.random.default_rng(12)
    lo, hi = angle_limits()
    xs = list(random_states(rng, 40))
    # near the limits: every angle within 1e-3 rad of its lower or upper limit
    for _ in range(20):
        x = random_states(rng, 1)[0]
        x[ANGLES] = np.where(rng.random(16) < 0.5, lo + 1e-3, hi - 1e-3)
        xs.append(x)
    for subject in fig11_subjects:
        for x in xs:
            J = K.jacobian(subject.body, x)
            Jn = _central_difference(subject.body, x)
            rel = np.linalg.norm(J - Jn) / np.linalg.norm(Jn)
            assert rel < 1e-6, rel


def test_points_and_jacobian_agree_with_separate_calls(fig11_subjects):
    rng = np.random.default_rng(13)
    body = fig11_subjects[0].body
    for x in random_states(rng, 10):
        p, J = K.points_and_jacobian(body, x)
        np.testing.assert_array_equal(p, K.points(body, x))
        np.testing.assert_array_equal(J, K.jacobian(body, x))


def test_quaternion_scale_changes_nothing(fig11_subjects):
    rng = np.random.default_rng(14)
    body = fig11_subjects[1].body
    for x in random_states(rng, 20):
        y = x.copy()
        y[Q] *= rng.uniform(0.1, 10.0)
        np.testing.assert_allclose(K.points(body, y), K.points(body, x), atol=1e-12)


def test_each_axis_transform_is_the_twist_exponential(fig11_subjects):
    # eq. 2-3 against scipy's general matrix exponential of the 4x4 twist
    # [[ω̂, v], [0, 0]] θ with v = -ω × q: with every other angle zero, slot k of
    # joint_transforms is exp(ξ_k θ_k) alone.
    from scipy.linalg import expm
    rng = np.random.default_rng(15)
    body = fig11_subjects[1].body
    joints = body.joints_zero()
    for k, a in enumerate(AXES):
        w = np.array(a.omega, float)
        q = joints[a.joint]
        xi = np.zeros((4, 4))
        xi[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
        xi[:3, 3] = -np.cross(w, q)
        th = np.zeros(16)
        th[k] = rng.uniform(-3, 3)
        R, t = K.joint_transforms(body, th)
        T = expm(xi * th[k])
        np.testing.assert_allclose(R[k], T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(t[k], T[:3, 3], atol=1e-12)


def test_zero_pose_is_t_pose(fig11_subjects):
    body = fig11_subjects[2].body
    p = dict(zip(POINT_NAMES, K.points(body, zero_state())))
    for s, sign in (("l", 1), ("r", -1)):
        # arms straight, horizontal, pointing away from the body
        arm = p[f"{s}_hand"] - p[f"{s}_shoulder"]
        np.testing.assert_allclose(arm / np.linalg.norm(arm), [0, sign, 0], atol=1e-12)
        np.testing.assert_allclose(p[f"{s}_elbow"][2], p[f"{s}_shoulder"][2], atol=1e-12)
        # legs straight down
        leg = p[f"{s}_foot"] - p[f"{s}_hip"]
        np.testing.assert_allclose(leg / np.linalg.norm(leg), [0, 0, -1], atol=1e-12)
    assert p["head_c"][2] > p["neck"][2] > p["l_shoulder"][2] > p["l_hip"][2] > p["l_knee"][2]


def _moved(body, name, deg):
    x = zero_state()
    x[angle_index(name)] = np.radians(deg)
    return dict(zip(POINT_NAMES, K.points(body, x)))


def test_anatomical_signs(fig11_subjects):
    body = fig11_subjects[1].body
    z = dict(zip(POINT_NAMES, K.points(body, zero_state())))
    for s, sign in (("l", 1), ("r", -1)):
        assert _moved(body, f"{s}_hip_flex", 30)[f"{s}_knee"][0] > 0.1        # thigh forward
        assert sign * _moved(body, f"{s}_hip_abd", 30)[f"{s}_knee"][1] > sign * z[f"{s}_knee"][1]
        x = zero_state()
        x[angle_index(f"{s}_knee_flex")] = np.radians(90)
        foot = dict(zip(POINT_NAMES, K.points(body, x)))[f"{s}_foot"]
        assert foot[0] < -0.2                                                    # heel backward
        assert _moved(body, f"{s}_shoulder_abd", 90)[f"{s}_hand"][2] > 0.4      # arm up
        assert _moved(body, f"{s}_shoulder_abd", -90)[f"{s}_hand"][2] < -0.2    # arm down
        assert _moved(body, f"{s}_shoulder_flex", 45)[f"{s}_hand"][0] > 0.2     # arm forward
        assert _moved(body, f"{s}_elbow_flex", 90)[f"{s}_hand"][0] > 0.1        # forearm forward
    assert _moved(body, "neck_flex", 30)["head_c"][0] > 0.02
    assert _moved(body, "neck_lat", 30)["head_c"][1] > 0.02


def test_clamp_state_limits_and_normalises():
    rng = np.random.default_rng(16)
    lo, hi = angle_limits()
    x = random_states(rng, 1)[0]
    x[ANGLES] = rng.uniform(lo - 2, hi + 2)
    y = clamp_state(x)
    assert np.all(y[ANGLES] >= lo) and np.all(y[ANGLES] <= hi)
    inside = (x[ANGLES] >= lo) & (x[ANGLES] <= hi)
    np.testing.assert_array_equal(y[ANGLES][inside], x[ANGLES][inside])
    np.testing.assert_array_equal(y[ANGLES][x[ANGLES] < lo], lo[x[ANGLES] < lo])
    assert abs(np.linalg.norm(y[Q]) - 1) < 1e-12


def test_body_model_round_trips_json(fig11_subjects):
    for s in fig11_subjects:
        d = json.loads(json.dumps(s.body.to_dict()))
        assert BodyModel.from_dict(d) == s.body


@pytest.mark.parametrize("bad", [
    ((0.1, 0.2, 0.05),),                                    # wrong count
])
def test_body_model_rejects_bad_dimensions(bad):
    with pytest.raises(ValueError):
        BodyModel(lam=bad)
    ok = BodyModel(lam=((0.1, 0.15, 0.3),) + ((0.05, 0.05, 0.1),) * 9)
    with pytest.raises(ValueError):
        ok.with_half("l_thigh", (0.05, 0.06, 0.2))          # λ0 != λ1 for a limb
    with pytest.raises(ValueError):
        ok.with_half("torso", (0.2, 0.15, 0.3))             # λ0 > λ1
