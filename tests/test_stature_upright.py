"""The stature corrected to standing straight (switch ``stature_upright``,
``acquisition.upright_stature``).

The acquisition pose has the legs apart, which lowers the head; the network takes the stature for
the upright one. The correction is the fitted legs' own geometry: per leg, its straight length
less its hip-to-ankle extent along the torso's up, the smaller of the two. Cross-checked twice:
on the tracker's model in a known pose against plane trigonometry, and on the humanoid's exact
voxels (MuJoCo geoms, no renderer) of the acquisition pose with the hips abducted 0° and 20°,
against the humanoid's true legs (measured when the switch was made: at 20° the correction was
41.5 / 64.2 mm against the legs' 44.8 / 56.4 mm on 1.55 / 1.95 m subjects; at 0° 0.1 / 0.7 mm).

The humanoid, which has no ankle joint, tilts its feet with its legs onto their inner edges; that
raises its ankles, so its head comes down less than its legs' geometry says (at 12° about 12 mm
against 18 on a 1.75 m subject) and on its captures the corrected stature is that much long.
A person keeps the feet flat; the correction is for them (``acquisition`` module docstring).
"""

from __future__ import annotations

import numpy as np
import pytest

import bench.world.motions.acquisition as acquisition_motion
from bench.scenario import MotionConfig, Scenario, SubjectConfig
from bench.sensing.geom_voxels import voxelize_geoms
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker import acquisition as A
from tracker.body import N_STATE, Q, T, angle_index
from tracker.ekf import ekf_params
from tracker.voxels import VoxelSet

VOXEL = 0.025


def _model_pose(body, abd_deg: tuple[float, float], knee_deg: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[T] = (0.3, -0.2, 1.1)
    x[Q] = (1.0, 0.0, 0.0, 0.0)
    for side, a, k in zip("lr", abd_deg, knee_deg):
        x[angle_index(f"{side}_hip_abd")] = np.radians(a)
        x[angle_index(f"{side}_knee_flex")] = np.radians(k)
    return x


def test_on_the_model_the_correction_is_the_legs_trigonometry(fig11_subjects):
    body = fig11_subjects[1].body
    L = body.length("l_thigh") + body.length("l_calf")
    up = np.array([0.0, 0.0, 1.0])
    for th in (0.0, 12.0, 30.0):
        got = A.upright_stature(body, _model_pose(body, (th, th)), up, 1.7) - 1.7
        assert got == pytest.approx(L * (1.0 - np.cos(np.radians(th))), abs=1e-9)
    # the leg reaching lower (straight, abducted 10°) sets the extent, not the bent one
    bent = A.upright_stature(body, _model_pose(body, (10.0, 10.0), (0.0, 60.0)), up, 1.7) - 1.7
    assert bent == pytest.approx(L * (1.0 - np.cos(np.radians(10.0))), abs=1e-9)


def _acquisition_statures(height_mm: float, abd_deg: float, monkeypatch) -> tuple[float, float, float]:
    """Returns (stature without, with the switch, the true legs' L(1 - cos θ)) (m) of the
    humanoid's exact voxels in the acquisition pose with both hips abducted abd_deg."""
    monkeypatch.setitem(acquisition_motion.ACQUISITION_ANGLES_DEG, "l_hip_abd", abd_deg)
    monkeypatch.setitem(acquisition_motion.ACQUISITION_ANGLES_DEG, "r_hip_abd", abd_deg)
    seq = generate_sequence(Scenario(frames=1, fps=10.0, motion=MotionConfig(kind="walk"),
                                     subject=SubjectConfig(height_mm=height_mm)))
    c = seq.states[0, :3]
    bounds = np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.3])
    grid, _ = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[0], seq.geom_xmat[0], bounds, VOXEL)
    vs = VoxelSet(grid)
    out = []
    for on in (False, True):
        cfg = TrackerConfig(stature_upright=on).resolved()
        acq = A.acquire(vs, head_min_diameter=cfg.head_min_diameter_m, head_max_diameter=cfg.head_max_diameter_m,
                        ekf_kwargs=ekf_params(cfg), switches=cfg)
        out.append(acq.stature_m)
    b = seq.subject.body
    return out[0], out[1], (b.length("l_thigh") + b.length("l_calf")) * (1.0 - np.cos(np.radians(abd_deg)))


@pytest.mark.slow
@pytest.mark.parametrize("height_mm", [1550.0, 1950.0])
def test_on_the_humanoid_the_correction_follows_its_legs(height_mm, monkeypatch):
    straight, straight_with, _ = _acquisition_statures(height_mm, 0.0, monkeypatch)
    assert 0.0 <= straight_with - straight <= 0.1 * VOXEL     # straight legs: (next to) nothing added
    without, with_, legs = _acquisition_statures(height_mm, 20.0, monkeypatch)
    assert without <= straight - 0.9 * VOXEL, "the premise: the hull shows the head lowered (25-39 mm)"
    assert abs((with_ - without) - legs) <= 0.4 * VOXEL       # the legs' 45-56 mm, within 10 mm
