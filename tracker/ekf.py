"""The extended Kalman filter of the paper's section 2 (eq. 8) on the 23-parameter state.

Symbols
-------
x : (23,) state [t (3, m, world), q (4, w x y z), θ (16, rad)], as ``tracker.body.STATE_NAMES``
P : (23, 23) its covariance
z : (3k,) the k measured points (world, m), rows of ``tracker.body.POINT_NAMES`` in ``mask``
H : (3k, 23) the rows of ``tracker.kinematics.jacobian`` at the predicted state
R : (3k, 3k) = r² I, r = ``TrackerConfig.r_point_m``

Process models (the paper writes x_{k+1} = F x_k + u_k and is silent on F; both are offered,
chosen by ``TrackerConfig.process_model``):

* ``random_walk`` : F = I, Q = diag(q_pos², q_pos², q_pos², q_quat² ×4, q_angle² ×16) per frame.
* ``constant_velocity`` : the filter carries [x, v] (46,), F = [[I, I], [0, I]] per frame and the
  piecewise-constant white acceleration noise Q = [[¼, ½], [½, 1]] ⊗ diag(q²) (Bar-Shalom &
  Fortmann). Only the (23,) x and its (23, 23) block are reported.
* the torso's turning velocity (beyond the paper, switch ``torso_velocity``, with
  ``random_walk``): the torso's quaternion (4) carries a velocity as above, its position and
  the 16 angles random-walk. A subject walking a circle turns by several degrees a frame; the
  random walk lags behind the turn (on held-out walks about 7°, one shoulder 24-44 mm too far
  forward, the other as far back, the elbows bent to compensate). A velocity for every value
  overshoots the limbs' reversals (jumping, sitting), and one for the position too the
  jump's take-off and landing (a held-out jump 39 -> 83 mm MPJPE; 53 with the orientation's
  alone). The velocity is a first-order Gauss-Markov one (Singer): each frame it keeps the
  fraction ρ = ``torso_velocity_decay`` (0.7, a correlation time of about 3 frames), so a turn
  held for seconds is followed and a pitch that reverses within a jump is not carried past
  its reversal (with ρ = 1 two jumps of paper.toml lost a frame and reached 89 and 134 mm;
  ρ = 0.5 and 0.7 did about as well on two held-out sets, 0.7 kept more of the walks' gain).

After each update the quaternion is renormalised (its covariance is carried through the
normalisation's Jacobian (I - q̂q̂ᵀ)/|q|, so the unobservable norm direction has no variance) and
the angles are clamped to their limits (paper section 2: an angle past its limit is set to the
limit). ``update(iterations=n)`` with n > 1 is the iterated EKF (Gauss-Newton relinearisation
about the current iterate); n = 1 is the plain EKF of the paper. The tracker's n is the
switch ``TrackerConfig.ekf_iterations`` (the iterated EKF is beyond the paper: profile ``paper``
1, ``full`` 2).

Beyond the paper (switch ``TrackerConfig.ekf_converge``, ``update(converge=True)``): after those
iterations the iterated EKF goes on until its iterate has converged (no state value moved by
more than ``CONVERGED_STEP`` in the last iteration; at most ``MAX_ITERATIONS``). Two
Gauss-Newton steps are enough when the prediction is near the points; they are not when it is
far from them, which at 10 fps is a jump's take-off: the torso rises 0.2 m, the knees
straighten by 1 rad and the arms swing up by 2.5 rad between two frames. On a paper.toml jump
the points were measured within 5-50 mm of the truth and the second iterate still left the
torso 95 mm and a hand 720 mm off; the next frame, labeled from that state, then measured
the legs on the arms' voxels, and the torso turned over (110 deg) for the rest of the run
(MPJPE 124 mm; 27 mm iterated to convergence). The tracker's acquisition fit uses it too
(``tracker.tracker``).

The shoulders' axial rotation
-----------------------------
While an elbow is straight the arm's four points (upper_arm_c, elbow, lower_arm_c, hand) lie on
the axis of ``*_shoulder_rot``: its column of H is zero, and with a nearly straight elbow nearly
zero, so the random walk lets the twist's variance grow without bound and each frame's point
noise (the forearm's noise read as an azimuth about a barely bent elbow) moves it by a lot: it
wanders to its limits, and a wrong twist bends the elbow in a wrong plane.

* Per-angle process noise: q of the two twists is ``q_twist_scale`` · ``q_angle_rad`` (``q_angle``
  above is then the (16,) per-angle vector). The default scale is 1, the paper's one q. A third,
  tried with the prior below on held-out captures, made the twists worse (median error 21° and
  22° against 14° and 12° on two sets of ten runs of five motions; 21° against 12° on a CMU walk,
  whose twists are real, not 0): a twist gone wrong where the points barely see it (at its
  limit, the elbow straightened to fit the forearm, neither one's gradient moving the other)
  comes back only as fast as q lets its variance grow past the prior's.
* ``twist_prior`` (a switch, beyond the paper: profile ``full`` only): a weak prior, twist ~
  N(0, σ²) (0 the relaxed arm, the elbow bending forward; σ = ``twist_prior_deg``), applied as a
  pseudo-measurement after the points' update and only where the points leave the twist more
  uncertain than the prior: when the twist's posterior variance P_ii exceeds σ², it is measured
  as z = 0 (H = e_i) with the variance

      s² = σ² P_ii / (P_ii - σ²)          (so that the updated variance is exactly σ²)

  a linear Kalman update of the whole state (the angles correlated with the twist move with it),
  otherwise not at all. A twist the points determine (elbow bent: P_ii < σ²) is untouched, not
  pulled by any fraction; a twist they do not is held within about σ of 0, its mean relaxing
  toward 0 by (P_ii - σ²) / P_ii per update, q²/(σ² + q²) with no information at all. Each
  twist is a scalar update in turn (the second sees the first's covariance). The prior is not
  part of ``last_nis`` (the points' innovation only), and a frame with no measured point is not
  updated at all (nothing invented, as before).
"""

from __future__ import annotations

import numpy as np

from .body import ANGLES, N_ANGLES, N_POINTS, N_STATE, Q, BodyModel, angle_index, clamp_state
from .config import TrackerConfig
from .kinematics import points_and_jacobian

__all__ = ["EKF", "ekf_params", "TWIST_ANGLES", "CONVERGED_STEP", "MAX_ITERATIONS"]

#: ``update(converge=True)``: the iterated EKF has converged when no state value moved by more
#: than this in its last iteration (m for the position, unitless for the quaternion, rad for the
#: angles: a millimetre, a milliradian), and gives up after ``MAX_ITERATIONS``
CONVERGED_STEP = 1e-3
MAX_ITERATIONS = 10

#: the angles of ``q_twist_scale`` and ``twist_prior``: the shoulders' axial rotations
TWIST_ANGLES: tuple[str, ...] = ("l_shoulder_rot", "r_shoulder_rot")


def ekf_params(config: TrackerConfig) -> dict:
    """Returns the EKF's keyword arguments (process model, noise stds, angle prior) from a
    resolved tracker config, where their defaults live."""
    twist = np.array([angle_index(n) - ANGLES.start for n in TWIST_ANGLES])
    q_angle = np.full(N_ANGLES, config.q_angle_rad)
    q_angle[twist] *= config.q_twist_scale
    kw = dict(process_model=config.process_model, q_pos_m=config.q_pos_m, q_quat=config.q_quat,
              q_angle_rad=config.q_angle_rad if config.q_twist_scale == 1.0 else q_angle,
              r_point_m=config.r_point_m, torso_velocity=bool(config.torso_velocity),
              velocity_decay=config.torso_velocity_decay)
    if config.twist_prior:
        kw["angle_prior"] = (twist + ANGLES.start, np.zeros(len(twist)),
                             np.full(len(twist), np.radians(config.twist_prior_deg)))
    return kw


class EKF:
    """The tracker's Kalman filter: predict with the process model, update with measured points."""

    @classmethod
    def from_config(cls, x0: np.ndarray, P0: np.ndarray, config: TrackerConfig) -> "EKF":
        """Returns the filter at (x0, P0) with the config's process model and noise stds."""
        return cls(x0, P0, **ekf_params(config))

    def __init__(self, x0: np.ndarray, P0: np.ndarray, *, process_model: str, q_pos_m: float,
                 q_quat: float, q_angle_rad: float | np.ndarray, r_point_m: float,
                 angle_prior: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                 torso_velocity: bool = False, velocity_decay: float = 1.0):
        """q_angle_rad : one std for every angle, or (16,) per angle (ANGLE_NAMES order).
        angle_prior : optional (state indices (k,), means (k,), stds σ (k,), rad) of a weak prior
        on those angles, applied where the points leave them more uncertain than σ (module
        docstring); None: none (the paper). torso_velocity: with random_walk, the torso's
        quaternion carries a velocity, kept by the factor velocity_decay from one frame to the
        next (module docstring)."""
        self.velocity_decay = float(velocity_decay)
        if process_model not in ("random_walk", "constant_velocity"):
            raise ValueError(f"process_model must be random_walk or constant_velocity, got {process_model!r}")
        self.process_model = process_model
        self.q_diag = np.concatenate([np.full(3, q_pos_m ** 2), np.full(4, q_quat ** 2),
                                      np.broadcast_to(np.asarray(q_angle_rad, dtype=float), (N_ANGLES,)) ** 2])
        self.r_point_m = float(r_point_m)
        self.angle_prior = None
        if angle_prior is not None:
            idx, mean, sd = (np.atleast_1d(np.asarray(a)) for a in angle_prior)
            if not (idx.shape == mean.shape == sd.shape and np.all((idx >= ANGLES.start) & (idx < N_STATE))
                    and np.all(sd > 0)):
                raise ValueError(f"angle_prior must be (angle state indices, means, stds > 0) of one length, "
                                 f"got {idx}, {mean}, {sd}")
            self.angle_prior = (idx.astype(int), mean.astype(float), sd.astype(float))
        #: the state values that carry a velocity (appended after the 23, in this order)
        self.moving = (np.arange(N_STATE) if process_model == "constant_velocity"
                       else np.arange(Q.start, Q.stop) if torso_velocity else np.arange(0))
        n = N_STATE + len(self.moving)
        self.xa = np.zeros(n)
        self.Pa = np.zeros((n, n))
        self.reset(x0, P0)
        self.last_nis: float = float("nan")     # normalised innovation squared of the last update
        self.last_dof: int = 0

    # -- views -------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """Returns the (23,) state estimate."""
        return self.xa[:N_STATE].copy()

    @property
    def P(self) -> np.ndarray:
        """Returns the (23, 23) state covariance."""
        return self.Pa[:N_STATE, :N_STATE].copy()

    def reset(self, x: np.ndarray, P: np.ndarray) -> None:
        """Sets the state and covariance (velocities, if any, to zero with the process variance)."""
        self.xa[:] = 0.0
        self.Pa[:] = 0.0
        self.xa[:N_STATE] = clamp_state(x)
        self.Pa[:N_STATE, :N_STATE] = P
        if len(self.xa) > N_STATE:
            self.Pa[N_STATE:, N_STATE:] = np.diag(self.q_diag[self.moving])

    # -- the filter --------------------------------------------------------------------
    def transition(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns (F, Q) of one frame for the augmented state."""
        n = len(self.xa)
        if n == N_STATE:
            return np.eye(n), np.diag(self.q_diag)
        k = len(self.moving)
        F = np.eye(n)
        F[self.moving, N_STATE + np.arange(k)] = 1.0
        if self.process_model != "constant_velocity":
            F[N_STATE:, N_STATE:] *= self.velocity_decay
        d = self.q_diag.copy()
        d[self.moving] *= 0.25
        Qm = np.zeros((n, n))
        Qm[:N_STATE, :N_STATE] = np.diag(d)
        dv = self.q_diag[self.moving]
        Qm[self.moving, N_STATE + np.arange(k)] = 0.5 * dv
        Qm[N_STATE + np.arange(k), self.moving] = 0.5 * dv
        Qm[N_STATE:, N_STATE:] = np.diag(dv)
        return F, Qm

    def predict(self) -> np.ndarray:
        """Advances one frame; returns the predicted (23,) state (angles clamped)."""
        F, Q = self.transition()
        self.xa = F @ self.xa
        self.Pa = F @ self.Pa @ F.T + Q
        self._clamp()
        return self.x

    def update(self, body: BodyModel, z_points: np.ndarray, mask: np.ndarray,
               iterations: int = 1, r_scale: np.ndarray | None = None,
               converge: bool = False) -> np.ndarray:
        """Updates with measured points; returns the (23,) posterior state.

        z_points : (23, 3) world points, rows where ``mask`` (23,) bool is False are ignored.
        r_scale : optional (23,) factors on r (a point measured less reliably gets a larger r).
        converge : after ``iterations``, go on relinearising while an iteration still moves a
        state value by more than ``CONVERGED_STEP``, up to ``MAX_ITERATIONS`` (module docstring).
        """
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            self.last_nis, self.last_dof = float("nan"), 0
            return self.x
        rows = (np.flatnonzero(mask)[:, None] * 3 + np.arange(3)).ravel()
        z = np.asarray(z_points, dtype=float)[mask].ravel()
        r = np.full(N_POINTS, self.r_point_m) if r_scale is None else self.r_point_m * np.asarray(r_scale)
        Rdiag = np.repeat(r[mask] ** 2, 3)
        n = len(self.xa)
        x_prior = self.xa.copy()
        P_prior = self.Pa
        xi = x_prior.copy()
        it = 0
        while True:
            p, J = points_and_jacobian(body, xi[:N_STATE])
            Hs = J[rows]
            H = np.zeros((len(rows), n))
            H[:, :N_STATE] = Hs
            # IEKF: innovation linearised about the iterate xi, prior kept at x_prior.
            innov = z - p.ravel()[rows] - H @ (x_prior - xi)
            PHt = P_prior @ H.T
            S = H @ PHt + np.diag(Rdiag)
            K = np.linalg.solve(S, PHt.T).T
            x_next = x_prior + K @ innov
            step, xi = x_next - xi, x_next
            if it == 0:
                self.last_nis = float(innov @ np.linalg.solve(S, innov))
                self.last_dof = len(rows)
            it += 1
            if it >= max(1, int(iterations)) and (not converge or it >= MAX_ITERATIONS
                                                  or np.max(np.abs(step[:N_STATE])) <= CONVERGED_STEP):
                break
        IKH = np.eye(n) - K @ H
        Pn = IKH @ P_prior @ IKH.T + (K * Rdiag) @ K.T          # Joseph form
        if self.angle_prior is not None:
            xi, Pn = _angle_prior_update(xi, Pn, *self.angle_prior)
        # renormalise the quaternion and carry the covariance through the normalisation
        q = xi[Q]
        nq = np.linalg.norm(q)
        qh = q / nq
        G = np.eye(n)
        G[Q, Q] = (np.eye(4) - np.outer(qh, qh)) / nq
        Pn = G @ Pn @ G.T
        self.xa = xi
        self.Pa = 0.5 * (Pn + Pn.T)
        self._clamp()
        return self.x

    def _clamp(self) -> None:
        # clamp_state makes w >= 0; a sign flip of q must flip its covariance rows too
        flip = self.xa[3] < 0
        self.xa[:N_STATE] = clamp_state(self.xa[:N_STATE])
        if flip:
            self.Pa[Q, :] *= -1
            self.Pa[:, Q] *= -1
            qv = N_STATE + np.flatnonzero((self.moving >= Q.start) & (self.moving < Q.stop))
            self.xa[qv] *= -1
            self.Pa[qv, :] *= -1
            self.Pa[:, qv] *= -1


def _angle_prior_update(x: np.ndarray, P: np.ndarray, idx: np.ndarray, mean: np.ndarray,
                        sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (x, P) after the weak prior N(mean_j, sd_j²) on each angle x[idx_j] whose variance
    exceeds sd_j²: the scalar Kalman update with z = mean_j, H = e_i, R = s², s² = sd² P_ii /
    (P_ii - sd²), which leaves P_ii = sd² (module docstring); the angles in turn."""
    x, P = x.copy(), P.copy()
    for i, m, s in zip(idx, mean, sd):
        excess = P[i, i] - s * s
        if excess <= 0:
            continue
        k = P[:, i] * (excess / P[i, i] ** 2)             # P e_i / (P_ii + s²)
        x = x + k * (m - x[i])
        P = P - np.outer(k, P[i])
    return x, 0.5 * (P + P.T)
