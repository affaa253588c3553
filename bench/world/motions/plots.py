"""Figures of a ground-truth sequence: the angles against frame number (as the paper's
Fig. 14) and a contact sheet of the body at several frames."""

from __future__ import annotations

import numpy as np

from bench.fileio import atomic_path
from bench.plotting import pyplot
from tracker.body import POINT_NAMES, angle_index

__all__ = ["plot_angles", "plot_poses", "SEGMENTS"]

#: point pairs drawn as limbs in the contact sheet
SEGMENTS = (("neck", "head_c"), ("l_shoulder", "r_shoulder"), ("l_hip", "r_hip"),
            ("l_shoulder", "l_hip"), ("r_shoulder", "r_hip"),
            ("l_shoulder", "l_elbow"), ("l_elbow", "l_hand"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_hand"),
            ("l_hip", "l_knee"), ("l_knee", "l_foot"), ("r_hip", "r_knee"), ("r_knee", "r_foot"))
_GROUPS = (("neck", ("neck_flex", "neck_lat")),
           ("shoulders", ("l_shoulder_flex", "l_shoulder_abd", "l_shoulder_rot",
                          "r_shoulder_flex", "r_shoulder_abd", "r_shoulder_rot")),
           ("elbows", ("l_elbow_flex", "r_elbow_flex")),
           ("hips", ("l_hip_flex", "l_hip_abd", "r_hip_flex", "r_hip_abd")),
           ("knees", ("l_knee_flex", "r_knee_flex")))


def plot_angles(seq, path) -> None:
    """Writes the 16 angles (degrees) against frame number, one panel per joint group."""
    plt = pyplot()
    fig, axes = plt.subplots(len(_GROUPS), 1, figsize=(10, 11), sharex=True)
    frames = np.arange(len(seq.times))
    for ax, (title, names) in zip(axes, _GROUPS):
        for n in names:
            ls = "-" if n.startswith(("l_", "neck_flex")) else "--"
            ax.plot(frames, np.degrees(seq.states[:, angle_index(n)]), ls, label=n, lw=1.3)
        if seq.acquisition_frames:
            ax.axvspan(0, seq.acquisition_frames - 0.5, color="0.9", zorder=0)
        ax.set_ylabel(f"{title} (deg)")
        ax.legend(fontsize=7, ncol=3, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("frame")
    axes[0].set_title(f"{seq.kind}: joint angles ({len(frames)} frames; grey = acquisition pose)")
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.05, top=0.96, hspace=0.1)     # fixed: tight_layout
    # would draw the figure once more, ~40 % of its time, in every run
    with atomic_path(path) as tmp:          # the run folder's files are written atomically
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def plot_poses(seq, path, n_panels: int = 10) -> None:
    """Writes a contact sheet: the body at n_panels frames, seen from its side and front."""
    plt = pyplot()
    n = len(seq.times)
    idx = np.unique(np.linspace(0, n - 1, min(n_panels, n)).round().astype(int))
    P = {name: seq.points[:, i] for i, name in enumerate(POINT_NAMES)}
    fig, axes = plt.subplots(2, len(idx), figsize=(1.7 * len(idx), 6.2), squeeze=False)
    names = [g.name for g in seq.humanoid.geoms]
    seat = names.index("seat") if "seat" in names else None
    for col, f in enumerate(idx):
        c = seq.states[f, :2]
        for row, (u_ax, label) in enumerate(((0, "x"), (1, "y"))):
            ax = axes[row, col]
            for a, b in SEGMENTS:
                side = a[0] if a[:2] in ("l_", "r_") and b[:2] == a[:2] else None
                color = {"l": "tab:blue", "r": "tab:red"}.get(side, "k")
                ax.plot([P[a][f, u_ax], P[b][f, u_ax]], [P[a][f, 2], P[b][f, 2]], color=color, lw=2.5,
                        solid_capstyle="round")
            head = seq.points[f, POINT_NAMES.index("head_c")]
            r = seq.subject.body.half("head")[0]
            ax.add_patch(plt.Circle((head[u_ax], head[2]), r, fill=False, color="k", lw=1.5))
            for side, color in (("l", "tab:blue"), ("r", "tab:red")):
                g = names.index(f"{side}_foot_extra")
                ax.plot(seq.geom_xpos[f, g, u_ax], seq.geom_xpos[f, g, 2], "s", color=color, ms=4)
            if seat is not None:
                sz = seq.humanoid.geoms[seat].size
                sx = seq.geom_xpos[f, seat]
                ax.add_patch(plt.Rectangle((sx[u_ax] - sz[u_ax], 0), 2 * sz[u_ax], 2 * sz[2],
                                           color="tab:brown", alpha=0.35 if seq.seat_visible else 0.12))
            ax.axhline(0.0, color="0.5", lw=1)
            ax.set_xlim(c[u_ax] - 1.0, c[u_ax] + 1.0)
            ax.set_ylim(-0.05, 2.15)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"frame {f}\n{seq.times[f]:.1f} s", fontsize=8)
            if col == 0:
                ax.set_ylabel(f"z over world {label}", fontsize=8)
    fig.suptitle(f"{seq.kind}: body at {len(idx)} frames (blue = left, red = right; "
                 "top: seen along world -y, bottom: along world +x)", fontsize=9)
    fig.subplots_adjust(left=0.03, right=0.99, bottom=0.01, top=0.88, wspace=0.05, hspace=0.05)   # fixed, as above
    with atomic_path(path) as tmp:          # the run folder's files are written atomically
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
