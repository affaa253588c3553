"""The acquired torso width and the average torso it starts from (issue 12's "one shoulder
factor"; switches ``torso_width_run``, ``torso_width_fine``, ``torso_growth_bound``).

The average torso's half-width is the table's shoulder width through the model's own
``d_shoulder`` (``body.D_SHOULDER``). The acquisition grows the torso in whole voxels from a
start a quarter of that average, so without ``torso_width_fine`` the grown width follows the
average (the lattice of widths tried moves with the start); the width is measured across the
body (the longer of two runs) and the growth bounded by the hull's runs, so the acquired torso
does not follow the average's factor. Checked on voxels made directly from the humanoid's geoms
(no renderer) and on rendered first frames of subjects no shipped scenario uses.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.scenario import MotionConfig, Scenario, SubjectConfig, load_scenario
from bench.sensing.capture import Capture
from bench.sensing.geom_voxels import voxelize_geoms
from bench.world.sequence import generate_sequence
from tracker import TrackerConfig
from tracker import acquisition as A
from tracker import anthropometry as anth
from tracker.body import N_STATE, POINT_INDEX, Q
from tracker.grid import VoxelGrid
from tracker.kinematics import points as model_points
from tracker.rotations import quat_to_matrix
from tracker.voxels import VoxelSet

#: shoulder factors spanning the two the tracker had (the model's 1.36, the table's old 1.44)
FACTORS = (1.36, 1.40, 1.44)


def test_the_average_torso_puts_the_shoulders_the_tables_shoulder_width_apart():
    x = np.zeros(N_STATE)
    x[Q] = (1.0, 0.0, 0.0, 0.0)
    for H in (1.5, 1.8):
        body = anth.average_body(H)
        p = model_points(body, x)
        width = np.linalg.norm(p[POINT_INDEX["l_shoulder"]] - p[POINT_INDEX["r_shoulder"]])
        assert width == pytest.approx(0.259 * H, rel=1e-9)


@pytest.fixture(scope="module")
def walker_voxels():
    """{voxel size: VoxelSet} of a 1.85 m walker's first frame, and its true torso half-width."""
    seq = generate_sequence(Scenario(frames=1, fps=10.0, motion=MotionConfig(kind="walk"),
                                     subject=SubjectConfig(height_mm=1850.0)))
    c = seq.states[0, :3]
    bounds = np.array([c[0] - 1.2, c[1] - 1.2, -0.05]), np.array([c[0] + 1.2, c[1] + 1.2, 2.4])
    out = {}
    for s in (0.025, 0.03):
        grid, _ = voxelize_geoms(seq.humanoid.geoms, seq.geom_xpos[0], seq.geom_xmat[0], bounds, s)
        out[s] = VoxelSet(grid)
    return out, seq.subject.body.lam[0][1]


def _widths(vs, cfg, monkeypatch):
    """The acquired torso half-width (m) for each shoulder factor of the average torso."""
    out = []
    for f in FACTORS:
        monkeypatch.setattr(anth, "TORSO_HALF_FRACTION", (anth.TORSO_HALF_FRACTION[0], 0.259 / (2 * f)))
        head = A.find_head_part(vs, cfg.head_min_diameter_m, cfg.head_max_diameter_m, cfg)
        out.append(A.fit_torso(vs, head, cfg).lam[1])
    return np.array(out)


def test_the_fine_width_does_not_follow_the_average_torso(walker_voxels, monkeypatch):
    sets, true_w = walker_voxels
    fine, widen = TrackerConfig().resolved(), TrackerConfig(torso_width_fine=False).resolved()
    assert fine.torso_width_fine and fine.torso_width_run
    for s, vs in sets.items():
        w_fine = _widths(vs, fine, monkeypatch)
        w_widen = _widths(vs, widen, monkeypatch)
        # the widen-only width is the grown one, on the lattice of its start, more than half a
        # voxel wide (measured: 191-193 mm at 25 mm, 191-194 at 30 mm, against a true 175); the
        # fine one is the same for every average and within half a voxel of the truth (measured
        # 175 and 184 mm)
        assert np.ptp(w_fine) <= 0.002
        assert np.all(np.abs(w_fine - true_w) <= 0.5 * s)
        assert np.max(np.abs(w_widen - true_w)) > 0.5 * s
        assert np.all(np.abs(w_fine - true_w) <= np.abs(w_widen - true_w) + 1e-9)


def test_the_paper_profile_keeps_the_widen_only_width():
    assert TrackerConfig(profile="paper").resolved().torso_width_fine is False
    assert TrackerConfig(profile="full").resolved().torso_width_fine is True


#: first frames of subjects no shipped scenario uses, in the two motions whose first postures
#: (arms at the sides, bent over a seat) left the grown template round: motion kind, stature
#: (mm), seed
RENDERED = [(kind, H, seed) for kind in ("jump", "sit")
            for H, seed in ((1500.0, 31), (1600.0, 32), (1750.0, 33), (1830.0, 34))]


@pytest.fixture(scope="module")
def rendered_first_frames():
    """[(label, VoxelSet of the rendered hull, true torso half-dimensions, true lateral axis)]:
    the first frame as a run carves it (six cameras, 25 mm voxels, the hull's ghost volume)."""
    out = []
    for kind, H, seed in RENDERED:
        s = load_scenario("scenarios/walking.toml", ["frames=1", f"subject.height_mm={H}", "subject.variation=0.05",
                                                     f"seed={seed}", f'motion={{kind="{kind}"}}'])
        seq = generate_sequence(s)
        frame = next(iter(Capture(s, seq).frames()))
        lateral = quat_to_matrix(seq.states[0, Q])[:, 1]
        out.append((f"{kind} {H:.0f} mm seed {seed}", VoxelSet(frame.hull.grid), seq.subject.body.lam[0], lateral))
    return out


def test_the_torso_width_is_measured_across_the_body_not_through_it(rendered_first_frames):
    # the run of voxels along the template's u was the torso's depth whenever the grown
    # template's cross-section was round (its principal axes then arbitrary): 3 of these 8
    # frames, widths 18-30 mm off; along the longer of the two runs it is the width, within half
    # a voxel of the subject's (measured 2-6 mm)
    cfg = TrackerConfig().resolved()
    for label, vs, lam, lateral in rendered_first_frames:
        head = A.find_head_part(vs, cfg.head_min_diameter_m, cfg.head_max_diameter_m, cfg)
        torso = A.fit_torso(vs, head, cfg)
        assert abs(torso.template.u @ lateral) > 0.9, label
        assert abs(torso.lam[1] - lam[1]) <= 0.5 * vs.voxel_size, label


def test_the_width_runs_tell_width_from_depth_on_an_elliptic_cylinder():
    # an upright elliptic cylinder of half-width 0.16 m (y) and half-depth 0.10 m (x) voxelised
    # at 25 mm: started along either axis, _width_axes names y the width, and the runs are the
    # ellipse's half-axes to within the quarter-voxel sampling and the voxel lattice
    s = 0.025
    g = VoxelGrid.empty_like(np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 1.0]), s)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij"), axis=-1).reshape(-1, 3)
    c = g.centers(idx)
    inside = ((c[:, 0] / 0.10) ** 2 + (c[:, 1] / 0.16) ** 2 <= 1.0) & (c[:, 2] > 0.2) & (c[:, 2] < 0.8)
    g.occupancy[tuple(idx[inside].T)] = True
    vs = VoxelSet(g)
    centre, axis = np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, -1.0])
    for u in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        u_w, width, depth = A._width_axes(vs, centre, axis, u)
        assert abs(u_w[1]) == pytest.approx(1.0)
        assert width == pytest.approx(0.16, abs=0.5 * s) and depth == pytest.approx(0.10, abs=0.5 * s)
