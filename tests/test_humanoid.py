"""The MuJoCo humanoid agrees with the tracker's table, and subjects are what was asked."""

from __future__ import annotations

import mujoco
import numpy as np

from bench.world.humanoid import build_humanoid
from bench.scenario import SubjectConfig
from bench.world.subject import FIG11_STATURES_MM, TABLE, make_subject
from tracker.body import ANGLE_NAMES, AXES, POINT_NAMES, zero_state


def test_joint_names_axes_ranges_order_equal_table(fig11_subjects, tmp_path):
    h = build_humanoid(fig11_subjects[0])
    # through MJCF text, as a user would load it
    path = tmp_path / "humanoid.xml"
    path.write_text(h.to_xml())
    m = mujoco.MjModel.from_xml_path(str(path))
    hinges = [m.joint(i) for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(j.name for j in hinges) == sorted(ANGLE_NAMES)
    for model, tol in ((h.model, 1e-12), (m, 1e-5)):   # MJCF text keeps 6 significant digits
        for a in AXES:
            j = model.joint(a.name)
            np.testing.assert_allclose(model.jnt_axis[j.id], a.omega, atol=tol)
            np.testing.assert_allclose(model.jnt_range[j.id], np.radians(a.range_deg), atol=tol)
            assert model.jnt_limited[j.id]
    # composition order: within a body hinges are listed proximal first; across bodies the
    # parent body's hinges are proximal. The table's parent must be the previous hinge.
    for a in AXES:
        j = m.joint(a.name)
        body = m.jnt_bodyid[j.id]
        first = m.body_jntadr[body]
        if j.id > first:
            assert m.joint(j.id - 1).name == a.parent
        else:
            parent_body = m.body_parentid[body]
            n = m.body_jntnum[parent_body]
            prev = m.joint(m.body_jntadr[parent_body] + n - 1).name if n else None
            assert (prev if prev != "root" else None) == a.parent
    assert sorted(m.site(i).name for i in range(m.nsite)) == sorted(POINT_NAMES)


def test_zero_pose_stands_on_floor_in_t_pose(fig11_subjects):
    for s in fig11_subjects:
        h = build_humanoid(s)
        h.set_state(zero_state((0, 0, s.standing_tz())))
        p = dict(zip(POINT_NAMES, h.site_positions()))
        np.testing.assert_allclose(p["l_foot"][2], s.ankle_height_m, atol=1e-12)
        np.testing.assert_allclose(p["l_hand"][2], p["l_shoulder"][2], atol=1e-12)
        xpos, xmat = h.geom_poses()
        # lowest point of the foot boxes is the floor
        lows = [xpos[i][2] - np.abs(xmat[i][2]) @ np.asarray(g.size) for i, g in enumerate(h.geoms) if g.type == "box"]
        np.testing.assert_allclose(min(lows), 0.0, atol=1e-9)


def test_subjects_have_the_stature_asked_and_varied_proportions():
    for i, H in enumerate(FIG11_STATURES_MM):
        s = make_subject(SubjectConfig(height_mm=H, variation=0.05), seed=i)
        np.testing.assert_allclose(s.stature_m, H / 1000, rtol=1e-12)
        thigh = s.body.length("l_thigh") / s.stature_m
        assert thigh != TABLE["thigh_length"]        # not the table's exact proportions
        assert abs(thigh / TABLE["thigh_length"] - 1) < 0.3
    a = make_subject(SubjectConfig(height_mm=1700), seed=3)
    b = make_subject(SubjectConfig(height_mm=1700), seed=3)
    assert a == b


def test_length_override_is_kept():
    s = make_subject(SubjectConfig(height_mm=1700, length_mm={"thigh": 450.0}), seed=0)
    np.testing.assert_allclose(s.body.length("l_thigh"), 0.45, rtol=1e-12)
    np.testing.assert_allclose(s.stature_m, 1.7, rtol=1e-12)
