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

After each update the quaternion is renormalised (its covariance is carried through the
normalisation's Jacobian (I - q̂q̂ᵀ)/|q|, so the unobservable norm direction has no variance) and
the angles are clamped to their limits (paper section 2: an angle past its limit is set to the
limit). ``update(iterations=n)`` with n > 1 is the iterated EKF (Gauss-Newton relinearisation
about the current iterate); n = 1 is the plain EKF of the paper. The tracker's n is the
switch ``TrackerConfig.ekf_iterations`` (the iterated EKF is beyond the paper: profile ``paper``
1, ``full`` 2).
"""

from __future__ import annotations

import numpy as np

from .body import N_POINTS, N_STATE, Q, BodyModel, clamp_state
from .config import TrackerConfig
from .kinematics import points_and_jacobian


def ekf_params(config: TrackerConfig) -> dict:
    """Returns the EKF's keyword arguments (process model, noise stds) from a tracker config,
    where their defaults live."""
    return dict(process_model=config.process_model, q_pos_m=config.q_pos_m, q_quat=config.q_quat,
                q_angle_rad=config.q_angle_rad, r_point_m=config.r_point_m)

__all__ = ["EKF", "ekf_params"]


class EKF:
    """The tracker's Kalman filter: predict with the process model, update with measured points."""

    @classmethod
    def from_config(cls, x0: np.ndarray, P0: np.ndarray, config: TrackerConfig) -> "EKF":
        """Returns the filter at (x0, P0) with the config's process model and noise stds."""
        return cls(x0, P0, **ekf_params(config))

    def __init__(self, x0: np.ndarray, P0: np.ndarray, *, process_model: str, q_pos_m: float,
                 q_quat: float, q_angle_rad: float, r_point_m: float):
        if process_model not in ("random_walk", "constant_velocity"):
            raise ValueError(f"process_model must be random_walk or constant_velocity, got {process_model!r}")
        self.process_model = process_model
        self.q_diag = np.concatenate([np.full(3, q_pos_m ** 2), np.full(4, q_quat ** 2),
                                      np.full(N_STATE - 7, q_angle_rad ** 2)])
        self.r_point_m = float(r_point_m)
        n = N_STATE if process_model == "random_walk" else 2 * N_STATE
        self.xa = np.zeros(n)
        self.Pa = np.zeros((n, n))
        self.xa[:N_STATE] = clamp_state(x0)
        self.Pa[:N_STATE, :N_STATE] = P0
        if n > N_STATE:
            self.Pa[N_STATE:, N_STATE:] = np.diag(self.q_diag)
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
            self.Pa[N_STATE:, N_STATE:] = np.diag(self.q_diag)

    # -- the filter --------------------------------------------------------------------
    def transition(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns (F, Q) of one frame for the augmented state."""
        n = len(self.xa)
        if n == N_STATE:
            return np.eye(n), np.diag(self.q_diag)
        I = np.eye(N_STATE)
        F = np.block([[I, I], [np.zeros_like(I), I]])
        D = np.diag(self.q_diag)
        Q = np.block([[0.25 * D, 0.5 * D], [0.5 * D, D]])
        return F, Q

    def predict(self) -> np.ndarray:
        """Advances one frame; returns the predicted (23,) state (angles clamped)."""
        F, Q = self.transition()
        self.xa = F @ self.xa
        self.Pa = F @ self.Pa @ F.T + Q
        self._clamp()
        return self.x

    def update(self, body: BodyModel, z_points: np.ndarray, mask: np.ndarray,
               iterations: int = 1, r_scale: np.ndarray | None = None) -> np.ndarray:
        """Updates with measured points; returns the (23,) posterior state.

        z_points : (23, 3) world points, rows where ``mask`` (23,) bool is False are ignored.
        r_scale : optional (23,) factors on r (a point measured less reliably gets a larger r).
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
        for it in range(max(1, int(iterations))):
            p, J = points_and_jacobian(body, xi[:N_STATE])
            Hs = J[rows]
            H = np.zeros((len(rows), n))
            H[:, :N_STATE] = Hs
            # IEKF: innovation linearised about the iterate xi, prior kept at x_prior.
            innov = z - p.ravel()[rows] - H @ (x_prior - xi)
            PHt = P_prior @ H.T
            S = H @ PHt + np.diag(Rdiag)
            K = np.linalg.solve(S, PHt.T).T
            xi = x_prior + K @ innov
            if it == 0:
                self.last_nis = float(innov @ np.linalg.solve(S, innov))
                self.last_dof = len(rows)
        IKH = np.eye(n) - K @ H
        Pn = IKH @ P_prior @ IKH.T + (K * Rdiag) @ K.T          # Joseph form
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
            if len(self.xa) > N_STATE:
                self.xa[N_STATE + 3:N_STATE + 7] *= -1
                self.Pa[N_STATE + 3:N_STATE + 7, :] *= -1
                self.Pa[:, N_STATE + 3:N_STATE + 7] *= -1
