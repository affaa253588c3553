"""A bent limb's middle joint from its voxels (switch ``bend_joint_lengths``,
``tracker.body_measures.bent_joint``).

The geometry is checked from 30° (``min_deg`` lowered); the tracker measures from
``BEND_JOINT_DEG``. The voxels of two capsules (an upper and a lower part, radii and lengths of a thigh and calf)
meeting at a known joint, bent by a known angle, with a foot-like block at the far end, voxelised
at 25 mm: the joint found from a labeling's guess 30 mm off along the upper axis (a 7 % wrong
model length) against the joint the capsules were built from; and, as the reason the joint's
neighbourhood is left out, the corner of one polyline fitted to every voxel, which the filled
inside of the bend pulls short.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from tracker.body_measures import BEND_JOINT_DEG, FOLD_DEG, bent_joint as _bent_joint

S = 0.025
L_UP, L_LOW, R_UP, R_LOW = 0.42, 0.40, 0.07, 0.05
HIP = np.array([0.0, 0.0, 1.0])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _limb(flex_deg: float):
    """Returns (voxel centres (N, 3), knee (3,), lower axis (3,)) of the bent limb."""
    down = np.array([0.0, 0.0, -1.0])
    knee = HIP + L_UP * down
    f = np.radians(flex_deg)
    a_low = np.array([-np.sin(f), 0.0, -np.cos(f)])          # the calf swings backward
    ankle = knee + L_LOW * a_low
    g = np.arange(-0.6, 0.6, S) + S / 2
    P = np.stack(np.meshgrid(g, g, np.arange(0.0, 1.2, S) + S / 2, indexing="ij"), -1).reshape(-1, 3)
    inside = (_segment_distance(P, HIP, knee) <= R_UP) | (_segment_distance(P, knee, ankle) <= R_LOW)
    foot = np.all(np.abs(P - (ankle + np.array([0.06, 0.0, 0.0]))) <= [0.12, 0.045, 0.04], axis=1)
    return P[inside | foot], knee, a_low


def _tilted(a: np.ndarray, deg: float = 10.0) -> np.ndarray:
    """Returns a (3,) in the x-z plane turned by deg toward the vertical: a labeling's lower axis
    fitted from a misplaced joint."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([c * a[0] - s * a[2], a[1], s * a[0] + c * a[2]])


def _polyline_corner(pts: np.ndarray, k0: np.ndarray, e0: np.ndarray) -> np.ndarray:
    def res(p):
        return np.minimum(_segment_distance(pts, HIP, p[:3]), _segment_distance(pts, p[:3], p[3:]))
    return least_squares(res, np.r_[k0, e0], loss="soft_l1", f_scale=S, x_scale=0.05).x[:3]


_FAR_FROM_START = pytest.mark.xfail(strict=True, reason="from a joint guess 30 mm past the knee at 60-90 deg, or "
                                    "short at 90 deg, the fixed point settles 20-34 mm short of the joint")


@pytest.mark.parametrize("flex,guess_off", [(30.0, -0.03), (30.0, 0.03), (45.0, -0.03), (45.0, 0.03),
                                            (60.0, -0.03), pytest.param(60.0, 0.03, marks=_FAR_FROM_START),
                                            pytest.param(90.0, -0.03, marks=_FAR_FROM_START),
                                            pytest.param(90.0, 0.03, marks=_FAR_FROM_START)])
def test_the_joint_is_where_the_two_middles_lines_meet(flex, guess_off):
    pts, knee, a_low = _limb(flex)
    guess = knee + np.array([0.0, 0.0, -guess_off])            # the labeling's joint, 30 mm off
    found = _bent_joint(pts, HIP, guess, _tilted(a_low), R_UP, R_LOW, L_LOW, S, min_deg=20.0)
    assert found is not None
    k, d2 = found
    # measured: 1-10 mm, growing with the bend (the thigh 0.2-2.4 % short)
    assert np.linalg.norm(k - knee) < 0.5 * S
    assert abs(np.linalg.norm(k - HIP) / L_UP - 1.0) < 0.03
    assert np.degrees(np.arccos(np.clip(d2 @ a_low, -1.0, 1.0))) < 5.0


@pytest.mark.parametrize("flex", [30.0, 45.0, 60.0, pytest.param(90.0, marks=_FAR_FROM_START)])
def test_one_polyline_through_every_voxel_misplaces_the_joint_more(flex):
    # the bend's inside is filled and the foot hangs off the end: the corner of a polyline
    # fitted to every voxel lies farther from the joint than the two middles' lines' meeting
    # (measured: 6-20 mm against 1-10 mm)
    pts, knee, a_low = _limb(flex)
    guess = knee + [0.0, 0.0, 0.03]
    corner = _polyline_corner(pts, guess, knee + L_LOW * a_low)
    k, _d2 = _bent_joint(pts, HIP, guess, _tilted(a_low), R_UP, R_LOW, L_LOW, S, min_deg=20.0)
    assert np.linalg.norm(k - knee) < np.linalg.norm(corner - knee)


@pytest.mark.parametrize("flex", [8.0, 30.0])
def test_no_joint_below_the_least_bend(flex):
    # two lines 30° apart meet where a voxel's error along either moves them most; the tracker
    # places a joint only from BEND_JOINT_DEG (40°) on
    assert flex < BEND_JOINT_DEG
    pts, knee, a_low = _limb(flex)
    assert _bent_joint(pts, HIP, knee, _tilted(a_low), R_UP, R_LOW, L_LOW, S) is None


@pytest.mark.parametrize("flex", [130.0, 150.0])
def test_no_joint_for_a_folded_limb(flex):
    # folded past FOLD_DEG the forearm lies along the upper arm, and each part's window holds
    # the other's voxels (at 130° the two lines are 50° apart and would meet; at 150° they are
    # also closer than the least angle)
    assert flex > FOLD_DEG
    pts, knee, a_low = _limb(flex)
    assert _bent_joint(pts, HIP, knee, _tilted(a_low), R_UP, R_LOW, L_LOW, S) is None
