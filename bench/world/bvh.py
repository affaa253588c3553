"""BVH motion-capture clips: reader, forward kinematics, the recorded person's body, and
retargeting onto the bench's 16-axis model.

Reading: the HIERARCHY (ROOT / JOINT / End Site, OFFSET, CHANNELS in the order the file
lists them, so the CMU arms' Z X Y order is read as written) and the MOTION block. Euler
channels are intrinsic, applied in listed order (R = R_c1 · R_c2 · R_c3), degrees.

World: BVH files here are Y up in CMU units (``CMU_UNIT_M`` metres each, see
../shared/mocap/README.md). The bench is Z up in metres; the conversion is the proper
rotation (x, y, z)_bench = (z, x, y)_bvh (right-handed, left stays left).

Retargeting: the bench's points that both skeletons have (``SHARED_POINTS``: hips, knees,
ankles, shoulders, elbows, wrists, neck, head) are fitted per frame by least squares on
``tracker.kinematics`` (the same function the MuJoCo sites equal) with the joint limits as
bounds, warm-started from the previous frame. What the 16-axis model cannot follow and
therefore stays in the residual: the spine (CMU's lowerback / Chest / Chest2 bend the
trunk, the bench's torso is rigid), the clavicles (CMU shoulders move up and forward with
the arms), the fixed shoulder and hip placement of the model (d_shoulder, h_shoulder,
d_hip are the same for everyone), the wrists and fingers (the model ends at the wrist),
the toes and ankle rotations (the model's foot is rigid on the calf), and thigh rotation
about its own axis (the model has no hip rotation).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from bench.errors import InputError
from bench.world.humanoid import build_humanoid
from bench.world.subject import TABLE, subject_from_stature
from tracker.body import D_SHOULDER, N_STATE, POINT_NAMES, Q, angle_index, angle_limits
from tracker.kinematics import points, points_and_jacobian
from tracker.rotations import matrix_to_quat

__all__ = ["CMU_UNIT_M", "BvhJoint", "BvhClip", "read_bvh", "parse_bvh", "joint_positions",
           "SHARED_POINTS", "CMU_MAP", "clip_targets", "subject_from_clip", "retarget", "Retarget"]

#: one CMU unit in metres (1/0.45 inch)
CMU_UNIT_M = 0.0254 / 0.45
#: bench axes from BVH axes: p_bench = BVH_TO_BENCH @ p_bvh
BVH_TO_BENCH = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

_ROT = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass(frozen=True)
class BvhJoint:
    """One joint: name, parent index (-1 for the root), offset (3,) in file units, channel
    names in file order, and the column of its first channel in the motion table. End Sites
    are joints named '<parent>_end' with no channels."""

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    column: int


@dataclass(frozen=True)
class BvhClip:
    """A parsed clip: joints (parents before children), motion (F, C) values, frame time s."""

    joints: tuple[BvhJoint, ...]
    motion: np.ndarray
    frame_time: float
    source: str

    def index(self, name: str) -> int:
        """Returns the joint index of name; raises InputError listing the joints."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise InputError(f"BVH joint {name!r} is not in the clip; it has "
                         f"{', '.join(j.name for j in self.joints if not j.name.endswith('_end'))} ({self.source})")


def read_bvh(path) -> BvhClip:
    """Returns the clip of a BVH file; raises InputError for a missing or malformed file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise InputError(f"BVH file not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"expected a BVH file, got a directory: {path}") from None
    except UnicodeDecodeError:
        raise InputError(f"not a BVH file (not text): {path}") from None
    return parse_bvh(text, str(path))


#: longest frame time a clip may have (s): a clip sampled once a minute is no motion capture
MAX_FRAME_TIME_S = 60.0
#: largest magnitude of a channel value or an offset (degrees, or the clip's length unit: CMU
#: inches, other clips centimetres); beyond it a clip is damaged, and 1e308 overflows the kinematics
MAX_VALUE = 1e6


def parse_bvh(text: str, source: str = "<text>") -> BvhClip:
    """Returns the clip of BVH text (source names it in errors)."""
    def bad(msg):
        return InputError(f"malformed BVH: {msg} ({source})")

    head, sep, body = text.partition("MOTION")
    if not sep:
        raise bad("no MOTION section")
    tok = head.split()
    if not tok or tok[0] != "HIERARCHY":
        raise bad("expected HIERARCHY at the start")
    joints: list[BvhJoint] = []
    stack: list[int] = []
    column = 0
    i = 1
    pending: tuple[str, int] | None = None
    while i < len(tok):
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            if i + 1 >= len(tok):
                raise bad(f"{t} without a name")
            if t == "ROOT" and joints:
                raise bad("a second ROOT")
            pending = (tok[i + 1], stack[-1] if stack else -1)
            i += 2
        elif t == "End":
            if i + 1 >= len(tok) or tok[i + 1] != "Site" or not stack:
                raise bad("'End' must be 'End Site' inside a joint")
            pending = (joints[stack[-1]].name + "_end", stack[-1])
            i += 2
        elif t == "{":
            if pending is None:
                raise bad("'{' without a joint")
            name, parent = pending
            if i + 4 >= len(tok) or tok[i + 1] != "OFFSET":
                raise bad(f"joint {name} has no OFFSET")
            try:
                offset = np.array([float(v) for v in tok[i + 2:i + 5]])
            except ValueError:
                raise bad(f"joint {name}: OFFSET needs 3 numbers") from None
            if not np.all(np.abs(offset) <= MAX_VALUE):
                raise bad(f"joint {name}: OFFSET must be finite and within +-{MAX_VALUE:g}, got {offset.tolist()}")
            i += 5
            channels: tuple[str, ...] = ()
            if not name.endswith("_end") or (i < len(tok) and tok[i] == "CHANNELS"):
                if i >= len(tok) or tok[i] != "CHANNELS":
                    raise bad(f"joint {name} has no CHANNELS")
                try:
                    n = int(tok[i + 1])
                except (IndexError, ValueError):
                    raise bad(f"joint {name}: CHANNELS needs a count") from None
                channels = tuple(tok[i + 2:i + 2 + n])
                unknown = [c for c in channels if c not in _ROT and c not in _POS]
                if len(channels) != n or unknown:
                    raise bad(f"joint {name}: {n} channels expected, got {list(channels)}")
                i += 2 + n
            joints.append(BvhJoint(name, parent, offset, channels, column))
            column += len(channels)
            stack.append(len(joints) - 1)
            pending = None
        elif t == "}":
            if not stack:
                raise bad("unbalanced '}'")
            stack.pop()
            i += 1
        else:
            raise bad(f"unexpected {t!r} in HIERARCHY")
    if stack or not joints:
        raise bad("unbalanced braces or no joints")
    lines = body.strip().splitlines()
    try:
        n_frames = int(lines[0].split(":")[1])
        frame_time = float(lines[1].split(":")[1])
    except (IndexError, ValueError):
        raise bad("expected 'Frames: N' and 'Frame Time: T' after MOTION") from None
    rows = [ln for ln in lines[2:] if ln.strip()]
    if len(rows) < n_frames:
        raise bad(f"truncated: {n_frames} frames announced, {len(rows)} present")
    motion = np.empty((n_frames, column))
    for k, ln in enumerate(rows[:n_frames]):
        vals = ln.split()
        if len(vals) != column:
            raise bad(f"frame {k} has {len(vals)} values, the hierarchy has {column} channels")
        try:
            motion[k] = [float(v) for v in vals]
        except ValueError:
            raise bad(f"frame {k} has a value that is not a number") from None
    if not (0 < frame_time <= MAX_FRAME_TIME_S) or n_frames < 1:
        raise bad(f"Frames must be >= 1 and Frame Time in (0, {MAX_FRAME_TIME_S:g}] s, got {n_frames}, {frame_time}")
    big = ~(np.abs(motion) <= MAX_VALUE)          # NaN too
    if big.any():
        k, c = np.argwhere(big)[0]
        raise bad(f"frame {k} channel {c}: values must be finite and within +-{MAX_VALUE:g}, got {motion[k, c]!r}")
    return BvhClip(tuple(joints), motion, frame_time, source)


def _axis_rot(axis: int, deg: np.ndarray) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def joint_positions(clip: BvhClip, frames: np.ndarray | None = None) -> np.ndarray:
    """Returns (F, J, 3) world positions of every joint (End Sites included) in the bench's
    world: metres, Z up."""
    m = clip.motion if frames is None else clip.motion[frames]
    F = len(m)
    pos = np.zeros((F, len(clip.joints), 3))
    rot = np.zeros((F, len(clip.joints), 3, 3))
    for k, j in enumerate(clip.joints):
        R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        t = np.zeros((F, 3))
        for c, name in enumerate(j.channels):
            col = m[:, j.column + c]
            if name in _ROT:
                R = R @ _axis_rot(_ROT[name], col)
            else:
                t[:, _POS[name]] = col
        if j.parent < 0:
            pos[:, k] = j.offset + t
            rot[:, k] = R
        else:
            pos[:, k] = pos[:, j.parent] + np.einsum("fij,j->fi", rot[:, j.parent], j.offset)
            rot[:, k] = rot[:, j.parent] @ R
    return (pos @ BVH_TO_BENCH.T) * CMU_UNIT_M


#: the bench's points that a CMU skeleton also has
SHARED_POINTS = ("l_hip", "r_hip", "l_knee", "r_knee", "l_foot", "r_foot",
                 "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_hand", "r_hand", "neck", "head_c")
#: bench point -> CMU joint (cgspeed MotionBuilder-friendly skeleton); the bench's neck is
#: at chin level, CMU's Head joint; the head centre is CMU's head End Site
CMU_MAP = {"l_hip": "LeftHip", "r_hip": "RightHip", "l_knee": "LeftKnee", "r_knee": "RightKnee",
           "l_foot": "LeftAnkle", "r_foot": "RightAnkle", "l_shoulder": "LeftShoulder",
           "r_shoulder": "RightShoulder", "l_elbow": "LeftElbow", "r_elbow": "RightElbow",
           "l_hand": "LeftWrist", "r_hand": "RightWrist", "neck": "Head", "head_c": "Head_end"}


def clip_targets(clip: BvhClip, times: np.ndarray) -> np.ndarray:
    """Returns (N, 14, 3) SHARED_POINTS positions at clip times (s), linear between frames,
    held at the clip's ends."""
    idx = [clip.index(CMU_MAP[p]) for p in SHARED_POINTS]
    F = len(clip.motion)
    u = np.clip(np.asarray(times, float) / clip.frame_time, 0.0, F - 1)
    f0 = np.floor(u).astype(int)
    f1 = np.minimum(f0 + 1, F - 1)
    frames = np.unique(np.concatenate([f0, f1]))
    P = joint_positions(clip, frames)[:, idx]
    where = {f: k for k, f in enumerate(frames)}
    a = (u - f0)[:, None, None]
    return (1 - a) * P[[where[f] for f in f0]] + a * P[[where[f] for f in f1]]


def subject_from_clip(clip: BvhClip):
    """Returns the bench Subject with the recorded person's segment lengths (rest pose).

    Lengths: thigh, calf, upper arm, forearm from the bone offsets (left/right averaged);
    torso from the hip-joint line to the neck (CMU Head joint); head as twice the head End
    Site offset (the model's head centre is half a head above the neck). The torso width is
    set from the shoulder width through the model's fixed d_shoulder. Stature, for the
    widths and the parts the clip does not define (hands, feet), from the total.
    """
    P = joint_positions(BvhClip(clip.joints, np.zeros((1, clip.motion.shape[1])), clip.frame_time, clip.source))[0]
    at = lambda name: P[clip.index(name)]
    mean = lambda a, b: 0.5 * (a + b)
    d = lambda a, b: float(np.linalg.norm(at(a) - at(b)))
    lengths = {
        "thigh": mean(d("LeftHip", "LeftKnee"), d("RightHip", "RightKnee")),
        "calf": mean(d("LeftKnee", "LeftAnkle"), d("RightKnee", "RightAnkle")),
        "upper_arm": mean(d("LeftShoulder", "LeftElbow"), d("RightShoulder", "RightElbow")),
        "lower_arm": mean(d("LeftElbow", "LeftWrist"), d("RightElbow", "RightWrist")),
        "torso": float(at("Head")[2] - mean(at("LeftHip"), at("RightHip"))[2]),
        "head": 2.0 * d("Head", "Head_end"),
    }
    model_sum = lengths["thigh"] + lengths["calf"] + lengths["torso"] + lengths["head"]
    table_sum = TABLE["thigh_length"] + TABLE["calf_length"] + TABLE["torso_length"] + TABLE["head_length"]
    height = model_sum / table_sum
    half_shoulders = 0.5 * d("LeftShoulder", "RightShoulder")
    d_sh = D_SHOULDER
    factor = (half_shoulders / d_sh) / (TABLE["torso_half_width"] * height)
    return subject_from_stature(height, {"torso_half_width": factor}, lengths)


@dataclass(frozen=True)
class Retarget:
    """Retargeted states (N, 23) and the residuals (N, 14) in metres over SHARED_POINTS."""

    states: np.ndarray
    residuals: np.ndarray

    def summary(self) -> dict:
        """Returns the residual figures for checks.json (mm)."""
        r = self.residuals * 1000.0
        return {"retarget_mean_residual_mm": float(r.mean()), "retarget_max_residual_mm": float(r.max()),
                "retarget_p95_residual_mm": float(np.percentile(r, 95)),
                "retarget_point_mean_mm": {p: float(v) for p, v in zip(SHARED_POINTS, r.mean(0))}}


_IDX = np.array([POINT_NAMES.index(p) for p in SHARED_POINTS])
_ROWS = (3 * _IDX[:, None] + np.arange(3)).ravel()


def _initial_state(target: np.ndarray) -> np.ndarray:
    """Returns a state whose torso is placed and oriented from the hips and shoulders."""
    T = dict(zip(SHARED_POINTS, target))
    hips = 0.5 * (T["l_hip"] + T["r_hip"])
    shoulders = 0.5 * (T["l_shoulder"] + T["r_shoulder"])
    y = T["l_hip"] - T["r_hip"] + T["l_shoulder"] - T["r_shoulder"]
    z = shoulders - hips
    z /= np.linalg.norm(z)
    y -= z * (y @ z)
    y /= np.linalg.norm(y)
    R = np.stack([np.cross(y, z), y, z], 1)
    x = np.zeros(N_STATE)
    x[:3] = 0.5 * (hips + T["neck"])
    x[Q] = matrix_to_quat(R)
    x[angle_index("l_shoulder_abd")] = x[angle_index("r_shoulder_abd")] = np.radians(-70.0)        # shoulders abducted down (arms at the sides)
    return x


def _w(**terms) -> np.ndarray:
    """Returns a (23,) weight vector over POINT_NAMES: an affine combination of points."""
    v = np.zeros(len(POINT_NAMES))
    for name, c in terms.items():
        v[POINT_NAMES.index(name)] += c
    return v


@dataclass(frozen=True)
class _Flesh:
    """Pairs of (sample point, segment) whose distance retargeting keeps above the sum of
    the humanoid's radii there, all as affine combinations of the model's 23 points so their
    Jacobians follow from the kinematics' Jacobian.

    S (K, 23): sample points; A, B (K, 23): segment ends; r (K,): radius sum less
    ``FLESH_OVERLAP_M``.
    """

    S: np.ndarray
    A: np.ndarray
    B: np.ndarray
    r: np.ndarray


def _flesh(subject) -> _Flesh:
    """Returns the forearm/hand vs torso/thigh and leg vs leg pairs of a subject's humanoid."""
    h = build_humanoid(subject)
    size = {g.name: g.size for g in h.geoms}
    b = subject.body
    T0, T1, T2 = b.lam[0]
    ys, zs, yh = b.d_shoulder * T1, b.h_shoulder * T2, b.d_hip * T1
    up = _w(neck=1.0 / T2, torso_c=-1.0 / T2)            # the torso's z axis, unit
    lat = _w(l_shoulder=1.0 / (2 * ys), r_shoulder=-1.0 / (2 * ys))   # its y axis
    r_pe, r_sh = size["pelvis_extra"][0], size["shoulders_extra"][0]
    torso_segs = [
        # pelvis capsule: through the hip joints, raised half its radius
        (_w(l_hip=1.0) + 0.5 * r_pe * up, _w(r_hip=1.0) + 0.5 * r_pe * up, r_pe),
        # shoulder girdle capsule: between the shoulder joints, shortened by its radius
        (_w(l_shoulder=1.0) - (r_sh) * lat, _w(r_shoulder=1.0) + (r_sh) * lat, r_sh),
        # the torso ellipsoid, as a capsule along its axis with its width at half height
        (_w(torso_c=1.0) - 0.5 * T2 * up, _w(torso_c=1.0) + 0.5 * T2 * up, 0.87 * T1),
    ]
    la = size["l_lower_arm"][0]
    hand = size["l_hand_extra"]
    L_fore = b.length("l_lower_arm")
    hand_out = 0.45 * subject.hand_length_m
    r_th, r_ca = size["l_thigh"][0], size["l_calf"][0]
    S, A, B, R = [], [], [], []
    for s in "lr":
        e, m, w = (_w(**{f"{s}_elbow": 1.0}), _w(**{f"{s}_lower_arm_c": 1.0}), _w(**{f"{s}_hand": 1.0}))
        samples = [(e, la), (m, la), (w, la), (w + hand_out / L_fore * (w - e), float(np.mean(hand)))]
        for pt, rad in samples:
            for a, bb, r_seg in torso_segs:
                S.append(pt); A.append(a); B.append(bb); R.append(rad + r_seg)
            for leg in "lr":
                S.append(pt); A.append(_w(**{f"{leg}_hip": 1.0})); B.append(_w(**{f"{leg}_knee": 1.0}))
                R.append(rad + r_th)
        o = "r" if s == "l" else "l"
        for pt, rad in ((_w(**{f"{s}_knee": 1.0}), r_th), (_w(**{f"{s}_calf_c": 1.0}), r_ca),
                        (_w(**{f"{s}_foot": 1.0}), r_ca), (_w(**{f"{s}_thigh_c": 1.0}), r_th)):
            for a, bb, r_seg in ((f"{o}_hip", f"{o}_knee", r_th), (f"{o}_knee", f"{o}_foot", r_ca)):
                S.append(pt); A.append(_w(**{a: 1.0})); B.append(_w(**{bb: 1.0})); R.append(rad + r_seg)
    return _Flesh(np.array(S), np.array(A), np.array(B), np.array(R) - FLESH_OVERLAP_M)


#: overlap of flesh that retargeting tolerates, m (under ``checks.DEEP_PENETRATION_M``)
FLESH_OVERLAP_M = 0.008
_W_FLESH = 30.0


def _flesh_rows(fl: _Flesh, P: np.ndarray, J: np.ndarray | None = None):
    """Returns the penalty rows (K,) = _W_FLESH · max(0, r - distance), and their Jacobian
    (K, 23) when J (69, 23) is given."""
    p, a, b = fl.S @ P, fl.A @ P, fl.B @ P
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
    c = a + t[:, None] * ab
    diff = p - c
    dist = np.linalg.norm(diff, axis=1)
    rows = _W_FLESH * np.maximum(fl.r - dist, 0.0)
    if J is None:
        return rows
    u = diff / np.maximum(dist, 1e-12)[:, None]
    J3 = J.reshape(len(POINT_NAMES), 3, -1)
    Wd = fl.S - (1 - t)[:, None] * fl.A - t[:, None] * fl.B          # d(p - c) as point weights
    Jd = np.einsum("kp,pcn->kcn", Wd, J3)                              # (K, 3, 23)
    Jr = -_W_FLESH * np.einsum("kc,kcn->kn", u, Jd) * (rows > 0)[:, None]
    return rows, Jr


def retarget(body, targets: np.ndarray, subject=None) -> Retarget:
    """Returns the states fitting targets (N, 14, 3) (SHARED_POINTS, world m) frame by frame:
    bounded least squares on the model's kinematics, warm-started from the previous frame.

    With ``subject`` (whose body is ``body``), forearms and hands are also kept out of the
    humanoid's torso and thighs (penalty rows, ``FLESH_OVERLAP_M``), which a rigid-spine
    model otherwise pushes them into where the recorded arms hang close to the body.
    """
    lo_a, hi_a = angle_limits()
    lo = np.concatenate([np.full(7, -np.inf), lo_a])
    hi = np.concatenate([np.full(7, np.inf), hi_a])
    W_Q = 1.0                                        # weight of |q|² = 1 (metres per unit)
    fl = _flesh(subject) if subject is not None else None

    states = np.empty((len(targets), N_STATE))
    res = np.empty((len(targets), len(SHARED_POINTS)))
    x = None
    for k, tgt in enumerate(targets):
        flat = tgt.ravel()
        cache = {}

        def f(x):
            p, J = points_and_jacobian(body, x)
            cache["x"], cache["P"], cache["J"] = x.copy(), p, J
            r = [p.ravel()[_ROWS] - flat, [W_Q * (x[Q] @ x[Q] - 1.0)]]
            if fl is not None:
                r.append(_flesh_rows(fl, p))
            return np.concatenate(r)

        def jac(x):
            if "x" not in cache or not np.array_equal(cache["x"], x):
                f(x)
            J = cache["J"]
            Jq = np.zeros((1, N_STATE))
            Jq[0, Q] = 2.0 * W_Q * x[Q]
            rows = [J[_ROWS], Jq]
            if fl is not None:
                rows.append(_flesh_rows(fl, cache["P"], J)[1])
            return np.vstack(rows)

        x0 = _initial_state(tgt) if x is None else x
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(f, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                            max_nfev=200 if x is None else 40, xtol=1e-10, ftol=1e-10)
        x = sol.x.copy()
        x[Q] /= np.linalg.norm(x[Q])
        if x[Q.start] < 0:
            x[Q] *= -1
        states[k] = x
        p = points(body, x)[_IDX]
        res[k] = np.linalg.norm(p - tgt, axis=1)
    return Retarget(states, res)
