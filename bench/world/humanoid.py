"""The MuJoCo humanoid of a subject, built with ``mujoco.MjSpec`` from the subject's dimensions.

It is built by the bench's own code from ``bench.world.subject.Subject``, not by converting the
tracker's kinematics, so that each checks the other: its sites must equal
``tracker.kinematics.points`` for every state.

Structure (bodies, proximal first; every body frame is aligned with the torso frame at
zero configuration, so hinge axes are the table's ω): ``torso`` (free joint ``root`` at
the torso centroid) > ``head`` (neck_flex, neck_lat at the neck), ``<s>_upper_arm``
(<s>_shoulder_abd, _flex, _rot at the shoulder) > ``<s>_lower_arm`` (<s>_elbow_flex),
``<s>_thigh`` (<s>_hip_flex, _abd at the hip) > ``<s>_calf`` (<s>_knee_flex). Hinges in
one body are listed in composition order (MuJoCo applies the first as the proximal one).

Geoms: the 10 parts as the person's flesh (torso ellipsoid, head ellipsoid, limb
capsules that overlap at the joints), plus what the tracker does not model:
``shoulders_extra`` and ``pelvis_extra`` (capsules across the shoulder girdle and the
pelvis, part torso), ``neck_extra`` (part torso), ``<s>_hand_extra`` (part
<s>_lower_arm), ``<s>_foot_extra`` (box, part <s>_calf), optional ``seat`` (box, part
"seat"), and the floor plane ``floor`` at z = 0 (not listed in ``Humanoid.geoms``).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bench.world.subject import Subject
from tracker.body import ANGLE_NAMES, ANGLES, AXES, PART_NAMES, POINT_NAMES, Q, T

__all__ = ["GeomInfo", "Seat", "Humanoid", "build_humanoid"]


@dataclass(frozen=True)
class GeomInfo:
    """One rendered shape: MuJoCo name, the body part it belongs to, type and MuJoCo size.

    Sizes follow MuJoCo: sphere (r, -, -), capsule (r, half-length of the cylinder, -)
    along local z, ellipsoid and box (three half-sizes).
    """

    name: str
    part: str
    type: str
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Seat:
    """A box seat: top surface at height_m, centred at (x, y), half sizes in metres."""

    height_m: float
    x: float = 0.0
    y: float = 0.0
    half_x: float = 0.22
    half_y: float = 0.25


_TYPES = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
          int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid", int(mujoco.mjtGeom.mjGEOM_BOX): "box"}


class Humanoid:
    """A compiled humanoid with named access to its state, sites and geoms."""

    def __init__(self, spec: mujoco.MjSpec, subject: Subject, geom_parts: dict[str, str]):
        self.spec = spec
        self.subject = subject
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._site_ids = np.array([m.site(n).id for n in POINT_NAMES])
        self._qpos_adr = np.array([m.jnt_qposadr[m.joint(n).id] for n in ANGLE_NAMES])
        self._root_adr = m.jnt_qposadr[m.joint("root").id]
        names = list(geom_parts)
        self._geom_ids = np.array([m.geom(n).id for n in names])
        self.geoms = tuple(
            GeomInfo(n, geom_parts[n], _TYPES[int(m.geom_type[g])], tuple(float(v) for v in m.geom_size[g]))
            for n, g in zip(names, self._geom_ids))

    def qpos_of(self, x: np.ndarray) -> np.ndarray:
        """Returns MuJoCo's qpos for state x (23,) (quaternion normalised)."""
        qpos = np.zeros(self.model.nq)
        a = self._root_adr
        qpos[a:a + 3] = x[T]
        qpos[a + 3:a + 7] = np.asarray(x[Q]) / np.linalg.norm(x[Q])
        qpos[self._qpos_adr] = x[ANGLES]
        return qpos

    def set_state(self, x: np.ndarray) -> None:
        """Sets qpos from state x and runs mj_kinematics."""
        self.data.qpos[:] = self.qpos_of(np.asarray(x, dtype=float))
        mujoco.mj_kinematics(self.model, self.data)

    def site_positions(self) -> np.ndarray:
        """Returns the (23, 3) world positions of the sites, in POINT_NAMES order."""
        return self.data.site_xpos[self._site_ids].copy()

    def geom_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns (xpos (G, 3), xmat (G, 3, 3)) of ``self.geoms``, world frame."""
        g = self._geom_ids
        return self.data.geom_xpos[g].copy(), self.data.geom_xmat[g].reshape(-1, 3, 3).copy()

    def to_xml(self) -> str:
        """Returns the model as MJCF text."""
        return self.spec.to_xml()


def build_humanoid(subject: Subject, seat: Seat | None = None) -> Humanoid:
    """Returns the humanoid of a subject (and a seat, when given)."""
    b = subject.body
    lam = {p: b.half(p) for p in PART_NAMES}
    T0, T1, T2 = lam["torso"]
    spec = mujoco.MjSpec()
    spec.modelname = "voxbench_humanoid"
    spec.compiler.degree = False
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1], rgba=[0.8, 0.8, 0.8, 1])
    parts: dict[str, str] = {}
    axes = {a.name: a for a in AXES}

    def geom(body, name, part, **kw):
        body.add_geom(name=name, contype=1, conaffinity=1, **kw)
        parts[name] = part

    def hinges(body, names):
        for n in names:
            a = axes[n]
            body.add_joint(name=n, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(map(float, a.omega)),
                           pos=[0, 0, 0], range=list(np.radians(a.range_deg)), limited=mujoco.mjtLimited.mjLIMITED_TRUE)

    ys, zs, yh = b.d_shoulder * T1, b.h_shoulder * T2, b.d_hip * T1
    torso = world.add_body(name="torso", pos=[0, 0, subject.standing_tz()])
    torso.add_freejoint(name="root")
    geom(torso, "torso", "torso", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[T0, T1, T2])
    r_sh = 0.8 * T0
    geom(torso, "shoulders_extra", "torso", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r_sh, 0, 0],
         fromto=[0, -(ys - r_sh), zs, 0, ys - r_sh, zs])
    r_pe = 0.95 * T0
    geom(torso, "pelvis_extra", "torso", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r_pe, 0, 0],
         fromto=[0, -yh, -T2 + 0.5 * r_pe, 0, yh, -T2 + 0.5 * r_pe])
    rn = subject.neck_radius_m
    geom(torso, "neck_extra", "torso", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[rn, 0, 0],
         fromto=[0, 0, zs, 0, 0, T2 - rn * 0.5])
    for name, pos in (("torso_c", (0, 0, 0)), ("neck", (0, 0, T2)), ("l_shoulder", (0, ys, zs)),
                      ("r_shoulder", (0, -ys, zs)), ("l_hip", (0, yh, -T2)), ("r_hip", (0, -yh, -T2))):
        torso.add_site(name=name, pos=list(pos))

    head = torso.add_body(name="head", pos=[0, 0, T2])
    hinges(head, ["neck_flex", "neck_lat"])
    Hr, _, H2 = lam["head"]
    geom(head, "head", "head", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[Hr, Hr, H2], pos=[0, 0, H2])
    head.add_site(name="head_c", pos=[0, 0, H2])

    for s, sign in (("l", 1.0), ("r", -1.0)):
        ua = lam[f"{s}_upper_arm"]
        la = lam[f"{s}_lower_arm"]
        upper = torso.add_body(name=f"{s}_upper_arm", pos=[0, sign * ys, zs])
        hinges(upper, [f"{s}_shoulder_abd", f"{s}_shoulder_flex", f"{s}_shoulder_rot"])
        L = 2 * ua[2]
        geom(upper, f"{s}_upper_arm", f"{s}_upper_arm", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
             size=[ua[0], 0, 0], fromto=[0, 0, 0, 0, sign * L, 0])
        upper.add_site(name=f"{s}_upper_arm_c", pos=[0, sign * L / 2, 0])
        lower = upper.add_body(name=f"{s}_lower_arm", pos=[0, sign * L, 0])
        hinges(lower, [f"{s}_elbow_flex"])
        Ll = 2 * la[2]
        geom(lower, f"{s}_lower_arm", f"{s}_lower_arm", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
             size=[la[0], 0, 0], fromto=[0, 0, 0, 0, sign * Ll, 0])
        hl = subject.hand_length_m
        geom(lower, f"{s}_hand_extra", f"{s}_lower_arm", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
             size=[0.45 * la[0] + 1e-4, hl / 2, 1.1 * la[0]], pos=[0, sign * (Ll + 0.45 * hl), 0])
        lower.add_site(name=f"{s}_elbow", pos=[0, 0, 0])
        lower.add_site(name=f"{s}_lower_arm_c", pos=[0, sign * Ll / 2, 0])
        lower.add_site(name=f"{s}_hand", pos=[0, sign * Ll, 0])

        th = lam[f"{s}_thigh"]
        ca = lam[f"{s}_calf"]
        thigh = torso.add_body(name=f"{s}_thigh", pos=[0, sign * yh, -T2])
        hinges(thigh, [f"{s}_hip_flex", f"{s}_hip_abd"])
        Lt = 2 * th[2]
        geom(thigh, f"{s}_thigh", f"{s}_thigh", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
             size=[th[0], 0, 0], fromto=[0, 0, 0, 0, 0, -Lt])
        thigh.add_site(name=f"{s}_thigh_c", pos=[0, 0, -Lt / 2])
        calf = thigh.add_body(name=f"{s}_calf", pos=[0, 0, -Lt])
        hinges(calf, [f"{s}_knee_flex"])
        Lc = 2 * ca[2]
        geom(calf, f"{s}_calf", f"{s}_calf", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
             size=[ca[0], 0, 0], fromto=[0, 0, 0, 0, 0, -Lc])
        fl, ah = subject.foot_length_m, subject.ankle_height_m
        # heel a quarter of the foot length behind the ankle, sole at the ankle height below it
        geom(calf, f"{s}_foot_extra", f"{s}_calf", type=mujoco.mjtGeom.mjGEOM_BOX,
             size=[fl / 2, 0.9 * ca[0], ah / 2], pos=[fl / 4, 0, -Lc - ah / 2])
        calf.add_site(name=f"{s}_knee", pos=[0, 0, 0])
        calf.add_site(name=f"{s}_calf_c", pos=[0, 0, -Lc / 2])
        calf.add_site(name=f"{s}_foot", pos=[0, 0, -Lc])

    if seat is not None:
        world.add_geom(name="seat", type=mujoco.mjtGeom.mjGEOM_BOX, contype=0, conaffinity=0,
                       size=[seat.half_x, seat.half_y, seat.height_m / 2],
                       pos=[seat.x, seat.y, seat.height_m / 2], rgba=[0.5, 0.35, 0.2, 1])
        parts["seat"] = "seat"
    return Humanoid(spec, subject, parts)
