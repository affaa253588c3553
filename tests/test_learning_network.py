"""The learning length network (``length_error_model``): the prior once, each measured leaf
with a persistent and a per-frame error.

Subjects come from the bench's generator (``bench.world.subject``, segments varying 5 % from the
bench's table, which is not the tracker's), and their measurements are simulated with the
error model the network is told: a persistent error per subject and leaf, drawn once, plus
per-frame noise. (The withdrawn "±20 % in every frame" premise rewarded a network that ignores
its measurements: a persistent bias and a real proportion look the same to it. Here the
persistent error is a random one of known spread, as a measuring method's is.)
"""

from __future__ import annotations

import math

import numpy as np

from bench.scenario import SubjectConfig
from bench.world.subject import make_subject
from tracker.bayes_net import SUM_LEAVES, LearningLengthNetwork, Measurement, length_network
from tracker.config import TrackerConfig

#: the paper's measured leaves and the hidden length each measures
LEAVES = {"ThM": "Thigh", "CM": "Calf", "UAM": "UpperArm", "LAM": "LowerArm"}
#: per-frame and persistent error std (m): the per-frame scatter of the thigh and calf
#: measurements on held-out 25 mm captures was 10-20 mm (session-4 note); persistent: half a voxel
SIGMA_N = 0.015
SIGMA_B = 0.0125


def _net() -> LearningLengthNetwork:
    net = length_network(TrackerConfig(length_error_model=True).resolved())
    assert isinstance(net, LearningLengthNetwork)
    return net


def _truth(subject) -> dict[str, float]:
    b = subject.body
    return {"Torso": b.length("torso"), "Thigh": b.length("l_thigh"), "Calf": b.length("l_calf"),
            "UpperArm": b.length("l_upper_arm"), "LowerArm": b.length("l_lower_arm")}


def _height(subject) -> float:
    return subject.stature_m - subject.body.length("head")


def _subjects(n: int, seed0: int = 100):
    rng = np.random.default_rng(7)
    for i in range(n):
        cfg = SubjectConfig(height_mm=float(rng.uniform(1450.0, 1950.0)), variation=0.05)
        yield make_subject(cfg, seed=seed0 + i)


def _frames(truth, rng, n_frames, bias):
    """n_frames of measurements of the four leaves: truth + persistent bias + per-frame noise."""
    return [[Measurement(leaf, truth[h] + bias[leaf] + SIGMA_N * rng.standard_normal(), SIGMA_N, SIGMA_B)
             for leaf, h in LEAVES.items()] for _ in range(n_frames)]


def test_after_four_frames_closer_to_the_truth_than_the_prior_and_the_raw_mean():
    rng = np.random.default_rng(3)
    err_post, err_prior, err_mean = [], [], []
    for subject in _subjects(150):
        truth, H = _truth(subject), _height(subject)
        bias = {leaf: SIGMA_B * rng.standard_normal() for leaf in LEAVES}
        frames = _frames(truth, rng, 4, bias)
        net = _net()
        prior = net.update([], H)
        for f in frames:
            post = net.update(f, H)
        for leaf, h in LEAVES.items():
            raw = np.mean([m.value for f in frames for m in f if m.leaf == leaf])
            err_post.append(post[h] - truth[h])
            err_prior.append(prior[h] - truth[h])
            err_mean.append(raw - truth[h])
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))
    assert rms(err_post) < rms(err_prior)
    assert rms(err_post) < rms(err_mean)


def test_a_gross_first_frame_error_is_corrected_within_four_frames():
    """A calf measured 30 % short in the first frame (legs held together at acquisition), then
    measured well: within 4 frames the calf is within 5 % of the truth."""
    rng = np.random.default_rng(5)
    worst = 0.0
    for subject in _subjects(40, seed0=300):
        truth, H = _truth(subject), _height(subject)
        bias = {leaf: 0.0 for leaf in LEAVES}
        frames = _frames(truth, rng, 4, bias)
        frames[0] = [Measurement("CM", 0.7 * truth["Calf"], SIGMA_N, SIGMA_B) if m.leaf == "CM" else m
                     for m in frames[0]]
        net = _net()
        for f in frames:
            post = net.update(f, H)
        worst = max(worst, abs(post["Calf"] - truth["Calf"]) / truth["Calf"])
    assert worst < 0.05


def test_refinement_stops_within_four_frames():
    """The lengths stop changing within 4 frames: the tracker's stop rule (no length changes by
    more than ``refine_tol_m`` in a measured frame, ``Tracker._refine``) turns refinement off by
    the fourth frame, after which the lengths are frozen. (A leaf's posterior keeps moving by
    about its per-frame noise / n: a 220 mm forearm with 15 mm noise would move more than 1 %
    a frame until frame 7 if refinement never stopped.)"""
    rng = np.random.default_rng(9)
    tol = TrackerConfig().refine_tol_m
    stops = []
    for subject in _subjects(40, seed0=500):
        truth, H = _truth(subject), _height(subject)
        bias = {leaf: SIGMA_B * rng.standard_normal() for leaf in LEAVES}
        net = _net()
        prev = net.update(_frames(truth, rng, 1, bias)[0], H)      # the acquisition frame
        for i, f in enumerate(_frames(truth, rng, 20, bias), start=1):
            post = net.update(f, H)
            if max(abs(post[h] - prev[h]) for h in post) < tol:
                stops.append(i)
                break
            prev = post
        else:
            stops.append(None)
    assert all(i is not None and i <= 4 for i in stops), stops


def test_a_leaf_error_variance_is_the_persistent_plus_the_averaged_per_frame_part():
    net = _net()
    values = [0.40, 0.42, 0.38, 0.41, 0.39]
    for v in values:
        net.update([Measurement("ThM", v, 0.02, 0.01)], 1.5)
    mean, var = net.leaf_estimate("ThM")
    assert math.isclose(mean, np.mean(values), rel_tol=1e-12)
    assert math.isclose(var, 0.01 ** 2 + 0.02 ** 2 / len(values), rel_tol=1e-12)


def test_the_prior_enters_once_so_a_persistent_measurement_is_followed():
    """The paper's network settles ~9 % of the way toward a persistent measurement; this one,
    given measurements 8 % longer than the table's thigh and a small persistent error, moves
    most of the way there (the data are believed in proportion to what they resolve)."""
    subject = next(_subjects(1, seed0=900))
    H = _height(subject)
    prior = _net().update([], H)
    target = 1.08 * prior["Thigh"]
    net = _net()
    for _ in range(30):
        post = net.update([Measurement("ThM", target, 0.01, 0.002)], H)
    assert (post["Thigh"] - prior["Thigh"]) > 0.7 * (target - prior["Thigh"])


def test_a_straight_limb_sum_moves_both_of_its_lengths():
    """ArmM = UpperArm + c·LowerArm: an arm measured 6 % longer than the prior's lengthens both."""
    prior = _net().update([], 1.5)
    parents, beta = SUM_LEAVES["ArmM"]
    arm = sum(b * prior[p] for p, b in zip(parents, beta))
    net = _net()
    for _ in range(10):
        post = net.update([Measurement("ArmM", 1.06 * arm, 0.01, 0.005)], 1.5)
    assert post["UpperArm"] > prior["UpperArm"] and post["LowerArm"] > prior["LowerArm"]
    new_arm = sum(b * post[p] for p, b in zip(parents, beta))
    assert new_arm > arm * 1.03


def test_the_paper_profile_keeps_the_papers_network():
    net = length_network(TrackerConfig(profile="paper").resolved())
    assert not isinstance(net, LearningLengthNetwork)
    assert isinstance(length_network(TrackerConfig().resolved()), LearningLengthNetwork)


def _straight_limb_frames(truth, rng, n_frames):
    """n_frames of the acquisition pose's measurements (every limb straight): the sums ArmM and
    LegM (``SUM_LEAVES``), truth + persistent bias + per-frame noise."""
    val = {leaf: sum(w * truth[p] for p, w in zip(*SUM_LEAVES[leaf])) for leaf in ("ArmM", "LegM")}
    bias = {leaf: SIGMA_B * rng.standard_normal() for leaf in val}
    return [[Measurement(leaf, v + bias[leaf] + SIGMA_N * rng.standard_normal(), SIGMA_N, SIGMA_B)
             for leaf, v in val.items()] for _ in range(n_frames)]


def test_the_stature_prior_keeps_an_arm_measurement_out_of_the_torso():
    # the Height fixed, an arm measured 50 mm longer: with every limb a proportion of the torso
    # the torso grows with it and the legs shrink (measured +10.9 / -0.5 mm); with the stature
    # prior the whole person grows a little (torso +3.7, thigh +4.9 mm)
    d = {}
    for stature_prior in (False, True):
        out = []
        for arm in (0.70, 0.75):
            net = LearningLengthNetwork(height_sigma_m=0.03, prior_cv=0.2, stature_prior=stature_prior)
            out.append(net.update([Measurement("ArmM", arm, SIGMA_N, SIGMA_B)], 1.50))
        d[stature_prior] = {h: out[1][h] - out[0][h] for h in out[0]}
        assert d[stature_prior]["UpperArm"] > 0.01 and d[stature_prior]["LowerArm"] > 0.01
    assert d[False]["Thigh"] < 0 and d[False]["Calf"] < 0
    assert d[True]["Thigh"] > 0 and d[True]["Calf"] > 0
    assert 0 < d[True]["Torso"] < 0.4 * d[False]["Torso"]


def test_with_straight_limbs_only_the_stature_prior_finds_the_torso_better():
    # the acquisition pose (every limb straight, 4 frames): the torso is measured only through
    # the Height and the legs' sum; bench subjects, whose arms do not follow their torsos
    rng = np.random.default_rng(3)
    err = {False: {}, True: {}}
    for subject in _subjects(150):
        truth, H = _truth(subject), _height(subject)
        frames = _straight_limb_frames(truth, rng, 4)
        for sp in err:
            net = LearningLengthNetwork(height_sigma_m=0.03, prior_cv=0.2, stature_prior=sp)
            for f in frames:
                post = net.update(f, H)
            for h in truth:
                err[sp].setdefault(h, []).append(post[h] / truth[h] - 1.0)
    rms = {sp: {h: float(np.sqrt(np.mean(np.square(v)))) for h, v in e.items()} for sp, e in err.items()}
    # measured: torso 3.0 % against 3.7 % rms; every other part within 0.05 points
    assert rms[True]["Torso"] < 0.9 * rms[False]["Torso"]
    assert all(rms[True][h] <= 1.01 * rms[False][h] for h in rms[True])


def test_the_full_profile_has_the_stature_prior():
    assert TrackerConfig().resolved().stature_prior is True
    assert TrackerConfig(profile="paper").resolved().stature_prior is False
    full = length_network(TrackerConfig().resolved())
    assert any(n.name == "Stature" for n in full._prior_nodes)
