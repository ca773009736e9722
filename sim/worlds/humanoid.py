"""A walking humanoid for the PyBullet world: PyBullet's DeepMimic skeleton played kinematically
from its motion-capture walk, dressed by :mod:`.clothing`.

The skeleton is ``pybullet_data/humanoid/humanoid.urdf`` (Y up, x forward, z to the body's
right; spherical chest, neck, hips, ankles and shoulders, revolute knees and elbows); its joint
offsets are read from that file and scaled to the person's height. The body is built with
``createMultiBody`` on that tree, with low-poly visual meshes of its own (elliptic lofts for
the torso and limbs, an ellipsoid head, box shoes; a few hundred triangles in all, since
TinyRenderer renders every perception frame twice on the CPU), textured from one atlas per
person. Every joint is a spherical joint (the knees and elbows turn about their z axis only).
Links have a small mass and inertia (PyBullet's solver turns zero-mass spherical links into
NaN) and no collision shapes: with ``collide`` the robot hits a static cylinder round the body
instead. So nothing in a physics step depends on the articulated pose, and it is written to
PyBullet (base pose, ``resetJointStatesMultiDof``) only when something looks: before every
render, or on :meth:`HumanoidBody.sync`; the pose written is the one for the current state.

The walk is ``pybullet_data/data/motions/humanoid3d_walk.txt`` (39 frames at 30 Hz; each frame
= duration, root position (3), root orientation (w, x, y, z), then the joints in the order of
:data:`LINKS`, quaternions as w, x, y, z, knees and elbows as one angle). Frames 19–37 are
frames 0–18 mirrored left for right and 0.619 m further on; frame 38 is not the mirror of frame
19 (the clip does not close), so the cycle used is frames 0–18 and their mirror image, closed
at 1.238 m (at the clip's scale) and 1.267 s; the clip jumps where its halves meet, which
:func:`_close_half_cycle` smooths away without moving the stance foot. Frames are interpolated
linearly (positions) and by slerp (rotations).

Playing it on a path (:meth:`HumanoidBody.advance`): the gait phase is the distance walked
divided by the cycle length, so a stance foot stays where it was put whatever the speed; the
root follows the path point plus the clip's own periodic sway (its forward drift, i.e. the
clip's progress, and its mean yaw removed), turned to the person's facing. When the person
stops the pose blends to an idle standing pose over :data:`BLEND_TIME` and back when they walk
on (the feet slide during a blend: there is no inverse kinematics).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pybullet_data

from stereotrack.sim.worlds import clothing as cl
from stereotrack.sim.worlds.bullet import p
from stereotrack.sim.worlds.meshes import MeshBuilder, cap, ellipsoid, loft

URDF = "humanoid/humanoid.urdf"
MOTION = "data/motions/humanoid3d_walk.txt"
# the joints in the motion file's order
MOCAP_ORDER = (
    "chest",
    "neck",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_shoulder",
    "right_elbow",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_shoulder",
    "left_elbow",
)
# the multibody's links: PyBullet's createMultiBody numbers links depth first (children in the
# order given), so the links are given in that order and keep their indices
LINKS = (
    "chest",
    "neck",
    "right_shoulder",
    "right_elbow",
    "left_shoulder",
    "left_elbow",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
)
ONE_DOF = {"right_knee", "right_elbow", "left_knee", "left_elbow"}  # about the link's z axis
MOCAP_SCALE = 0.25  # the clip's metres are the URDF's units × 0.25 (DeepMimic's loading scale)
SOLE = 0.2  # URDF units: the foot box's bottom below the ankle joint (box centre −0.09, half 0.11)
HEAD_TOP = 1.14  # URDF units above the neck joint: the top of the head mesh below
BLEND_TIME = 0.4  # s, walking ↔ standing
LINK_MASS = 1.0  # kg, see the module docstring (the pose is reset every step)
Q_UP = np.array([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)])  # Y-up → Z-up


# ---------------------------------------------------------------------- quaternions (x, y, z, w)
def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a⊗b of (…, 4) quaternions (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def qaxis(axis, angle) -> np.ndarray:
    """Quaternions of rotations by ``angle`` (…) about the unit ``axis`` (3,)."""
    half = 0.5 * np.asarray(angle, float)[..., None]
    return np.concatenate([np.sin(half) * np.asarray(axis, float), np.cos(half)], axis=-1)


def slerp(q0: np.ndarray, q1: np.ndarray, a) -> np.ndarray:
    """Spherical interpolation between (…, 4) unit quaternions, a ∈ [0, 1] (broadcast)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    a = np.asarray(a, float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0.0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-6
    w0 = np.where(small, 1.0 - a, np.sin((1.0 - a) * theta) / np.where(small, 1.0, s))
    w1 = np.where(small, a, np.sin(a * theta) / np.where(small, 1.0, s))
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (…, 3) vectors by (…, 4) quaternions."""
    qv = np.concatenate([np.asarray(v, float), np.zeros((*np.shape(v)[:-1], 1))], axis=-1)
    conj = np.asarray(q, float) * np.array([-1.0, -1.0, -1.0, 1.0])
    return qmul(qmul(q, qv), conj)[..., :3]


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading [rad] of the rotated x axis in the world's xy plane (Z up)."""
    fwd = qrotate(q, np.array([1.0, 0.0, 0.0]))
    return np.arctan2(fwd[..., 1], fwd[..., 0])


# ---------------------------------------------------------------------- the skeleton and the clip
@dataclass(frozen=True)
class Skeleton:
    """The DeepMimic tree in URDF units: per link of :data:`LINKS` its parent (−1 = the root,
    else an index into LINKS) and its joint's offset in the parent's frame."""

    parents: tuple[int, ...]
    offsets: np.ndarray  # (12, 3)

    @property
    def standing_height(self) -> float:
        """Sole to the top of the head [URDF units] in the zero pose."""
        o = dict(zip(LINKS, self.offsets, strict=True))
        legs = -(o["right_hip"][1] + o["right_knee"][1] + o["right_ankle"][1]) + SOLE
        return float(legs + o["chest"][1] + o["neck"][1] + HEAD_TOP)

    @property
    def root_height(self) -> float:
        """The root (hip joints) above the soles [URDF units] in the zero pose."""
        o = dict(zip(LINKS, self.offsets, strict=True))
        return float(-(o["right_hip"][1] + o["right_knee"][1] + o["right_ankle"][1]) + SOLE)


@cache
def skeleton() -> Skeleton:
    """Read the joint tree of :data:`URDF` (shipped with pybullet_data)."""
    path = Path(pybullet_data.getDataPath()) / URDF
    text = path.read_bytes().replace(b"\x00", b"").decode()
    joints = {}
    for j in ET.fromstring(text).iter("joint"):
        origin = j.find("origin")
        xyz = [float(v) for v in origin.get("xyz").split()] if origin is not None else [0, 0, 0]
        joints[j.get("name")] = (j.find("parent").get("link"), xyz)
    missing = [n for n in LINKS if n not in joints]
    if missing:
        raise RuntimeError(f"{path}: no joint(s) {', '.join(missing)}")
    parents = tuple(-1 if joints[n][0] == "root" else LINKS.index(joints[n][0]) for n in LINKS)
    return Skeleton(parents, np.array([joints[n][1] for n in LINKS], float))


@dataclass(frozen=True)
class Pose:
    """A body pose in the walker's frame (Z up, x = facing, origin on the floor under the path
    point): root position [m] and orientation, and each link's joint rotation (12, 4)."""

    root: np.ndarray
    root_q: np.ndarray
    joints: np.ndarray


def blend(a: Pose, b: Pose, w: float) -> Pose:
    """(1 − w)·a + w·b: positions linearly, rotations by slerp."""
    return Pose(
        (1.0 - w) * a.root + w * b.root,
        slerp(a.root_q, b.root_q, w),
        slerp(a.joints, b.joints, w),
    )


def qinv(q: np.ndarray) -> np.ndarray:
    """Inverse of (…, 4) unit quaternions."""
    return np.asarray(q, float) * np.array([-1.0, -1.0, -1.0, 1.0])


MIRROR = np.array([-1.0, -1.0, 1.0, 1.0])  # a rotation reflected in the mocap's x-y plane
SWAP = [
    LINKS.index(n.replace("right", "@").replace("left", "right").replace("@", "left"))
    for n in LINKS
]


def _mirror(q: np.ndarray) -> np.ndarray:
    """Reflect (…, 13, 4) channels (root, then LINKS) left for right."""
    return np.concatenate([q[..., :1, :], q[..., 1:, :][..., SWAP, :]], axis=-2) * MIRROR


def _close_half_cycle(h: np.ndarray) -> np.ndarray:
    """Make the half cycle ``h`` (19 frames × 13 channels: the root, then LINKS) run smoothly
    into its own mirror image, as the whole cycle (h, mirror(h)) requires.

    The clip jumps where it meets its mirror image (frame 18 to 19 = frame 0 mirrored: 29° at a
    shoulder, 10° at the landing hip, 7° at the root). Over the half cycle the right leg stands
    and the left one swings, so the correction goes where it cannot be seen as sliding:

    * self-mirrored channels (root, chest, neck) get a rotation growing linearly from none at
      frame 0 to the whole jump at frame 18;
    * the right leg is kept, except that its hip counter-rotates the root's correction so the
      thigh keeps its orientation: the stance foot stays put (up to the hip joint's own small
      displacement);
    * each left-side joint (the swing leg, the left arm) takes a rotation running linearly
      from what joins it to the mirrored right joint at frame 0 to what joins it to the
      mirrored right joint at frame 19; the right arm is kept.

    "Joins" means: the neighbour across the seam equals the channel's own last step
    extrapolated."""
    n = len(h) - 1
    a = np.arange(n + 1) / n
    out = h.copy()
    step = lambda x: qmul(qinv(x[n - 1]), x[n])  # noqa: E731  (the step into frame n)

    def ramp(channel, c0, c1):
        return qmul(
            h[:, channel],
            slerp(np.broadcast_to(c0, (n + 1, 4)), np.broadcast_to(c1, (n + 1, 4)), a),
        )

    ident = np.array([0.0, 0.0, 0.0, 1.0])
    for name in ("root", "chest", "neck"):
        j = 0 if name == "root" else 1 + LINKS.index(name)
        x = h[:, j]
        target = qmul(x[0] * MIRROR, qinv(step(x)))  # what frame n should be
        out[:, j] = ramp(j, ident, qmul(qinv(x[n]), target))
    hip = 1 + LINKS.index("right_hip")
    corr_root = qmul(qinv(h[:, 0]), out[:, 0])
    out[:, hip] = qmul(qinv(corr_root), h[:, hip])
    for name in LINKS:
        if not name.startswith("left"):
            continue
        j = 1 + LINKS.index(name)
        r = 1 + LINKS.index(name.replace("left", "right"))
        right = out[:, r]  # the right partner, as corrected (its hip) or kept
        first = qmul(right[n], step(right)) * MIRROR  # frame 0 follows the partner's frame n
        last = qmul(right[0] * MIRROR, qinv(step(h[:, j])))  # frame n leads into its frame 0
        out[:, j] = ramp(j, qmul(qinv(h[0, j]), first), qmul(qinv(h[n, j]), last))
    return out


@cache
def _clip() -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """The clip's cycle at its own scale: root positions (39, 3) and orientations (39, 4) in
    the mocap frame, joint quaternions (39, 12, 4) (x, y, z, w) in :data:`LINKS` order, cycle
    length [m], period [s]. Frame 38 is frame 0 one cycle on."""
    path = Path(pybullet_data.getDataPath()) / MOTION
    frames = np.asarray(json.loads(path.read_text())["Frames"], float)
    if frames.shape != (39, 44):
        raise RuntimeError(f"{path}: expected 39 frames of 44 numbers, got {frames.shape}")
    f = frames[:19]  # the half cycle; frames 19–37 are its mirror image
    half = frames[19, 1] - frames[0, 1]
    period = float(frames[:38, 0].sum())
    wxyz = lambda a: a[..., [1, 2, 3, 0]]  # noqa: E731
    joints, k = {}, 8
    z = np.array([0.0, 0.0, 1.0])
    for name in MOCAP_ORDER:
        if name in ONE_DOF:
            joints[name] = qaxis(z, f[:, k])
            k += 1
        else:
            joints[name] = wxyz(f[:, k : k + 4])
            k += 4
    h = np.concatenate([wxyz(f[:, None, 4:8]), np.stack([joints[n] for n in LINKS], axis=1)], 1)
    h = _close_half_cycle(h)
    q = np.concatenate([h, _mirror(h), h[:1]], axis=0)
    pos = f[:, 1:4]
    shift = np.array([half, 0.0, 0.0])
    pos = np.vstack([pos, pos * [1, 1, -1] + shift, pos[:1] + 2 * shift])
    return pos, q[:, 0], q[:, 1:], float(2 * half), period


def _foot_sole_heights(sk: Skeleton, root: np.ndarray, root_q: np.ndarray, jq: np.ndarray):
    """Lowest sole corner height of each foot per frame (URDF units × the clip's scale), by
    forward kinematics in the walker frame (rotations as given)."""
    corners = np.array([[x, -SOLE, z] for x in (-0.174, 0.534) for z in (-0.18, 0.18)])
    out = []
    for side in ("right", "left"):
        chain = (f"{side}_hip", f"{side}_knee", f"{side}_ankle")
        q, t = root_q, root
        for name in chain:
            i = LINKS.index(name)
            t = t + qrotate(q, sk.offsets[i] * MOCAP_SCALE)
            q = qmul(q, jq[:, i])
        pts = t[:, None, :] + qrotate(q[:, None, :], corners[None] * MOCAP_SCALE)
        out.append(pts[..., 2].min(axis=1))
    return np.stack(out, axis=1)


class WalkCycle:
    """The walk as a periodic function of the gait phase, scaled to a body whose URDF units are
    ``scale`` metres, in the walker frame (see :class:`Pose`)."""

    def __init__(self, scale: float) -> None:
        sk = skeleton()
        pos, rot, jq, length, period = _clip()
        k = scale / MOCAP_SCALE
        n = len(pos) - 1
        root_q = qmul(Q_UP, rot)  # mocap (Y up) → walker (Z up)
        yaw = yaw_of(root_q[:n])
        mean_yaw = math.atan2(np.sin(yaw).mean(), np.cos(yaw).mean())
        root_q = qmul(qaxis([0.0, 0.0, 1.0], -mean_yaw), root_q)
        progress = np.arange(n + 1) / n * length
        dev = pos - np.stack([progress, np.zeros(n + 1), np.zeros(n + 1)], axis=1)
        centre = dev[:n].mean(axis=0)
        # mocap (x, y up, z right) → walker (x, y left, z up); the clip's own progress removed
        root = np.stack([dev[:, 0] - centre[0], -(dev[:, 2] - centre[2]), pos[:, 1]], axis=1)
        ground = _foot_sole_heights(sk, root, root_q, jq).min()
        root[:, 2] -= ground
        self.scale, self.length, self.period = scale, length * k, period
        self._root, self._root_q, self._joints = root * k, root_q, jq
        self._n = n
        idle_joints = np.tile([0.0, 0.0, 0.0, 1.0], (len(LINKS), 1))
        for side, sign in (("right", 1.0), ("left", -1.0)):  # arms a little out, elbows bent
            idle_joints[LINKS.index(f"{side}_shoulder")] = qaxis([1.0, 0.0, 0.0], -sign * 0.12)
            idle_joints[LINKS.index(f"{side}_elbow")] = qaxis([0.0, 0.0, 1.0], 0.15)
        self.idle = Pose(np.array([0.0, 0.0, sk.root_height * scale]), Q_UP.copy(), idle_joints)

    def pose(self, phase: float) -> Pose:
        """The pose at gait phase ``phase`` (cycles; only the fraction matters)."""
        u = (phase % 1.0) * self._n
        i = min(int(u), self._n - 1)
        a = u - i
        return Pose(
            (1.0 - a) * self._root[i] + a * self._root[i + 1],
            slerp(self._root_q[i], self._root_q[i + 1], a),
            slerp(self._joints[i], self._joints[i + 1], a),
        )


@cache
def walk_cycle(scale: float) -> WalkCycle:
    """A shared :class:`WalkCycle` per scale."""
    return WalkCycle(scale)


# ---------------------------------------------------------------------- the body's meshes
SIDES = 10  # facets round the torso; limbs have 8


def _sub(rect, u0, v0, u1, v1):
    """A sub-rectangle of an atlas rectangle, in its own [0, 1]² coordinates, inset by half a
    texel so that nearest sampling never reads the neighbouring region."""
    r0, s0, r1, s1 = rect
    e = 0.5 / cl.ATLAS_SIZE
    return (
        r0 + (r1 - r0) * u0 + e,
        s0 + (s1 - s0) * v0 + e,
        r0 + (r1 - r0) * u1 - e,
        s0 + (s1 - s0) * v1 - e,
    )


def _tube(mb: MeshBuilder, rings, sides, rect, caps=(False, False), offsets=None) -> None:
    P, uv = loft(rings, sides, offsets)
    mb.grid(P, uv, uv_rect=rect)
    if caps[0]:
        cap(mb, P[0], False, rect)
    if caps[1]:
        cap(mb, P[-1], True, rect)


def body_meshes(scale: float, build: float, sleeves: str, sk: Skeleton) -> list[MeshBuilder]:
    """The visual meshes [base, *LINKS] in each link's frame [m], for a body whose URDF units
    are ``scale`` m and whose girth is ``build`` × the default."""
    b = build

    def ring(y, hx, hz):
        return (y * scale, hx * b * scale, hz * b * scale)

    o = dict(zip(LINKS, sk.offsets, strict=True))
    chest_y = o["chest"][1]
    hem = 0.45  # root frame: where the shirt ends over the trousers
    shirt_v = lambda y: (y - hem) * scale / cl.SHIRT_HEIGHT  # noqa: E731  (torso height → v)
    meshes = []
    # base: the pelvis, trousers below the hem, shirt above it
    pelvis = MeshBuilder()
    _tube(
        pelvis,
        [ring(-0.42, 0.34, 0.48), ring(0.0, 0.42, 0.62), ring(hem, 0.40, 0.58)],
        SIDES,
        _sub(cl.TROUSERS, 0, 0.6, 1, 1),
        caps=(True, False),
    )
    _tube(
        pelvis,
        [ring(hem, 0.40, 0.58), ring(chest_y + 0.05, 0.36, 0.52)],
        SIDES,
        _sub(cl.SHIRT, 0, 0, 1, shirt_v(chest_y + 0.05)),
    )
    meshes.append(pelvis)
    # chest link: waist to the neck's base
    chest = MeshBuilder()
    top = 1.2
    rings = [
        ring(0.05, 0.36, 0.52),
        ring(0.4, 0.40, 0.56),
        ring(0.75, 0.44, 0.62),
        ring(1.0, 0.40, 0.64),
        ring(1.12, 0.28, 0.50),
        ring(top, 0.18, 0.22),
    ]
    _tube(
        chest,
        rings,
        SIDES,
        _sub(cl.SHIRT, 0, shirt_v(chest_y + 0.05), 1, min(1.0, shirt_v(chest_y + top))),
        caps=(False, True),
    )
    meshes.append(chest)
    # neck link: the neck and the head (hair on the crown and the back, the face at the front)
    neck = MeshBuilder()
    _tube(neck, [ring(0.0, 0.17, 0.15), ring(0.45, 0.16, 0.14)], 8, _sub(cl.SKIN, 0, 0, 1, 1))
    P, n, uv = ellipsoid(
        (0.03 * scale, 0.72 * scale, 0.0), (0.38 * scale, 0.42 * scale, 0.32 * scale), 10, 7
    )
    face, hair = _sub(cl.FACE, 0, 0, 1, 1), _sub(cl.HAIR, 0, 0, 1, 1)

    def head_region(i, j):
        v = (i + 0.5) / 7
        u = (j + 0.5) / 10  # 0 = back, 0.5 = front
        front = abs(u - 0.5) < 0.2
        if v > 0.78 or (v > 0.62 and not front) or (abs(u - 0.5) > 0.32 and v > 0.3):
            return hair
        return face

    neck.grid(P, uv, normals=n, region=head_region)
    meshes.append(neck)
    # legs: thigh, shin (trousers), foot (shoe)
    thigh_rect, shin_rect = _sub(cl.TROUSERS, 0, 0.3, 0.5, 0.6), _sub(cl.TROUSERS, 0, 0, 0.5, 0.3)
    knee_y, ankle_y = o["right_knee"][1], o["right_ankle"][1]
    arm_rect = lambda v0, v1: _sub(cl.SHIRT, 0.02, v0, 0.32, v1)  # noqa: E731
    elbow_y = o["right_elbow"][1]
    for name in LINKS[2:]:
        mb = MeshBuilder()
        if name.endswith("hip"):
            rings = [
                ring(knee_y, 0.16, 0.15),
                ring(0.55 * knee_y, 0.23, 0.22),
                ring(0.15 * knee_y, 0.27, 0.26),
                ring(0.1, 0.25, 0.25),
            ]
            _tube(mb, rings, 8, thigh_rect)
        elif name.endswith("knee"):
            rings = [
                ring(ankle_y, 0.11, 0.10),
                ring(0.6 * ankle_y, 0.16, 0.14),
                ring(0.25 * ankle_y, 0.19, 0.17),
                ring(0.08, 0.17, 0.16),
            ]
            _tube(mb, rings, 8, shin_rect)
        elif name.endswith("ankle"):
            mb.box(
                np.array([0.18, 0.5 * (0.05 - SOLE), 0.0]) * scale,
                np.array([0.354, 0.5 * (0.05 + SOLE), 0.15 * b]) * scale,
                _sub(cl.SHOES, 0, 0, 1, 1),
                faces="xXYzZ",
            )
        elif name.endswith("shoulder"):
            rings = [
                ring(elbow_y, 0.12, 0.12),
                ring(0.5 * elbow_y, 0.145, 0.145),
                ring(0.05, 0.17, 0.17),
            ]
            _tube(mb, rings, 8, arm_rect(0.45, 0.93), caps=(False, True))
        elif name.endswith("elbow"):
            wrist = -1.036
            rings = [
                ring(wrist, 0.085, 0.10),
                ring(0.35 * wrist, 0.115, 0.125),
                ring(0.05, 0.12, 0.12),
            ]
            rect = arm_rect(0.0, 0.45) if sleeves == "long" else _sub(cl.SKIN, 0, 0, 1, 1)
            _tube(mb, rings, 8, rect)
            Ph, nh, uvh = ellipsoid(
                (0.0, (wrist - 0.22) * scale, 0.0), (0.07 * scale, 0.24 * scale, 0.12 * scale), 6, 4
            )
            mb.grid(Ph, uvh, normals=nh, uv_rect=_sub(cl.SKIN, 0, 0, 1, 1))
        meshes.append(mb)
    return meshes


# ---------------------------------------------------------------------- the PyBullet body
class HumanoidBody:
    """One humanoid in a PyBullet client: ``height`` [m], girth ``build``, dressed in
    ``clothing`` (its atlas is written into ``texture_dir``). With ``collide`` a static
    vertical cylinder of radius ``collision_radius`` [m] around the body (a separate body,
    moved with it) is what the robot can hit; the limbs themselves never collide.

    :meth:`place` puts it on the floor at a path point, facing ``yaw``, at the gait phase of
    the distance it has walked."""

    def __init__(
        self,
        client: int,
        height: float,
        build: float,
        clothing: cl.Clothing,
        texture_dir: Path,
        name: str,
        collide: bool = False,
        collision_radius: float = 0.22,
    ) -> None:
        self.client = c = client
        self.clothing, self.height, self.build = clothing, height, build
        sk = skeleton()
        self.scale = height / sk.standing_height
        self.cycle = walk_cycle(self.scale)
        meshes = body_meshes(self.scale, build, clothing.sleeves, sk)
        self.triangles = sum(m.triangles for m in meshes)
        vis = [p.createVisualShape(p.GEOM_MESH, physicsClientId=c, **m.arrays()) for m in meshes]
        n = len(LINKS)
        self.body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=vis[0],
            basePosition=[0.0, 0.0, 0.0],
            linkMasses=[LINK_MASS] * n,
            linkCollisionShapeIndices=[-1] * n,
            linkVisualShapeIndices=vis[1:],
            linkPositions=(sk.offsets * self.scale).tolist(),
            linkOrientations=[[0, 0, 0, 1]] * n,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=[par + 1 for par in sk.parents],
            linkJointTypes=[p.JOINT_SPHERICAL] * n,
            linkJointAxis=[[0, 0, 1]] * n,
            physicsClientId=c,
        )
        for j in range(n):
            info = p.getJointInfo(self.body, j, physicsClientId=c)
            if not np.allclose(info[14], sk.offsets[j] * self.scale, atol=1e-6):
                raise RuntimeError(f"humanoid: PyBullet reordered the links (link {j})")
            p.changeDynamics(
                self.body,
                j,
                localInertiaDiagonal=[0.01] * 3,
                linearDamping=0.0,
                angularDamping=0.0,
                physicsClientId=c,
            )
        atlas = Path(texture_dir) / f"{name}.png"
        cl.write_atlas(clothing, atlas)
        self.texture = p.loadTexture(str(atlas), physicsClientId=c)
        for link in range(-1, n):
            p.changeVisualShape(
                self.body,
                link,
                textureUniqueId=self.texture,
                rgbaColor=[1, 1, 1, 1],
                physicsClientId=c,
            )
        self.collider = None
        self.collision_radius = collision_radius * build
        self._height = height
        if collide:
            col = p.createCollisionShape(
                p.GEOM_CYLINDER, radius=self.collision_radius, height=height, physicsClientId=c
            )
            self.collider = p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=col,
                baseVisualShapeIndex=-1,
                basePosition=[0.0, 0.0, 0.5 * height],
                physicsClientId=c,
            )
            # a body without a visual shape is drawn from its collision shape: hide it
            p.changeVisualShape(self.collider, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
        self._joints = list(range(n))
        self.walking = 1.0  # the blend weight: 1 walking, 0 standing
        self.pose: Pose | None = None
        self._state = (0.0, 0.0, 0.0, 0.0)
        self._dirty = True

    def advance(
        self, x: float, y: float, yaw: float, walked: float, moving: bool, dt: float
    ) -> None:
        """The person's state after a physics step of ``dt`` [s]: at path point (x, y) [m],
        facing ``yaw`` [rad], ``walked`` [m] so far; ``moving`` blends towards walking,
        otherwise towards standing. Moves the collider now; the articulated pose, which
        nothing in the physics step depends on (it has no collision shapes), is written to
        PyBullet by :meth:`sync`, before anything looks at it."""
        step = dt / BLEND_TIME
        self.walking = min(1.0, self.walking + step) if moving else max(0.0, self.walking - step)
        self._state = (x, y, yaw, walked)
        self._dirty = True
        if self.collider is not None:
            p.resetBasePositionAndOrientation(
                self.collider, [x, y, 0.5 * self._height], [0, 0, 0, 1], physicsClientId=self.client
            )

    def sync(self) -> None:
        """Write the pose of the last :meth:`advance` to PyBullet (if it changed)."""
        if not self._dirty:
            return
        self._dirty = False
        x, y, yaw, walked = self._state
        w = self.walking * self.walking * (3.0 - 2.0 * self.walking)  # smoothstep
        cyc = self.cycle
        if w >= 1.0:
            pose = cyc.pose(walked / cyc.length)
        elif w <= 0.0:
            pose = cyc.idle
        else:
            pose = blend(cyc.idle, cyc.pose(walked / cyc.length), w)
        self.pose = pose
        qz = np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])
        cy, sy = math.cos(yaw), math.sin(yaw)
        rx, ry, rz = pose.root
        c = self.client
        p.resetBasePositionAndOrientation(
            self.body,
            [x + cy * rx - sy * ry, y + sy * rx + cy * ry, rz],
            qmul(qz, pose.root_q).tolist(),
            physicsClientId=c,
        )
        p.resetJointStatesMultiDof(self.body, self._joints, pose.joints.tolist(), physicsClientId=c)

    def place(self, x: float, y: float, yaw: float, walked: float, moving: bool, dt: float) -> None:
        """:meth:`advance` and :meth:`sync` in one."""
        self.advance(x, y, yaw, walked, moving, dt)
        self.sync()
