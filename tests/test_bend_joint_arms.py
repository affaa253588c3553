"""Upper arms learned once the elbows bend (switch ``bend_joint_arms``, with
``bend_joint_lengths``), on a running subject whose upper arm is 8 % longer and forearm 8 %
shorter than the table's proportions.

A straight arm's voxels give only its total; the acquisition splits it by the table, so the
upper arm starts short and the forearm long. A runner's elbows bend from the acquisition pose's
0° to about 80°, passing 40-60° (``body_measures.ARM_FOLD_DEG``), where the elbow is where the
lines through the middles of upper arm and forearm meet. Checked on the humanoid's exact voxels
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
from tracker.body_measures import ARM_FOLD_DEG, BEND_JOINT_DEG

from conftest import exact_grids, length_errors

VOXEL = 0.025
FRAMES = 60
HEIGHT_MM = 1750.0
UPPER_MM = 1.08 * TABLE["upper_arm_length"] * HEIGHT_MM
LOWER_MM = 0.92 * TABLE["lower_arm_length"] * HEIGHT_MM


@pytest.fixture(scope="module")
def run():
    scen = Scenario(frames=FRAMES, fps=10.0, motion=MotionConfig(kind="run"),
                    subject=SubjectConfig(height_mm=HEIGHT_MM, length_mm={"upper_arm": UPPER_MM, "lower_arm": LOWER_MM}))
    seq = generate_sequence(scen)
    grids = exact_grids(seq, VOXEL)
    elbow = np.degrees(np.abs(seq.states[:, [angle_index("l_elbow_flex"), angle_index("r_elbow_flex")]]))
    return grids, seq.subject.body, elbow


def _errors(grids, body, on: bool) -> np.ndarray:
    """Returns (frames, 2): the upper and lower arm's relative length errors per frame."""
    return length_errors(grids, body, TrackerConfig(bend_joint_arms=on), ("l_upper_arm", "l_lower_arm"))


def test_the_upper_arm_is_learned_when_the_elbows_bend(run):
    grids, body, elbow = run
    (on, on_low), (off, off_low) = _errors(grids, body, True).T, _errors(grids, body, False).T
    in_range = (elbow >= BEND_JOINT_DEG) & (elbow <= ARM_FOLD_DEG)
    assert in_range.any(), "the run's elbows never pass the measured range"
    first = int(np.argmax(in_range.any(axis=1)))
    # before the elbows bend both are the table's split: the upper arm short (measured -11.9 %,
    # the forearm +2.5 %), and the same with and without the switch
    assert off[first - 1] < -0.03 and abs(on[first - 1] - off[first - 1]) < 0.005
    # after (three frames at 40-60°, 23-25): the switch's upper arm is nearer the truth (measured
    # -6.8 %) and so is the forearm (+0.9 %: the arm's total is shared anew); without it
    # nothing moves
    assert abs(on[-1]) < abs(off[-1]) - 0.02
    assert abs(on_low[-1]) <= abs(off_low[-1])
    assert abs(off[-1] - off[first - 1]) < 0.005
