"""The predicted limbs keep their world directions when the torso measurement turns the torso
(``labeling``, step 3, switch ``limbs_keep_direction``; ``labeling.limbs_kept_in_world``).

The paper moves the predicted limbs with the measured torso: their angles are kept, so a twist
the torso measurement corrects swings every limb with it. Where the prediction had the limbs
right and only the torso wrong (an acquisition whose torso twist was 26° off), the limbs are then
looked for 20-30 cm from where they are.

Cross-checks: (1) the re-posed limbs' directions against the target's, computed from the
model's points, not from the solver's residual; (2) on hulls rendered and carved as a run does
(Mitsuba, six cameras, a subject and seed no shipped scenario uses), the measured limb points
against the MuJoCo truth from predictions whose torso is turned by 25° about the vertical: with
the limbs where the truth has them (re-posed by scipy's least squares, an independent solver)
and with the limbs swung with the torso (the whole body turned, a lagging turn).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from bench.scenario import load_scenario
from bench.sensing.capture import Capture
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker.anthropometry import average_body
from tracker.body import ANGLE_NAMES, POINT_INDEX, angle_index, angle_limits, zero_state
from tracker.kinematics import points as model_points
from tracker.labeling import LIMBS, label_paper, limbs_kept_in_world
from tracker.voxels import VoxelSet

from test_twist_from_shoulders import _turned          # the torso turned about the vertical, angles kept

FRAMES = 30
FIRST = 12                     # the acquisition pose is held until about frame 10
TURN_DEG = 25.0
LIMB_ANGLES = [angle_index(n) for n in ANGLE_NAMES if n.split("_")[1] in ("shoulder", "elbow", "hip", "knee")]
LIMB_POINTS = [n for up, low, _j0, j1, j2 in LIMBS.values() for n in (j1, j2)]


def _directions(p: np.ndarray) -> np.ndarray:
    """Returns the unit directions (8, 3) of the limbs' two segments in points p (23, 3)."""
    out = []
    for _up, _low, j0, j1, j2 in LIMBS.values():
        for a, b in ((j0, j1), (j1, j2)):
            d = p[POINT_INDEX[b]] - p[POINT_INDEX[a]]
            out.append(d / np.linalg.norm(d))
    return np.array(out)


def _leg_rms(p: np.ndarray, p_swung: np.ndarray, p_true: np.ndarray) -> float:
    """Returns the rms distance (m) of the legs' points in p from p_true's moved with each hip
    to where p_swung has it (the legs' directions kept)."""
    d = []
    for limb in ("l_leg", "r_leg"):
        up, low, j0, j1, j2 = LIMBS[limb]
        moved = p_swung[POINT_INDEX[j0]] - p_true[POINT_INDEX[j0]]
        for n in (f"{up}_c", j1, f"{low}_c", j2):
            d.append(np.linalg.norm(p[POINT_INDEX[n]] - p_true[POINT_INDEX[n]] - moved))
    return float(np.sqrt(np.mean(np.square(d))))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def test_the_limbs_keep_their_directions_and_follow_the_torso_position():
    body = average_body(1.75)
    x = zero_state((0.2, -0.1, 1.0))
    lo, hi = angle_limits()
    rng = np.random.default_rng(7)
    for i in LIMB_ANGLES:                         # a pose well inside the limits
        x[i] = rng.uniform(lo[i - 7] + 0.3 * (hi[i - 7] - lo[i - 7]), hi[i - 7] - 0.3 * (hi[i - 7] - lo[i - 7]))
    p_true = model_points(body, x)
    for deg in (-30.0, 15.0, 30.0):
        x_turned = _turned(x, deg)
        p_swung = model_points(body, x_turned)
        kept = model_points(body, limbs_kept_in_world(body, x_turned, p_true))
        swung_err = _angle_deg(_directions(p_swung), _directions(p_true))
        kept_err = _angle_deg(_directions(kept), _directions(p_true))
        # the premise: turned with the torso, the limbs' directions turn by up to deg
        assert swung_err.max() > 0.5 * abs(deg)
        # an arm (three angles at the shoulder, one at the elbow) keeps its directions; a leg has
        # no rotation at the hip, so its points come only as close to the directions kept as
        # flexion and abduction allow (least squares; measured when written: 157 -> 45 mm rms at
        # 30°, the calves' directions no closer)
        assert kept_err[:4].max() < 1.0
        assert _leg_rms(kept, p_swung, p_true) < 0.5 * _leg_rms(p_swung, p_swung, p_true)
        for _up, _low, j0, _j1, _j2 in LIMBS.values():       # the joints stay where the torso puts them
            assert np.linalg.norm(kept[POINT_INDEX[j0]] - p_swung[POINT_INDEX[j0]]) < 1e-9


@pytest.fixture(scope="module")
def walk():
    """(sequence, [VoxelSet of each rendered hull]) of a 1.62 m walker seen by six cameras."""
    s = load_scenario("scenarios/walking.toml", [f"frames={FRAMES}", "subject.height_mm=1620", "subject.variation=0.05",
                                                 "seed=44"])
    seq = generate_sequence(s)
    return seq, [VoxelSet(fr.hull.grid) for fr in Capture(s, seq).frames()]


def _limbs_placed(body, x_turned: np.ndarray, p_true: np.ndarray) -> np.ndarray:
    """Returns x_turned with its limb angles fitted (scipy least squares, within the limits) so
    that the elbows, hands, knees and feet lie where p_true has them."""
    lo, hi = angle_limits()
    rows = [POINT_INDEX[n] for n in LIMB_POINTS]

    def residual(theta):
        x = np.array(x_turned, float)
        x[LIMB_ANGLES] = theta
        return (model_points(body, x)[rows] - p_true[rows]).ravel()

    idx = np.array(LIMB_ANGLES) - 7
    theta0 = np.clip(x_turned[LIMB_ANGLES], lo[idx] + 1e-6, hi[idx] - 1e-6)
    sol = least_squares(residual, theta0, bounds=(lo[idx], hi[idx]))
    out = np.array(x_turned, float)
    out[LIMB_ANGLES] = sol.x
    return out


def _limb_errors(seq, grids, on: bool, limbs_right: bool) -> np.ndarray:
    """Returns the measured elbows', hands', knees' and feet's errors (mm) against the truth, per
    frame from FIRST and per sign of the turn (nan where unmeasured)."""
    cfg = TrackerConfig(limbs_keep_direction=on).resolved()
    body = seq.subject.body
    rows = [POINT_INDEX[n] for n in LIMB_POINTS]
    out = []
    for f in range(FIRST, len(grids)):
        x = seq.states[f]
        for sign in (-1.0, 1.0):
            x_pred = _turned(x, sign * TURN_DEG)
            if limbs_right:
                x_pred = _limbs_placed(body, x_pred, model_points(body, x))
            fl = label_paper(grids[f], body, x_pred, head_search_radius=cfg.head_search_radius_m,
                             limb_gate=cfg.limb_gate, switches=cfg)
            err = 1000 * np.linalg.norm(fl.points[rows] - seq.points[f][rows], axis=1)
            out.append(np.where(fl.measured[rows], err, np.nan))
    return np.array(out)


@pytest.mark.slow
def test_limbs_predicted_right_are_measured_where_they_are(walk):
    seq, grids = walk
    off = _limb_errors(seq, grids, on=False, limbs_right=True)
    on = _limb_errors(seq, grids, on=True, limbs_right=True)
    # measured when written (288 points each): swung with the torso, 5 points more than 100 mm
    # off (up to 445 mm: a limb fitted beside itself), mean 22.2 mm; kept, none, mean 15.5 mm.
    # With session 15's thinner girdle band (another torso twist measured in these frames): swung,
    # 2 points over 100 mm (up to 448), mean 18.2 mm; kept, none (at most 28), mean 14.2 mm
    wild_off, wild_on = np.sum(off > 100.0), np.sum(on > 100.0)
    assert wild_off >= 1, "the premise: limbs swung by the torso's correction are sometimes lost"
    assert wild_on <= wild_off // 3
    assert np.nanmean(on) < np.nanmean(off)


@pytest.mark.slow
def test_limbs_that_turned_with_the_torso_are_still_found(walk):
    seq, grids = walk
    off = _limb_errors(seq, grids, on=False, limbs_right=False)
    on = _limb_errors(seq, grids, on=True, limbs_right=False)
    # a lagging turn: the limbs kept where the prediction had them are off by the turn, and the
    # limb fits (their restart from the limb's own voxels) find them all the same (measured when
    # written: 90th percentile 21.2 mm either way, none more than 100 mm off)
    assert np.nanpercentile(on, 90) <= np.nanpercentile(off, 90) + 2.0
    assert np.sum(on > 100.0) <= np.sum(off > 100.0)
    assert np.isnan(on).sum() <= np.isnan(off).sum()
