"""The lost-track test's innovation criterion (``Tracker._is_lost``, switch ``lost_track``).

A frame whose normalised innovation per measured coordinate exceeds ``lost_nis_per_dof`` is lost
only when the measured points also stay off the *updated* model by more than their noise
(``r_point_m`` rms per coordinate): a prediction that lagged a fast motion gives a large
innovation that the update then explains (paper.toml: a jump's take-off at 29 per dof, its
points 0.56 r_point from the updated model on average, was declared lost), while points that no
pose fits stay off it. Checked on the tracker's own test, the residuals built independently
from the model's points.
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker import TrackerConfig
from tracker import anthropometry as anth
from tracker.body import N_POINTS, N_STATE, Q
from tracker.ekf import EKF
from tracker.kinematics import points as model_points
from tracker.labeling import FrameLabels
from tracker.tracker import MIN_MEASURED, Tracker


@pytest.fixture
def tracker():
    tr = Tracker(TrackerConfig())
    tr.body = anth.average_body()
    x = np.zeros(N_STATE)
    x[Q] = (1.0, 0.0, 0.0, 0.0)
    x[2] = 1.0
    tr.ekf = EKF(x, np.eye(N_STATE) * 1e-4, **tr._ekf_kwargs)
    tr.ekf.last_dof = 3 * N_POINTS
    return tr, x


def _labels(points: np.ndarray, measured: np.ndarray | None = None) -> FrameLabels:
    return FrameLabels(labels=np.zeros(0, np.int8), points=points,
                       measured=np.ones(N_POINTS, bool) if measured is None else measured, head_found=True)


def _nis(tr, per_dof: float) -> float:
    return per_dof * tr.ekf.last_dof


def test_a_large_innovation_the_update_explains_is_no_loss(tracker):
    tr, x = tracker
    r = tr.config.r_point_m
    rng = np.random.default_rng(1)
    pts = model_points(tr.body, x) + rng.normal(0.0, 0.5 * r, (N_POINTS, 3))
    assert not tr._is_lost(_labels(pts), 0.95, _nis(tr, 2 * tr.config.lost_nis_per_dof), x)


def test_a_large_innovation_with_the_points_off_the_updated_model_is_lost(tracker):
    tr, x = tracker
    r = tr.config.r_point_m
    rng = np.random.default_rng(2)
    pts = model_points(tr.body, x) + rng.normal(0.0, 2.0 * r, (N_POINTS, 3))
    assert tr._is_lost(_labels(pts), 0.95, _nis(tr, 2 * tr.config.lost_nis_per_dof), x)
    # the same points with an innovation under the bound: not lost (the bound decides first)
    assert not tr._is_lost(_labels(pts), 0.95, _nis(tr, 0.5 * tr.config.lost_nis_per_dof), x)


def test_too_few_points_or_voxels_explained_is_lost_whatever_the_innovation(tracker):
    tr, x = tracker
    pts = model_points(tr.body, x)
    few = np.zeros(N_POINTS, bool)
    few[:MIN_MEASURED - 1] = True
    assert tr._is_lost(_labels(pts, few), 0.95, 0.0, x)
    assert tr._is_lost(_labels(pts), 0.5 * tr.config.lost_explained_fraction, 0.0, x)
