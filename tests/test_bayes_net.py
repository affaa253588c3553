"""The length network: exact inference equals brute-force conditioning of the joint Gaussian,
and it corrects biased length measurements for the five people of the paper's Fig. 11.

The subjects' true lengths come from the bench's subject generator (``bench.world.subject``), not
from the tracker's own table."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bench.scenario import SubjectConfig
from bench.world.subject import FIG11_STATURES_MM, make_subject
from tracker.config import TrackerConfig
from tracker.bayes_net import HIDDEN, LEAF_OF, LengthNetwork, LinearGaussianNetwork, Node


def _brute_force(nodes, evidence):
    """Joint Gaussian in covariance form, X = B X + α + ε, conditioned by the Schur complement."""
    names = [n.name for n in nodes]
    k = len(nodes)
    B = np.zeros((k, k))
    alpha = np.array([n.alpha for n in nodes])
    D = np.diag([n.sigma ** 2 for n in nodes])
    for i, n in enumerate(nodes):
        for p, b in zip(n.parents, n.beta):
            B[i, names.index(p)] = b
    A = np.linalg.inv(np.eye(k) - B)
    mu, S = A @ alpha, A @ D @ A.T
    o = [names.index(e) for e in evidence]
    h = [i for i in range(k) if i not in o]
    xo = np.array(list(evidence.values()))
    K = S[np.ix_(h, o)] @ np.linalg.inv(S[np.ix_(o, o)])
    return [names[i] for i in h], mu[h] + K @ (xo - mu[o]), S[np.ix_(h, h)] - K @ S[np.ix_(o, h)]


def _true_lengths(subject):
    b = subject.body
    return {"Torso": b.length("torso"), "Thigh": b.length("l_thigh"), "Calf": b.length("l_calf"),
            "UpperArm": b.length("l_upper_arm"), "LowerArm": b.length("l_lower_arm")}


def _height(subject):
    """The network's Height leaf: stature minus head length, as the tracker measures it."""
    return subject.stature_m - subject.body.length("head")


def test_posterior_equals_brute_force_on_the_length_network():
    rng = np.random.default_rng(10)
    net = LengthNetwork.from_config(TrackerConfig())
    nodes = net.net.nodes
    leaves = [n.name for n in nodes if n.name not in HIDDEN]
    for _ in range(20):
        obs = [name for name in leaves if rng.random() < 0.6] or ["Height"]
        evidence = {name: float(rng.uniform(0.2, 1.6)) for name in obs}
        names, mean, cov = net.net.posterior(evidence)
        bnames, bmean, bcov = _brute_force(nodes, evidence)
        assert list(names) == bnames
        np.testing.assert_allclose(mean, bmean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cov, bcov, rtol=1e-8, atol=1e-14)


def test_posterior_equals_brute_force_on_random_networks():
    rng = np.random.default_rng(11)
    for _ in range(10):
        k = int(rng.integers(3, 9))
        nodes = []
        for i in range(k):
            par = tuple(f"n{j}" for j in range(i) if rng.random() < 0.4)
            nodes.append(Node(f"n{i}", par, tuple(rng.normal(0, 1, len(par))), float(rng.normal()),
                              float(rng.uniform(0.2, 2.0))))
        net = LinearGaussianNetwork(tuple(nodes))
        obs = [n.name for n in nodes if rng.random() < 0.5] or [nodes[-1].name]
        evidence = {o: float(rng.normal()) for o in obs}
        names, mean, cov = net.posterior(evidence)
        bnames, bmean, bcov = _brute_force(nodes, evidence)
        assert list(names) == bnames
        np.testing.assert_allclose(mean, bmean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(cov, bcov, rtol=1e-7, atol=1e-10)


def test_network_rejects_parents_listed_after_children():
    with pytest.raises(ValueError):
        LinearGaussianNetwork((Node("a", ("b",), (1.0,)), Node("b")))


@pytest.mark.parametrize("stature_mm", FIG11_STATURES_MM)
def test_biased_lengths_within_five_percent_in_four_frames(stature_mm):
    # People of the table's average proportions (variation 0) at the five statures of Fig. 11;
    # every measured limb length biased by +20 % or -20 % in every frame, every sign pattern.
    # The paper: convergence in 3-4 frames; the issue: within 5 % in <= 4 frames.
    subject = make_subject(SubjectConfig(height_mm=stature_mm, variation=0.0), seed=0)
    true = _true_lengths(subject)
    measured_names = list(LEAF_OF)
    worst = 0.0
    for signs in itertools.product((-1, 1), repeat=len(measured_names)):
        net = LengthNetwork.from_config(TrackerConfig())
        meas = {h: true[h] * (1 + 0.2 * sg) for h, sg in zip(measured_names, signs)}
        for _ in range(4):
            est = net.update(meas, _height(subject))
        worst = max(worst, max(abs(est[h] / true[h] - 1) for h in HIDDEN))
    assert worst <= 0.05, worst


def test_network_beats_noisy_measurements_on_varied_subjects():
    # Seeded subjects with the bench's default per-segment variation (3 %), measurements with
    # zero-mean errors of up to ±20 % drawn anew each frame: after 4 frames the refined lengths
    # are on average closer to the truth than the raw measurements.
    rng = np.random.default_rng(12)
    raw, refined = [], []
    for seed, stature in enumerate(FIG11_STATURES_MM):
        subject = make_subject(SubjectConfig(height_mm=stature), seed=seed)
        true = _true_lengths(subject)
        net = LengthNetwork.from_config(TrackerConfig())
        for _ in range(4):
            meas = {h: true[h] * (1 + rng.uniform(-0.2, 0.2)) for h in LEAF_OF}
            est = net.update(meas, _height(subject))
        raw += [abs(meas[h] / true[h] - 1) for h in LEAF_OF]
        refined += [abs(est[h] / true[h] - 1) for h in LEAF_OF]
    assert np.mean(refined) < 0.5 * np.mean(raw), (np.mean(refined), np.mean(raw))


def test_height_replaced_when_measured_lengths_clearly_exceed_it():
    # A seated person's voxel height is far below the sum of the leg and torso lengths: the
    # network must take the sum, not shrink every length toward the low height.
    subject = make_subject(SubjectConfig(height_mm=1750, variation=0.0), seed=0)
    true = _true_lengths(subject)
    net = LengthNetwork.from_config(TrackerConfig())
    est = net.update(dict(true), 0.6 * _height(subject))
    assert all(abs(est[h] / true[h] - 1) < 0.05 for h in HIDDEN)


def test_missing_measurements_fall_back_to_height_and_proportions():
    subject = make_subject(SubjectConfig(height_mm=1651, variation=0.0), seed=0)
    true = _true_lengths(subject)
    est = LengthNetwork.from_config(TrackerConfig()).update({h: None for h in LEAF_OF}, _height(subject))
    assert all(abs(est[h] / true[h] - 1) < 0.05 for h in HIDDEN)
