"""The torso's twist measured from the shoulder girdle (``labeling``, step 2, switch
``twist_from_shoulders``) against the truth, from a prediction that lags the turn.

A walker on a circle turns by several degrees a frame, and the filter's prediction lags the turn
(10-20° on a ring of four cameras). The twist measured from the whole torso inside the elliptic
template oriented at the prediction stays near the prediction: the template crops the
cross-section to its own orientation, and the arms beside the chest are in it. The shoulder
girdle (from the neck down to the shoulder joints' level, as wide as them) is the most elongated
section of the torso and has no arm beside it; its principal axes are measured again in a crop
turned to them until they settle, so the measurement follows the voxels, not the prediction.

Cross-check: the measured torso frame's yaw against the MuJoCo sequence's, on hulls rendered and
carved as a run does (Mitsuba, four and six cameras, a subject and seed no shipped scenario uses),
every frame of the walk after the acquisition pose, from predictions that are the true state with
the torso turned by +-15° about the vertical. Measured when written: the shoulder girdle leaves
a median 9 % of the lag on the ring of four and 19 % on six cameras (90th percentile 54 / 46 %);
the whole torso 46 / 59 % (86 / 98 %); with session 15's band (down to the joints' level, half as
deep) 9 / 8 % (43 / 28 %). And on synthetic lattice torsos: a girdle turned from the
prediction is found within 3°, and a band that is no girdle (round: a neck, where a misplaced
neck puts the band) or a girdle turned more than GIRDLE_MAX_TURN_DEG from the prediction gives
way to the whole torso's twist.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import load_scenario
from bench.sensing.capture import Capture
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker import anthropometry as anth
from tracker import templates as tp
from tracker.body import PART_INDEX, Q
from tracker import labeling
from tracker.labeling import GIRDLE_MAX_TURN_DEG, GIRDLE_MIN_ELONGATION, label_paper, torso_twist
from tracker.rotations import matrix_to_quat, quat_to_matrix, yaw_pitch_roll_matrix
from tracker.voxels import VoxelSet

FRAMES = 36
FIRST = 12                     # the acquisition pose is held until about frame 10
LAG_DEG = 15.0
S = 0.025                      # voxel (m), the synthetic torsos'


def _yaw(R: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))


def _turned(x: np.ndarray, deg: float) -> np.ndarray:
    """Returns the state x with its torso turned by deg about the world vertical."""
    out = np.array(x, float)
    out[Q] = matrix_to_quat(yaw_pitch_roll_matrix(np.radians(deg), 0.0, 0.0) @ quat_to_matrix(x[Q]))
    return out


@pytest.fixture(scope="module", params=[4, 6], ids=lambda n: f"{n}cams")
def walk(request):
    """(sequence, [VoxelSet of each rendered hull]) of a 1.75 m walker seen by n cameras."""
    s = load_scenario("scenarios/walking.toml", [f"frames={FRAMES}", f"cameras.count={request.param}",
                                                 "subject.height_mm=1750", "subject.variation=0.05", "seed=42"])
    seq = generate_sequence(s)
    return seq, [VoxelSet(fr.hull.grid) for fr in Capture(s, seq).frames()]


def _lag_left(seq, grids, on: bool, lag_deg: float) -> np.ndarray:
    """Returns the measured twist's error against the truth as a fraction of the prediction's lag,
    per frame from FIRST and per sign of the lag."""
    cfg = TrackerConfig(twist_from_shoulders=on).resolved()
    out = []
    for f in range(FIRST, len(grids)):
        x = seq.states[f]
        for sign in (-1.0, 1.0):
            fl = label_paper(grids[f], seq.subject.body, _turned(x, sign * lag_deg),
                             head_search_radius=cfg.head_search_radius_m, limb_gate=cfg.limb_gate, switches=cfg)
            err = (_yaw(fl.torso_R) - _yaw(quat_to_matrix(x[Q])) + 180.0) % 360.0 - 180.0
            out.append(err / (sign * lag_deg))
    return np.abs(np.array(out))


@pytest.mark.slow
def test_the_shoulder_girdle_twist_follows_the_voxels_not_the_prediction(walk):
    seq, grids = walk
    shoulders = _lag_left(seq, grids, True, LAG_DEG)
    whole = _lag_left(seq, grids, False, LAG_DEG)
    # the premise: the whole torso's twist keeps half the prediction's lag or more
    assert np.median(whole) > 0.4, np.median(whole)
    assert np.median(shoulders) < 0.25, np.median(shoulders)
    assert np.percentile(shoulders, 90) < 0.6, np.percentile(shoulders, 90)
    assert np.median(shoulders) < 0.5 * np.median(whole)


def _torso_points(u_true: np.ndarray, girdle_round: bool) -> tuple[np.ndarray, object]:
    """Returns (lattice points of an upright torso, its body): an elliptic cylinder (λT1 along
    u_true, λT0 across) hanging 2 λT2 from a neck at the origin, its top down to the shoulder
    joints' level as wide as the joints (a girdle), or round and narrow (a neck) when
    girdle_round."""
    body = anth.average_body(1.75)
    T0, T1, T2 = body.lam_array[PART_INDEX["torso"]]
    g = np.arange(-0.4, 0.4, S)
    P = np.stack(np.meshgrid(g, g, np.arange(-2 * T2, 0.0, S) + S / 2, indexing="ij"), -1).reshape(-1, 3)
    v_true = np.cross([0.0, 0.0, 1.0], u_true)
    a, b = P @ u_true, P @ v_true
    band = P[:, 2] > -(1 - body.h_shoulder) * T2
    ru = np.where(band, body.d_shoulder * T1, T1)
    keep = np.where(band & girdle_round, a ** 2 + b ** 2 <= T0 ** 2, (a / ru) ** 2 + (b / T0) ** 2 <= 1.0)
    return P[keep], body


def _crop(pts: np.ndarray, body, u_pred: np.ndarray):
    T0, T1, T2 = body.lam_array[PART_INDEX["torso"]]
    t = tp.Template(np.zeros(3), np.array([0.0, 0.0, -1.0]), u_pred, 2 * T2, T1 + 0.5 * S, T0 + 0.5 * S)
    return t, tp.inside(pts, t)


def _deg(u: np.ndarray, w: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(u @ w)))))


@pytest.mark.parametrize("turn_deg", [20.0, 30.0, 40.0])
def test_the_girdle_finds_a_twist_the_prediction_lags(turn_deg):
    u_pred = np.array([0.0, 1.0, 0.0])
    a = np.radians(turn_deg)
    u_true = np.array([-np.sin(a), np.cos(a), 0.0])
    pts, body = _torso_points(u_true, girdle_round=False)
    t, inside = _crop(pts, body, u_pred)
    u_g, el_g = torso_twist(pts, t, inside, body, S, girdle=True)
    u_w, _ = torso_twist(pts, t, inside, body, S, girdle=False)
    assert el_g >= GIRDLE_MIN_ELONGATION
    # the girdle within 3° of the truth (the lattice); the whole torso cropped at the prediction
    # is held toward it, 4° farther or more (measured when written: girdle 1.7 / 0.2 / 1.5°,
    # whole 7.6 / 10.3 / 7.7°)
    assert _deg(u_g, u_true) < 3.0, (_deg(u_g, u_true), _deg(u_w, u_true))
    assert _deg(u_w, u_true) > _deg(u_g, u_true) + 4.0, (_deg(u_g, u_true), _deg(u_w, u_true))


def test_a_band_that_is_no_girdle_gives_way_to_the_whole_torso():
    # the band round and narrow (a neck where a misplaced neck puts it): its elongation is under
    # GIRDLE_MIN_ELONGATION and the twist is the whole torso's, bit for bit
    a = np.radians(20.0)
    u_true = np.array([-np.sin(a), np.cos(a), 0.0])
    pts, body = _torso_points(u_true, girdle_round=True)
    t, inside = _crop(pts, body, np.array([0.0, 1.0, 0.0]))
    u_g, el_g = torso_twist(pts, t, inside, body, S, girdle=True)
    u_w, el_w = torso_twist(pts, t, inside, body, S, girdle=False)
    np.testing.assert_array_equal(u_g, u_w)
    assert el_g == el_w


def test_a_girdle_turned_past_the_bound_gives_way_to_the_whole_torso(monkeypatch):
    # a girdle turned 65° from the prediction: its width direction lies nearer the predicted depth
    # direction than the predicted width, where an elliptic crop can no longer tell a turn from
    # a section stretched across it (the crop's own shape biases the axes it finds, and the
    # iterated crop ran away 63 -> 93 -> 170° on a held-out noisy dance). With the bound the
    # twist is the whole torso's, bit for bit. The bound's cost, asserted too: this clean girdle's
    # turn is found without it (measured when written: within 0.9° of the truth, the whole
    # torso 11.3° off)
    u_pred = np.array([0.0, 1.0, 0.0])
    a = np.radians(65.0)
    u_true = np.array([-np.sin(a), np.cos(a), 0.0])
    pts, body = _torso_points(u_true, girdle_round=False)
    t, inside = _crop(pts, body, u_pred)
    u_w, el_w = torso_twist(pts, t, inside, body, S, girdle=False)
    u_g, el_g = torso_twist(pts, t, inside, body, S, girdle=True)
    np.testing.assert_array_equal(u_g, u_w)
    assert el_g == el_w
    monkeypatch.setattr(labeling, "GIRDLE_MAX_TURN_COS", -1.0)
    u_free, el_free = torso_twist(pts, t, inside, body, S, girdle=True)
    assert el_free >= GIRDLE_MIN_ELONGATION
    assert _deg(u_free, u_pred) > GIRDLE_MAX_TURN_DEG, _deg(u_free, u_pred)
    assert _deg(u_free, u_true) < _deg(u_w, u_true), (_deg(u_free, u_true), _deg(u_w, u_true))
