"""The Gaussian linear Bayesian network of the paper's section 4.2 (Fig. 10) for part lengths.

A linear Gaussian network
-------------------------
Every node Y with parents Z is ``p(Y | Z = z) = N(α + βᵀz, σ²)`` (paper eq. 9). The joint is
Gaussian; writing the network as X = B X + α + ε, ε ~ N(0, D), D = diag(σ²), its information
form is Λ = (I - B)ᵀ D⁻¹ (I - B), η = (I - B)ᵀ D⁻¹ α. Inference is exact: conditioning on
observed nodes O gives the hidden nodes' posterior N(Λ_HH⁻¹ (η_H - Λ_HO x_O), Λ_HH⁻¹).
(The tests check this against the covariance form, μ = (I - B)⁻¹ α, Σ = (I - B)⁻¹ D (I - B)⁻ᵀ,
conditioned by the Schur complement.)

The length network (Fig. 10)
----------------------------
Hidden true lengths (m): Torso, Thigh, Calf, UpperArm, LowerArm. Leaves: the current frame's
measurements ThM, CM, UAM, LAM (left and right averaged; a part measured on neither side is
left unobserved), the past leaves Th0, C0, UA0, LA0 (set to the previous frame's posterior
mean of their parent; unobserved in the first frame) and Height (stature minus head length,
measured in the first frame). As the paper says, the torso length is not measured (the
labeling fits the known torso, so its "measurement" is the model's own value).

The text does not list the figure's arrows between the hidden nodes; we make every limb length
a child of Torso (Torso → Thigh, Calf, UpperArm, LowerArm: each a proportion of the torso),
and Height a child of Torso, Thigh and Calf. (A chain Torso → UpperArm → LowerArm was tried
first: it adds the two ratios' spreads for the lower arm, and a +20 % bias on both arm
measurements then leaked 5.5 % into the lower arm.) Parameters, all from
``tracker.anthropometry`` (fractions f of stature, Winter):

* Torso ~ N(f_torso·H_ref, (cv_T·f_torso·H_ref)²), cv_T = ``prior_cv`` (0.2): a broad prior (H_ref = 1.70 m; ±3 sd covers
  statures of 0.7-2.7 m), so the scale comes from Height, not from the prior.
* limb | Torso ~ N(β·Torso, σ²), β = f_limb / f_torso, σ = √2·CV·f_limb·H_ref: the
  between-person spread (CV = 4.5 %) of both segments enters the ratio.
* Height | Torso, Thigh, Calf ~ N(k·(Torso + Thigh + Calf), σ_H²), k = 1 / (1 - a / (1 - h)),
  a = ankle height 0.039, h = head 0.130 (the model's legs end at the ankle; the stature
  reaches the floor), σ_H = ``height_sigma_m`` (measurement from voxels; 3 cm).
* measured leaf | length ~ N(length, (cv_m·f·H_ref)²), cv_m = ``measurement_cv`` (0.2:
  the paper calls the measured lengths "very inaccurate"; ±20 % is the error the issue sets).
* past leaf | length ~ N(length, (cv_0·f·H_ref)²), cv_0 = ``past_cv`` (0.2, = cv_m).

The values in parentheses are ``tracker.config.TrackerConfig``'s defaults (``bn_*``), the only
place they are set; ``LengthNetwork.from_config`` builds the network from a config.

With a constant bias b on a measurement the refined length settles at a fraction
w_m / (w_m + w_prior) of b (the past leaf changes the speed, not the fixed point); with the
defaults that is ≈ 9 % of the bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from . import anthropometry as anth
from .config import TrackerConfig

__all__ = ["Node", "LinearGaussianNetwork", "LengthNetwork", "LearningLengthNetwork", "Measurement",
           "HIDDEN", "LEAF_OF", "SUM_LEAVES", "length_network"]


@dataclass(frozen=True)
class Node:
    """One node: p(name | parents) = N(alpha + beta · parents, sigma²)."""

    name: str
    parents: tuple[str, ...] = ()
    beta: tuple[float, ...] = ()
    alpha: float = 0.0
    sigma: float = 1.0


class LinearGaussianNetwork:
    """A Gaussian linear Bayesian network; nodes must be given parents first."""

    def __init__(self, nodes: tuple[Node, ...]):
        self.nodes = tuple(nodes)
        self.names = tuple(n.name for n in self.nodes)
        self.index = {n: i for i, n in enumerate(self.names)}
        if len(self.index) != len(self.names):
            raise ValueError("node names must be unique")
        k = len(self.nodes)
        self.B = np.zeros((k, k))
        self.alpha = np.array([n.alpha for n in self.nodes], dtype=float)
        self.var = np.array([n.sigma ** 2 for n in self.nodes], dtype=float)
        for i, n in enumerate(self.nodes):
            if len(n.parents) != len(n.beta):
                raise ValueError(f"node {n.name}: {len(n.parents)} parents but {len(n.beta)} weights")
            for p, b in zip(n.parents, n.beta):
                j = self.index.get(p)
                if j is None or j >= i:
                    raise ValueError(f"node {n.name}: parent {p} must be listed before it")
                self.B[i, j] = b
        A = np.eye(k) - self.B
        self._Lam = A.T @ (A / self.var[:, None])
        self._eta = A.T @ (self.alpha / self.var)

    def information(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns the joint's information form (Λ (k, k), η (k,))."""
        return self._Lam.copy(), self._eta.copy()

    def posterior(self, evidence: Mapping[str, float]) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """Returns (hidden names, mean, covariance) of the unobserved nodes given ``evidence``."""
        obs = [self.index[n] for n in evidence]
        hid = [i for i in range(len(self.names)) if i not in set(obs)]
        xo = np.array([float(evidence[self.names[i]]) for i in obs])
        L_hh = self._Lam[np.ix_(hid, hid)]
        h = self._eta[hid] - (self._Lam[np.ix_(hid, obs)] @ xo if obs else 0.0)
        cov = np.linalg.inv(L_hh)
        return tuple(self.names[i] for i in hid), cov @ h, cov


HIDDEN = ("Torso", "Thigh", "Calf", "UpperArm", "LowerArm")
#: the anthropometry key of each hidden length
_FRACTION_KEY = {"Torso": "torso", "Thigh": "thigh", "Calf": "calf", "UpperArm": "upper_arm",
                 "LowerArm": "lower_arm"}
#: hidden node -> (measured leaf, past leaf)
LEAF_OF = {"Thigh": ("ThM", "Th0"), "Calf": ("CM", "C0"), "UpperArm": ("UAM", "UA0"),
           "LowerArm": ("LAM", "LA0")}
_PARENT = {"Thigh": "Torso", "Calf": "Torso", "UpperArm": "Torso", "LowerArm": "Torso"}


class LengthNetwork:
    """The Fig. 10 network with its memory of the previous frame's posterior (the past leaves).

    ``update(measured, height)`` returns the posterior mean of the five lengths (m) as a dict.
    """

    @classmethod
    def from_config(cls, config: TrackerConfig) -> "LengthNetwork":
        """Returns the network with the config's ``bn_*`` parameters."""
        return cls(measurement_cv=config.bn_measurement_cv, past_cv=config.bn_past_cv,
                   height_sigma_m=config.bn_height_sigma_m, prior_cv=config.bn_prior_cv)

    def __init__(self, *, measurement_cv: float, past_cv: float, height_sigma_m: float,
                 prior_cv: float):
        f = {h: anth.LENGTH_FRACTION[_FRACTION_KEY[h]] for h in HIDDEN}
        H = anth.REFERENCE_STATURE_M
        cv_p = math.sqrt(2.0) * anth.LENGTH_CV
        nodes = [Node("Torso", alpha=f["Torso"] * H, sigma=prior_cv * f["Torso"] * H)]
        for child in ("Thigh", "Calf", "UpperArm", "LowerArm"):
            par = _PARENT[child]
            nodes.append(Node(child, (par,), (f[child] / f[par],), 0.0, cv_p * f[child] * H))
        k = 1.0 / (1.0 - anth.ANKLE_HEIGHT_FRACTION / (1.0 - anth.LENGTH_FRACTION["head"]))
        nodes.append(Node("Height", ("Torso", "Thigh", "Calf"), (k, k, k), 0.0, height_sigma_m))
        for h, (m, p) in LEAF_OF.items():
            nodes.append(Node(m, (h,), (1.0,), 0.0, measurement_cv * f[h] * H))
            nodes.append(Node(p, (h,), (1.0,), 0.0, past_cv * f[h] * H))
        self.net = LinearGaussianNetwork(tuple(nodes))
        self.height_factor = k
        self.past: dict[str, float] | None = None

    def reset(self) -> None:
        """Forgets the past leaves (a new person, or a new acquisition)."""
        self.past = None

    def evidence(self, measured: Mapping[str, float | None], height: float) -> dict[str, float]:
        """Returns the evidence dict of one frame (measured: hidden name -> length or None)."""
        ev = {"Height": float(height)}
        for h, (m, p) in LEAF_OF.items():
            v = measured.get(h)
            if v is not None and np.isfinite(v) and v > 0:
                ev[m] = float(v)
            if self.past is not None:
                ev[p] = self.past[h]
        return ev

    def update(self, measured: Mapping[str, float | None], height: float) -> dict[str, float]:
        """Returns the posterior mean lengths (m) given this frame's measurements and Height.

        As the paper says, when the measured limb lengths clearly exceed the Height (the
        person is not standing up), their sum stands in for it.
        """
        total = sum(measured.get(h) or 0.0 for h in ("Torso", "Thigh", "Calf"))
        if total * self.height_factor > 1.1 * height:
            height = total * self.height_factor
        names, mean, _ = self.net.posterior(self.evidence(measured, height))
        post = dict(zip(names, mean))
        out = {h: float(post[h]) for h in HIDDEN}
        self.past = out
        return out


# ----------------------------------------------------------------------------- beyond the paper

#: measured leaves beyond the paper's four: a straight limb's total extent from its joint to its
#: extremity (the fingertips, the sole), a sum of its two lengths and the hand / ankle height
#: the model does not have; (parents, weights): ArmM = UpperArm + c·LowerArm, c = (forearm +
#: hand) / forearm, LegM = Thigh + c·Calf, c = (calf + ankle height) / calf (``anthropometry``)
SUM_LEAVES = {
    "ArmM": (("UpperArm", "LowerArm"),
             (1.0, 1.0 + anth.HAND_LENGTH_FRACTION / anth.LENGTH_FRACTION["lower_arm"])),
    "LegM": (("Thigh", "Calf"), (1.0, 1.0 + anth.ANKLE_HEIGHT_FRACTION / anth.LENGTH_FRACTION["calf"])),
}
#: every measured leaf of the learning network: the paper's four, one per hidden limb length,
#: and the two sums
_DIRECT = {m: (h,) for h, (m, _p) in LEAF_OF.items()}


@dataclass(frozen=True)
class Measurement:
    """One frame's measurement of a leaf (``ThM``, ``CM``, ``UAM``, ``LAM``, ``ArmM``, ``LegM``).

    value (m); sigma (m): its per-frame error std (what this frame's measurement resolves);
    bias (m): the std of the error it shares with every other frame's measurement of the
    same leaf (the method's persistent error: the hull's dilation at the ends, the scaling
    for a hand or foot the model does not have).
    """

    leaf: str
    value: float
    sigma: float
    bias: float


class LearningLengthNetwork:
    """Fig. 10's network that learns from its measurements (beyond the paper, switch
    ``length_error_model``).

    The paper's network feeds each frame's posterior back as the past leaves, which counts the
    prior once per frame: a length settles at (w_prior·prior + w_m·measurement) /
    (w_prior + w_m) however many frames measured it (≈ 9 % of the way from the table toward a
    persistent measurement with the defaults). Here each measured leaf has an error model
    with a persistent part and a per-frame part: n measurements m_i = L + b + e_i,
    b ~ N(0, σ_b²), e_i ~ N(0, σ_i²). Their sufficient statistic is the precision-weighted
    mean m̄ = Σ m_i/σ_i² / Σ 1/σ_i², with error variance σ_b² + 1 / Σ 1/σ_i² (σ_b² + σ_n²/n
    for equal σ_i): each frame the network is solved once, from the prior and every leaf's
    m̄ with that variance. The prior enters once; as frames accumulate a leaf's weight grows
    until the persistent part σ_b limits it. The paper's fixed past leaf is the other
    extreme, a leaf whose error never averages out.

    Hidden nodes, their prior (Torso broad, each limb a proportion of the torso) and the
    Height leaf are the paper network's (``LengthNetwork``), or with ``stature_prior`` (beyond
    the paper, switch ``stature_prior``) each length a proportion of a hidden Stature with its
    own spread (``_stature_prior_nodes``: an arm measured long then makes the whole person a
    little larger, not the torso longer and the legs shorter; held-out 25 mm captures: torso at
    frame 10 +7.7 -> +6.4 % on a short-torso subject, MPJPE 20.3 -> 20.1 and 19.3 -> 18.6 mm);
    the measured leaves are the paper's four (ThM, CM, UAM, LAM) and, for a straight limb, the
    sums ``SUM_LEAVES``.

    A measurement farther than ``gate`` standard deviations from the posterior's prediction of
    its leaf (the prediction's and the measurement's variances summed) is left out as a
    labeling failure (a forearm cut short by the torso, a limb grown into the ghost volume);
    every measurement is kept and tested again each frame (``update``), so one left out early
    can come back and one let in early can be dropped.
    """

    def __init__(self, *, height_sigma_m: float, prior_cv: float, gate: float = 3.0,
                 stature_prior: bool = False):
        self._paper = LengthNetwork(measurement_cv=1.0, past_cv=1.0, height_sigma_m=height_sigma_m,
                                    prior_cv=prior_cv)
        if stature_prior:
            self._prior_nodes = _stature_prior_nodes(height_sigma_m, prior_cv, self._paper.height_factor)
        else:
            self._prior_nodes = tuple(n for n in self._paper.net.nodes if n.name in (*HIDDEN, "Height"))
        self.gate = float(gate)
        self.reset()

    def reset(self) -> None:
        """Forgets every measurement (a new person, or a new acquisition)."""
        # every valid measurement so far, one row each: leaf index in _LEAVES, value, sigma,
        # bias, and whether the gate let it in as of the last update
        self._leaf = np.zeros(0, int)
        self._val = np.zeros(0)
        self._sig = np.zeros(0)
        self._bias = np.zeros(0)
        self._used = np.zeros(0, bool)
        self.rejected = 0

    @staticmethod
    def _parents(leaf: str) -> tuple[tuple[str, ...], tuple[float, ...]]:
        if leaf in SUM_LEAVES:
            return SUM_LEAVES[leaf]
        if leaf in _DIRECT:
            return _DIRECT[leaf], (1.0,)
        raise ValueError(f"unknown measured leaf {leaf!r}; expected one of {sorted(_LEAVES)}")

    def leaf_estimate(self, leaf: str, used: np.ndarray | None = None) -> tuple[float, float] | None:
        """Returns (m̄, its error variance σ_b² + 1/Σ 1/σ_i²) of a leaf over the measurements the
        gate let in, None if it has none."""
        used = self._used if used is None else np.asarray(used, bool)
        sel = used & (self._leaf == _LEAVES.index(leaf))
        if not sel.any():
            return None
        w = 1.0 / self._sig[sel] ** 2
        return float(w @ self._val[sel] / w.sum()), float(self._bias[sel].max()) ** 2 + 1.0 / float(w.sum())

    def _posterior(self, height: float, used: np.ndarray) -> tuple[dict[str, float], np.ndarray]:
        nodes, ev = list(self._prior_nodes), {"Height": float(height)}
        for li in dict.fromkeys(self._leaf[used].tolist()):
            leaf = _LEAVES[li]
            mean, var = self.leaf_estimate(leaf, used)
            parents, beta = self._parents(leaf)
            nodes.append(Node(leaf, parents, beta, 0.0, math.sqrt(var)))
            ev[leaf] = mean
        names, mean, cov = LinearGaussianNetwork(tuple(nodes)).posterior(ev)
        order = [names.index(h) for h in HIDDEN]
        return {h: float(mean[i]) for h, i in zip(HIDDEN, order)}, cov[np.ix_(order, order)]

    def posterior(self, height: float) -> tuple[dict[str, float], np.ndarray]:
        """Returns (the posterior mean lengths by hidden name, their covariance in HIDDEN order)."""
        return self._posterior(height, self._used)

    def _within_gate(self, mean: dict[str, float], cov: np.ndarray, rows: slice = slice(None)) -> np.ndarray:
        """Returns (n,) bool: whether each measurement of rows lies within ``gate`` standard
        deviations of the posterior's prediction of its leaf (the prediction's and the
        measurement's variances summed)."""
        G = _LEAF_GAINS[self._leaf[rows]]                       # (n, len(HIDDEN))
        pred = G @ np.array([mean[h] for h in HIDDEN])
        var = np.einsum("ij,jk,ik->i", G, cov, G) + self._sig[rows] ** 2 + self._bias[rows] ** 2
        return np.abs(self._val[rows] - pred) <= self.gate * np.sqrt(var)

    def update(self, measurements, height: float) -> dict[str, float]:
        """Adds this frame's measurements (an iterable of ``Measurement``) and returns the
        posterior mean lengths (m) by hidden name.

        The gate: the new measurements are tested against the posterior so far; then every
        measurement so far is tested again against the posterior of those let in, until the
        set stops changing (at most ``GATE_ROUNDS`` rounds), so that an outlier let in while
        it was alone (a first frame with the legs held together) is dropped once good
        measurements outvote it."""
        mean, cov = self.posterior(height)
        new = []
        for m in measurements:
            if not (m.leaf and np.isfinite(m.value) and m.value > 0 and m.sigma > 0 and np.isfinite(m.sigma)):
                continue
            self._parents(m.leaf)
            new.append(m)
        if new:
            n0 = len(self._val)
            self._leaf = np.r_[self._leaf, [_LEAVES.index(m.leaf) for m in new]]
            self._val = np.r_[self._val, [m.value for m in new]]
            self._sig = np.r_[self._sig, [m.sigma for m in new]]
            self._bias = np.r_[self._bias, [m.bias for m in new]]
            self._used = np.r_[self._used, self._within_gate(mean, cov, slice(n0, None))]
        for _ in range(GATE_ROUNDS):
            mean, cov = self.posterior(height)
            used = self._within_gate(mean, cov)
            if np.array_equal(used, self._used):
                break
            self._used = used
        self.rejected = int(len(self._used) - self._used.sum())
        return self.posterior(height)[0]


#: the learning network's measured leaves, and per leaf its weights on the HIDDEN lengths
_LEAVES: tuple[str, ...] = (*_DIRECT, *SUM_LEAVES)


def _leaf_gains() -> np.ndarray:
    G = np.zeros((len(_LEAVES), len(HIDDEN)))
    for i, leaf in enumerate(_LEAVES):
        parents, beta = LearningLengthNetwork._parents(leaf)
        for p, b in zip(parents, beta):
            G[i, HIDDEN.index(p)] = b
    return G


#: rounds of re-gating every measurement against the posterior (``LearningLengthNetwork.update``)
GATE_ROUNDS = 3
_LEAF_GAINS = _leaf_gains()


def _stature_prior_nodes(height_sigma_m: float, prior_cv: float, k: float) -> tuple[Node, ...]:
    """Returns the prior of the five lengths as proportions of a hidden Stature (beyond the
    paper, ``stature_prior``): Stature ~ N(H_ref, (prior_cv·H_ref)²), each length | Stature ~
    N(f·Stature, (CV·f·H_ref)²) with its own between-person spread (``anthropometry``: the table
    is fractions of stature, CV = ``LENGTH_CV`` of length / stature), and the Height leaf as in
    ``LengthNetwork``. With every limb a proportion of the torso instead, an arm measured long
    says the torso is long and, the Height fixed, the legs short."""
    H = anth.REFERENCE_STATURE_M
    nodes = [Node("Stature", alpha=H, sigma=prior_cv * H)]
    for h in HIDDEN:
        f = anth.LENGTH_FRACTION[_FRACTION_KEY[h]]
        nodes.append(Node(h, ("Stature",), (f,), 0.0, anth.LENGTH_CV * f * H))
    nodes.append(Node("Height", ("Torso", "Thigh", "Calf"), (k, k, k), 0.0, height_sigma_m))
    return tuple(nodes)


def length_network(config: TrackerConfig):
    """Returns the config's length network: the paper's (``LengthNetwork``) or, with
    ``length_error_model``, the learning one (``LearningLengthNetwork``)."""
    if config.length_error_model:
        return LearningLengthNetwork(height_sigma_m=config.bn_height_sigma_m, prior_cv=config.bn_prior_cv,
                                     stature_prior=bool(config.stature_prior))
    return LengthNetwork.from_config(config)
