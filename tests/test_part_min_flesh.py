"""A limb part carved down to a few voxels is not measured (``labeling``, step 6, switch
``part_min_flesh``).

A silhouette eroded by a few pixels loses a forearm in that view, and the visual hull keeps a
handful of its voxels. The template fitted to them puts the hand anywhere; measured, it pulls
the filter after it. With ``part_min_flesh`` a part whose template holds fewer than
``MIN_FLESH_FRACTION`` of the part's own flesh is not measured, nor are the points after it.

Cross-check: the points the switch leaves unmeasured, measured without it, against the MuJoCo
truth, and the limb points both measure (the prediction here is good, so many a fit from a few
voxels still lands near it; what the rule removes is the wild one). Hulls rendered and carved as a run does (Mitsuba, six
cameras, each silhouette eroded or dilated by up to 4 px, offsets undone within 2 px as
noise.toml carves; a subject and seed no shipped scenario uses), labeled from the previous
frame's true pose (a 10 fps prediction that does not move).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import load_scenario
from bench.sensing.capture import Capture
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker.body import POINT_NAMES
from tracker.labeling import label_paper
from tracker.voxels import VoxelSet

FRAMES = 40
FIRST = 12                     # the acquisition pose is held until about frame 10


@pytest.fixture(scope="module")
def eroded_walk():
    """(sequence, [VoxelSet of each rendered hull]) of a 1.68 m walker with 4 px boundary noise."""
    s = load_scenario("scenarios/walking.toml", [f"frames={FRAMES}", "subject.height_mm=1680", "subject.variation=0.05",
                                                 "seed=43", "motion.radius_m=0.75", "silhouettes.mode=noisy",
                                                 "silhouettes.boundary_px=4", "voxels.boundary_offset_px=2.0"])
    seq = generate_sequence(s)
    return seq, [VoxelSet(fr.hull.grid) for fr in Capture(s, seq).frames()]


def _measure(seq, grids, on: bool):
    """Returns (points (F, 23, 3), measured (F, 23) bool) of each frame from FIRST."""
    cfg = TrackerConfig(part_min_flesh=on).resolved()
    z, m = [], []
    for f in range(FIRST, len(grids)):
        fl = label_paper(grids[f], seq.subject.body, seq.states[f - 1], head_search_radius=cfg.head_search_radius_m,
                         limb_gate=cfg.limb_gate, switches=cfg)
        z.append(fl.points.copy())
        m.append(fl.measured.copy())
    return np.array(z), np.array(m)


@pytest.mark.slow
def test_a_part_carved_to_a_few_voxels_is_left_unmeasured(eroded_walk):
    seq, grids = eroded_walk
    z_off, m_off = _measure(seq, grids, on=False)
    z_on, m_on = _measure(seq, grids, on=True)
    truth = seq.points[FIRST:]
    # the switch only takes measurements away, and leaves the others as they were
    assert not (m_on & ~m_off).any()
    both = m_on & m_off
    assert np.array_equal(z_on[both], z_off[both])
    refused = m_off & ~m_on
    assert refused.sum() >= 10, "the premise: the eroded views carve some parts down to a few voxels"
    limb_points = np.array([not n.startswith(("torso", "head", "neck")) and "shoulder" not in n and "hip" not in n
                            for n in POINT_NAMES])
    err = 1000 * np.linalg.norm(z_off - truth, axis=2)                  # mm
    kept = both & limb_points[None, :]
    assert not refused[:, ~limb_points].any()
    # what is refused is far more often wild than what is kept (measured when written: 12 of
    # 36 refused points more than 100 mm off against 7 % of the 382 kept, medians 33 / 15 mm)
    wild_refused, wild_kept = (err[refused] > 100.0).mean(), (err[kept] > 100.0).mean()
    assert wild_refused > 3 * wild_kept
    assert np.median(err[refused]) > 2 * np.median(err[kept])
