"""Hard postures (issue 14 item 1): each posture scenario under scenarios/postures/ run end to
end (render, carve, track, score). The targets are the issue's: MPJPE <= 30 mm and no lost
frame; the joint the posture bends is scored over the frames the subject holds the posture
(its true angle within 5 deg of the posture's), where the issue asks <= 10 deg of the folded
elbow and this test asks the same of every posture's joint.

Measured when written (one run each, 80 frames, 25 mm voxels; the joint's error while held):
head_bow 30.6 mm, neck flexion estimated 30-35 deg against 70 (35 deg off) with the neck the
mean of the head's whole border: not met by the shipped tracker (xfail, strict). With the neck as
the top of that border below the head's centre (tracker.neck_border_top, off by default: it
costs held-out dance and jump captures 3-9 mm): 25.3 mm, 3.2 deg (a held-out head_bow, seed 77,
1700 mm: 43.4 -> 7.7 deg, MPJPE 40.0 -> 36.8, its arms 50-110 mm off either way), tested too.
elbow_fold 18.6 mm, elbow flexion 6.4 (left) and 10.4 deg (right): not met then; since the
limb-template restart margin (``labeling._fit_part``) 19.9 mm, 6.5 and 9.9 deg, and with the
acquired torso width no longer following the average torso's (``torso_width_fine``) too, 14.9
mm, every held elbow within 10 deg (each change alone measured by its helper);
arm_at_side 25.4 mm, shoulder abduction ~6 deg (the estimate near its -100 deg limit, the arm
pushed into the body); session 7, with the converged EKF: 26.2 mm, left abduction 10.2 deg, just
over (``JOINT_NOT_MET``); session 8, with ``torso_length_floor``: abduction 6.7 deg (met);
feet_together 23.8 mm, hip abduction 1.2 deg.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from bench.cli import main
from bench.world.motions.posture import POSTURES_DEG, STANDING_DEG
from tracker.grid import VoxelGrid
from tracker.head import find_head
from tracker.voxels import VoxelSet

#: posture -> the angles it bends (the ones that change from the standing pose most)
JOINTS = {"head_bow": ("neck_flex",), "elbow_fold": ("l_elbow_flex", "r_elbow_flex"),
          "arm_at_side": ("l_shoulder_abd", "r_shoulder_abd"), "feet_together": ("l_hip_abd", "r_hip_abd")}
HELD_TOL_DEG = 5.0
TARGET_MPJPE_MM = 30.0
TARGET_JOINT_DEG = 10.0
#: postures whose joint misses TARGET_JOINT_DEG while MPJPE and lost frames meet theirs (the issue
#: asks the joint of the folded elbow only; this test asks it of every posture)
#: (empty since session 8: arm_at_side's left shoulder abduction was 10.2 deg until the acquisition's
#: torso grew to its length, torso_length_floor: 6.7 deg)
JOINT_NOT_MET: dict[str, str] = {}


@pytest.mark.slow
@pytest.mark.parametrize("posture, sets", [
    pytest.param("head_bow", [], marks=pytest.mark.xfail(strict=True, reason="issue 14: the shipped tracker follows the "
                                                         "bowed head to 30-35 deg of its 70 deg neck flexion"),
                 id="head_bow"),
    pytest.param("head_bow", ["tracker.neck_border_top=true"], id="head_bow-neck_border_top"),
    pytest.param("elbow_fold", [], id="elbow_fold"),
    pytest.param("arm_at_side", [], id="arm_at_side"), pytest.param("feet_together", [], id="feet_together")])
def test_a_hard_posture_is_tracked(tmp_path, posture, sets):
    out = tmp_path / posture
    args = ["run", f"scenarios/postures/{posture}.toml", "--out", str(out), "--figures", "none"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    m = json.loads((out / "metrics.json").read_text())
    truth = pd.read_parquet(out / "truth.parquet")
    est = pd.read_parquet(out / "estimates.parquet")
    errors = {}
    for joint in JOINTS[posture]:
        target = POSTURES_DEG[posture][joint]
        assert abs(target - STANDING_DEG.get(joint, 0.0)) > 5.0        # the posture does bend it
        t = np.degrees(truth[joint].to_numpy(float))
        held = np.abs(t - target) < HELD_TOL_DEG
        assert held.sum() >= 10, (joint, held.sum())                # the scenario holds the posture
        errors[joint] = float(np.mean(np.abs(np.degrees(est[joint].to_numpy(float))[held] - t[held])))
    assert m["lost_frames"] == 0
    assert m["mpjpe_mm"] <= TARGET_MPJPE_MM, m["mpjpe_mm"]
    if posture in JOINT_NOT_MET:         # a strict xfail of the joint criterion alone
        if max(errors.values()) > TARGET_JOINT_DEG:
            pytest.xfail(f"{JOINT_NOT_MET[posture]} (now {errors})")
        pytest.fail(f"{posture}: its joint is within {TARGET_JOINT_DEG} deg now ({errors}): take it out of JOINT_NOT_MET")
    assert max(errors.values()) <= TARGET_JOINT_DEG, errors


def _bowed_body(flexion_deg: float, s: float = 0.025):
    """Returns (VoxelSet, neck (3,), head centre (3,)) of a voxelised trunk (a box 0.36 x 0.24 x
    0.6 m), a neck (a cylinder of radius 0.055 m, 0.06 m long) on it and a head (a ball of radius
    0.1 m) at 0.11 m from the neck's top, flexed forward (+x) by flexion_deg."""
    g = VoxelGrid.empty_like((-0.6, -0.6, 0.4), (0.6, 0.6, 1.9), s)
    X = g.centers(np.argwhere(np.ones(g.shape, bool)))
    top = np.array([0.0, 0.0, 1.3])                               # the trunk's top
    neck = top + [0.0, 0.0, 0.06]
    a = np.radians(flexion_deg)
    head = neck + 0.11 * np.array([np.sin(a), 0.0, np.cos(a)])
    trunk = (np.abs(X[:, 0]) <= 0.12) & (np.abs(X[:, 1]) <= 0.18) & (X[:, 2] >= 0.7) & (X[:, 2] <= top[2])
    cyl = (np.hypot(X[:, 0], X[:, 1]) <= 0.055) & (X[:, 2] >= top[2]) & (X[:, 2] <= neck[2])
    ball = np.linalg.norm(X - head, axis=1) <= 0.1
    occ = (trunk | cyl | ball).reshape(g.shape)
    return VoxelSet(VoxelGrid(occ, g.origin, s)), neck, head


@pytest.mark.parametrize("flexion_deg", [0.0, 70.0])
def test_the_neck_is_the_top_of_the_heads_border(flexion_deg):
    # a chin on the chest (flexion 70) drags the whole border's mean toward it; the border's
    # top along the trunk's axis stays at the neck (tracker.head, switch neck_border_top)
    vs, neck, head = _bowed_body(flexion_deg)
    up = np.array([0.0, 0.0, 1.0])
    found = {k: find_head(vs, 0.08, 0.11, near=head, search_radius=0.15, label_radius=0.135, neck_up=v)
             for k, v in (("mean", None), ("top", up))}
    err = {k: float(np.linalg.norm(h.neck - neck)) for k, h in found.items()}
    assert np.linalg.norm(found["top"].centre - head) <= 0.03
    assert err["top"] <= 0.03, err
    if flexion_deg:
        assert err["mean"] >= 0.045, err                         # what the paper's neck does
