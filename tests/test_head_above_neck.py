"""No head below the neck's plane (switch ``head_above_neck``, ``labeling`` step 1).

A held-out noisy dance (1540 mm, seed 101, 2 px boundary noise): at frame 25 the arms are raised
to 80°, the head search near the prediction finds a shoulder under a raised arm scoring 17 open
bins, 200 mm from the head, which the arms and their ghost volume enclose (under 15), and the
torso hung from it tilted 46°; re-tracked, the whole run turned round (44.9 -> 321 mm). A head
centre lies above the plane through the neck across the torso's axis (the neck bends at most 70°
forward), a shoulder below it; with the switch the search near the prediction takes no
candidate below the predicted neck's plane. Whether something near the prediction looked
head-like (the hold and the whole-volume fallback) is still judged from the first search.
Cross-checked against the humanoid's own head (MuJoCo) on that dance, rendered. The switch does
not reach every such frame: with 40 frames instead of 100 the same dance's noise falls
otherwise, the head is held at frame 25 and the whole-volume fallback takes a place 193 mm off
at frame 26, above the plane, with or without it.
"""

from __future__ import annotations

from itertools import islice

import numpy as np
import pytest

from bench.scenario import load_scenario
from bench.sensing.capture import Capture
from bench.world.sequence import generate_sequence
from tracker import Tracker, TrackerConfig
from tracker.body import POINT_INDEX

RAISED = range(25, 36)             # the arms raised to 80-100°


@pytest.mark.slow
def test_a_shoulder_under_a_raised_arm_is_not_taken_for_the_head():
    s = load_scenario("scenarios/dancing.toml", ["frames=100", "subject.height_mm=1540", "subject.variation=0.05",
                                                 "seed=101", "silhouettes.mode=noisy", "silhouettes.boundary_px=2",
                                                 "voxels.boundary_offset_px=2"])
    seq = generate_sequence(s)
    grids = [fr.hull.grid for fr in islice(Capture(s, seq).frames(), RAISED.stop)]     # rendered up to RAISED only
    err = {}
    for on in (False, True):
        tr = Tracker(TrackerConfig(head_above_neck=on))
        e = [np.linalg.norm(tr.step(g).points[POINT_INDEX["head_c"]] - seq.points[f][POINT_INDEX["head_c"]])
             for f, g in enumerate(grids)]
        err[on] = np.array(e)[RAISED.start:]
    assert (err[False] > 0.1).sum() >= 5, "the premise: without the switch the head is taken 200 mm off"
    assert err[True].max() < 0.1
    assert err[True].mean() < 0.5 * err[False].mean()
