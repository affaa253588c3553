"""Forward kinematics of the twist model by the product of exponentials, and its Jacobian.

Symbols
-------
x : (23,) state [t (3, m, world), q (4, w x y z, torso orientation), θ (16, rad)]
p : (23, 3) the POINT_NAMES points in world coordinates (m)
J : (69, 23) d p.ravel() / d x, row 3·i + c is coordinate c of point i

A point with chain (axes i1 .. im, proximal first) is at (paper eqs. 4-7)
``p_world = R0 · (T_i1 · ... · T_im · p_torso(0)) + t0`` with ``T_k = exp(ξ_k θ_k)``,
``ξ_k = (ω_k, -ω_k × q_k)`` and ``R0 = R(q / |q|)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .body import (ANGLES, AXES, AXIS_INDEX, CHAINS, N_STATE, PART_NAMES, POINT_CHAIN, POINT_INDEX, POINT_NAMES, Q,
                   T, BodyModel, clamp_state)
from .rotations import QUAT_TENSOR, hat, quat_to_matrix

__all__ = ["points", "jacobian", "points_and_jacobian", "fit_angles", "part_poses", "joint_transforms"]

_OMEGA = np.array([a.omega for a in AXES], dtype=float)                  # (16, 3)


_K = hat(_OMEGA)                     # (16, 3, 3)
_K2 = _K @ _K


_CROSS_A = np.array([1, 2, 0])
_CROSS_B = np.array([2, 0, 1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns the row-wise cross products of (n, 3) arrays (np.cross is slow for small n)."""
    return a[:, _CROSS_A] * b[:, _CROSS_B] - a[:, _CROSS_B] * b[:, _CROSS_A]


@dataclass(frozen=True)
class _Topology:
    """Index arrays of the kinematic tree, independent of the body's dimensions."""

    chains: np.ndarray         # (17, D) axis indices of each slot's chain, proximal first, padded with 16
    point_last: np.ndarray     # (23,) slot of the distal-most axis of each point's chain
    pair_point: np.ndarray     # (P,) point index of each (point, axis) pair of the Jacobian
    pair_axis: np.ndarray      # (P,) axis index
    pair_parent: np.ndarray    # (P,) slot of the axis' parent
    pair_joint: np.ndarray     # (P,) index in POINT_NAMES of the axis' joint (its point q)
    pair_col: np.ndarray       # (P,) which coordinate axis ω is (every ω is ±e_i) ...
    pair_sign: np.ndarray      # (P,) ... and its sign


@lru_cache(maxsize=1)
def _topology() -> _Topology:
    # Slot 16 is the identity (the torso); slot k < 16 is the cumulative transform up to
    # and including axis k.
    ident = len(AXES)
    parent = np.array([AXIS_INDEX[a.parent] if a.parent else ident for a in AXES])
    chains = []
    for a in AXES:
        c, p = [], a.name
        while p is not None:
            c.append(AXIS_INDEX[p])
            p = AXES[AXIS_INDEX[p]].parent
        chains.append(c[::-1])
    depth = max(map(len, chains))
    chains = np.array([c + [ident] * (depth - len(c)) for c in chains] + [[ident] * depth])
    point_last = np.array([AXIS_INDEX[POINT_CHAIN[p][-1]] if POINT_CHAIN[p] else ident for p in POINT_NAMES])
    pp, pa = [], []
    for i, p in enumerate(POINT_NAMES):
        for name in POINT_CHAIN[p]:
            pp.append(i)
            pa.append(AXIS_INDEX[name])
    pa = np.array(pa)
    # Every axis passes through a joint that is itself one of the points, moved by the
    # axis' proximal chain only: its current position is that point's.
    joint = np.array([POINT_INDEX[AXES[k].joint] for k in pa])
    omega = _OMEGA[pa]
    col = np.abs(omega).argmax(1)
    if not np.allclose(np.abs(omega).max(1), 1.0):
        raise AssertionError("the Jacobian assumes every axis is a coordinate axis")
    sign = omega[np.arange(len(pa)), col]
    return _Topology(chains, point_last, np.array(pp), pa, parent[pa], joint, col, sign)


@lru_cache(maxsize=64)
def _body_constants(body: BodyModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (q (16, 3) axis points, p0 (23, 3) points at zero configuration, B (3, 17, 4, 4)).

    B holds exp(ξθ) = B[0] + cos θ · B[1] + sin θ · B[2] for every axis (eq. 3 with
    R = I + ω̂ sinθ + ω̂²(1 - cosθ) and t = (I - R) q), slot 16 the identity.
    """
    joints = body.joints_zero()
    q = np.array([joints[a.joint] for a in AXES])
    K2q = (_K2 @ q[..., None])[..., 0]
    Kq = (_K @ q[..., None])[..., 0]
    B = np.zeros((3, 17, 4, 4))
    B[0, :16, :3, :3] = np.eye(3) + _K2
    B[0, :16, :3, 3] = -K2q
    B[1, :16, :3, :3] = -_K2
    B[1, :16, :3, 3] = K2q
    B[2, :16, :3, :3] = _K
    B[2, :16, :3, 3] = -Kq
    B[0, :, 3, 3] = 1.0
    B[0, 16, :3, :3] = np.eye(3)
    return q, body.points_zero(), B


def joint_transforms(body: BodyModel, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns the cumulative transforms (R (17, 3, 3), t (17, 3)) in the torso frame.

    Slot k < 16 maps a point's zero-configuration torso coordinates to its current torso
    coordinates through the chain up to and including axis k, the product of exponentials
    ``exp(ξ_1 θ_1) ... exp(ξ_k θ_k)``: ``p = R[k] @ p0 + t[k]``; slot 16 is the identity.
    """
    topo = _topology()
    _, _, B = _body_constants(body)
    th = np.zeros(17)
    th[:16] = theta
    c = np.cos(th)[:, None, None]
    s = np.sin(th)[:, None, None]
    c[16] = 0.0
    T = B[0] + c * B[1] + s * B[2]
    chains = topo.chains
    G = T[chains[:, 0]]
    for j in range(1, chains.shape[1]):
        G = G @ T[chains[:, j]]
    return G[:, :3, :3], G[:, :3, 3]


def _forward(body: BodyModel, x: np.ndarray):
    x = np.asarray(x, dtype=float)
    topo = _topology()
    _, p0, _ = _body_constants(body)
    R, t = joint_transforms(body, x[ANGLES])
    last = topo.point_last
    p_torso = (R[last] @ p0[..., None])[..., 0] + t[last]                    # (23, 3)
    qn_norm = np.sqrt(x[Q] @ x[Q])
    qn = x[Q] / qn_norm
    Mq = QUAT_TENSOR @ qn                                                             # (3, 3, 4)
    R0 = Mq @ qn
    return p_torso @ R0.T + x[T], (R, t, p_torso, R0, Mq, qn, qn_norm)


def points(body: BodyModel, x: np.ndarray) -> np.ndarray:
    """Returns the (23, 3) world positions of POINT_NAMES for state x (quaternion normalised)."""
    return _forward(body, x)[0]


def points_and_jacobian(body: BodyModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (points (23, 3), J (69, 23)), J the exact derivative of points(...).ravel()."""
    p, (R, t, p_torso, R0, Mq, qn, qn_norm) = _forward(body, x)
    topo = _topology()
    J = np.zeros((len(POINT_NAMES), 3, N_STATE))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    # Quaternion columns: d(R(qn) p)/dqn = 2 (M qn) p, times the normalisation
    # d qn / d q = (I - qn qnᵀ) / |q|; (M qn) qn = R0, so the product is 2 (M qn - R0 qnᵀ) / |q|.
    dR = (2.0 / qn_norm) * (Mq - R0[:, :, None] * qn)                         # (3, 3, 4): a, b, j
    J[:, :, Q] = (p_torso @ dR.transpose(1, 0, 2).reshape(3, 12)).reshape(-1, 3, 4)
    # Angle columns: the axis moved by its proximal chain, ω' = R_par ω (a signed column of
    # R_par), through its joint's current position q'; dp_torso/dθ = ω' × (p_torso - q'),
    # rotated into the world by R0.
    w_cur = R[topo.pair_parent, :, topo.pair_col] * topo.pair_sign[:, None]
    q_cur = p_torso[topo.pair_joint]
    J[topo.pair_point, :, 7 + topo.pair_axis] = _cross(w_cur, p_torso[topo.pair_point] - q_cur) @ R0.T
    return p, J.reshape(3 * len(POINT_NAMES), N_STATE)


def fit_angles(body: BodyModel, x: np.ndarray, z: np.ndarray, point_idx: np.ndarray, angle_idx: np.ndarray,
               iterations: int, max_step: float = np.inf) -> np.ndarray:
    """Returns the state x (23,) with the entries ``angle_idx`` fitted by damped Gauss-Newton
    (``iterations`` steps, each clipped to +-max_step rad, the state clamped to its limits after
    each) to minimise the sum of |point - z|^2 over the points ``point_idx`` (z (23, 3) world, m);
    the other entries are kept."""
    point_idx, angle_idx = np.asarray(point_idx), np.asarray(angle_idx)
    rows = (point_idx[:, None] * 3 + np.arange(3)).ravel()
    damping = 1e-4 * np.eye(len(angle_idx))
    x = clamp_state(x)
    for _ in range(iterations):
        p, J = points_and_jacobian(body, x)
        r = (z[point_idx] - p[point_idx]).ravel()
        A = J[np.ix_(rows, angle_idx)]
        step = np.linalg.lstsq(A.T @ A + damping, A.T @ r, rcond=None)[0]
        x[angle_idx] += np.clip(step, -max_step, max_step)
        x = clamp_state(x)
    return x


def jacobian(body: BodyModel, x: np.ndarray) -> np.ndarray:
    """Returns J (69, 23) = d points(body, x).ravel() / dx, computed analytically."""
    return points_and_jacobian(body, x)[1]


def part_poses(body: BodyModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns each part's world pose (R (10, 3, 3), c (10, 3)): R maps the part's zero-
    configuration torso-frame axes to world axes, c is the part's centroid."""
    x = np.asarray(x, dtype=float)
    R, t = joint_transforms(body, x[ANGLES])
    R0 = quat_to_matrix(x[Q])
    _, p0, _ = _body_constants(body)
    centre_point = {p: POINT_INDEX["torso_c" if p == "torso" else f"{p}_c"] for p in PART_NAMES}
    Rs, cs = [], []
    for part in PART_NAMES:
        k = AXIS_INDEX[CHAINS[part][-1]] if CHAINS[part] else 16
        Rs.append(R0 @ R[k])
        cs.append(R0 @ (R[k] @ p0[centre_point[part]] + t[k]) + x[T])
    return np.array(Rs), np.array(cs)

