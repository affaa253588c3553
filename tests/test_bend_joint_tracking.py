"""Lengths learned once the limbs bend (switch ``bend_joint_lengths``), on a walking subject
whose thigh is 8 % longer and calf 8 % shorter than the table's proportions.

A straight leg's voxels give only its total (thigh + calf + ankle); the acquisition splits it by
the table, so the thigh starts ~8 % short and the calf long, whatever the switch. Once the knees
bend (a walk's swing, from frame ~25) the knee is where the lines through the thigh's and the
calf's middles meet, and the thigh's length is measured. Checked on the humanoid's exact voxels
(``voxelize_geoms``, no visual hull), against the subject's true lengths and the switch off.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import MotionConfig, Scenario, SubjectConfig
from bench.world.sequence import generate_sequence
from bench.world.subject import TABLE
from tracker import TrackerConfig
from tracker.body import angle_index

from conftest import exact_grids, length_errors

VOXEL = 0.025
FRAMES = 60
HEIGHT_MM = 1700.0
THIGH_MM = 1.08 * TABLE["thigh_length"] * HEIGHT_MM
CALF_MM = 0.92 * TABLE["calf_length"] * HEIGHT_MM


@pytest.fixture(scope="module")
def walk():
    scen = Scenario(frames=FRAMES, fps=10.0, motion=MotionConfig(kind="walk"),
                    subject=SubjectConfig(height_mm=HEIGHT_MM, length_mm={"thigh": THIGH_MM, "calf": CALF_MM}))
    seq = generate_sequence(scen)
    grids = exact_grids(seq, VOXEL)
    knee = np.degrees(np.maximum(np.abs(seq.states[:, angle_index("l_knee_flex")]),
                                 np.abs(seq.states[:, angle_index("r_knee_flex")])))
    return grids, seq.subject.body, knee


def _errors(grids, body, on: bool) -> np.ndarray:
    """Returns (frames, 2): the thigh's and the calf's relative length errors per frame."""
    return length_errors(grids, body, TrackerConfig(bend_joint_lengths=on), ("l_thigh", "l_calf"))


def test_the_thigh_is_learned_once_the_knees_bend(walk):
    grids, body, knee = walk
    (on, on_calf), (off, off_calf) = _errors(grids, body, True).T, _errors(grids, body, False).T
    first_bend = int(np.argmax(knee > 40.0))
    assert 15 <= first_bend < FRAMES - 10
    # before any bend both are the table's split: the thigh several percent short (measured
    # -6.9 %), the calf long
    assert off[first_bend - 1] < -0.04 and on[first_bend - 1] < -0.04
    assert abs(on[first_bend - 1] - off[first_bend - 1]) < 0.01
    assert off_calf[first_bend - 1] > 0.03
    # after the bends the switch's thigh is within 3 % of the truth (measured: -4.4 % at the
    # first bend, -1.0 % ten frames on, +0.4 % at frame 59) and the calf nearer it than the
    # table's split; without the switch nothing moves
    assert abs(on[-1]) < 0.03
    assert abs(on_calf[-1]) < abs(off_calf[-1])
    assert abs(off[-1] - off[first_bend - 1]) < 0.005
