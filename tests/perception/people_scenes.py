"""Rendered test scenes for person detection: DeepMimic humanoids in clothing, furniture, a
textured floor, seen by the project's stereo rig (PyBullet, TinyRenderer).

The humanoid is ``pybullet_data/humanoid/humanoid.urdf`` (Y-up, metres ×4 of a person), loaded
with a global scaling that makes it ``height`` tall, turned Z-up, posed standing or mid-stride,
its feet put on the floor. Its ground-truth centre is its root joint's vertical axis (the
pelvis), on the floor. Clothing: a textured shirt, trousers, shoes and skin, each a woven or
patterned texture of a realistic colour, generated from the scene's generator.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pybullet_data

from stereotrack.sim.worlds.camera import StereoFrame, StereoRig
from stereotrack.sim.worlds.render import render_stereo

HUMANOID_URDF = "humanoid/humanoid.urdf"
HUMANOID_UNITS_TALL = 6.476  # the URDF's height, sole to crown (its Z-up AABB), unscaled
WHEEL_RADIUS = 0.05  # the base frame's height over the floor [m]

# link groups of the DeepMimic humanoid (link indices = joint indices)
SHIRT = ("chest", "right_shoulder", "right_elbow", "left_shoulder", "left_elbow")
TROUSERS = ("root", "right_hip", "right_knee", "left_hip", "left_knee")
SHOES = ("right_ankle", "left_ankle")
SKIN = ("neck", "right_wrist", "left_wrist")

# (hue [deg], saturation 0–1, value 0–1, pattern): realistic clothing, deliberately not one hue
SHIRTS = (
    (220.0, 0.55, 0.35, "weave"),  # navy
    (0.0, 0.0, 0.85, "stripes"),  # white, grey pinstripes
    (5.0, 0.70, 0.60, "checks"),  # red plaid
    (95.0, 0.35, 0.45, "weave"),  # olive
    (0.0, 0.0, 0.50, "melange"),  # grey marl
    (45.0, 0.55, 0.80, "stripes"),  # mustard
)
TROUSERS_COLOURS = (
    (215.0, 0.55, 0.45, "twill"),  # denim
    (38.0, 0.35, 0.65, "twill"),  # khaki
    (0.0, 0.0, 0.20, "weave"),  # black
    (25.0, 0.45, 0.30, "twill"),  # brown
)
SHOE_COLOURS = (
    (0.0, 0.0, 0.12, "melange"),
    (25.0, 0.5, 0.25, "melange"),
    (0.0, 0.0, 0.9, "melange"),
)
SKIN_TONES = ((25.0, 0.35, 0.85, "skin"), (22.0, 0.45, 0.6, "skin"), (20.0, 0.55, 0.35, "skin"))


def smooth_noise(rng: np.random.Generator, size: int, sigma: float) -> np.ndarray:
    """Gaussian noise blurred to a feature size of ``sigma`` texels, unit standard deviation
    (float32, size×size)."""
    n = cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0), sigma,
                         borderType=cv2.BORDER_REFLECT)  # fmt: skip
    return n / max(float(n.std()), 1e-6)


def cloth_texture(
    rng: np.random.Generator, hsv: tuple[float, float, float, str], size: int = 256
) -> np.ndarray:
    """A BGR uint8 fabric texture: the colour's value modulated by a fine weave and a coarse
    mottling of smooth noise, and the pattern (stripes, checks, twill diagonals, melange).

    Smooth (band-limited) on purpose: TinyRenderer point-samples textures, so hard texel
    edges are drawn at whole pixels in both views and lock the disparity to whole pixels
    (measured up to 0.3 px on a fronto-parallel board), and texels finer than a pixel alias
    differently in the two views. A real sensor integrates over its pixel and has neither."""
    hue, sat, val, pattern = hsv
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    fine, coarse = smooth_noise(rng, size, 1.5), smooth_noise(rng, size, 8.0)
    v = 1.0 + 0.16 * fine + 0.08 * coarse
    if pattern == "stripes":
        v *= 1.0 - 0.15 * (1.0 + np.sin(2 * math.pi * xx / 24.0))
    elif pattern == "checks":
        v *= 1.0 - 0.12 * (2.0 + np.sin(2 * math.pi * xx / 48.0) + np.sin(2 * math.pi * yy / 48.0))
    elif pattern == "twill":
        v *= 1.0 + 0.1 * np.sin(2 * math.pi * (xx + yy) / 12.0)
    elif pattern == "melange":
        v = 1.0 + 0.25 * fine + 0.08 * coarse
    elif pattern == "skin":
        v = 1.0 + 0.06 * fine + 0.05 * coarse
    h = np.full((size, size), hue / 2.0, np.float32)
    s = np.clip(255.0 * sat * (1.0 + 0.1 * coarse), 0, 255)
    value = np.clip(255.0 * val * v, 0, 255)
    return cv2.cvtColor(np.dstack([h, s, value]).astype(np.uint8), cv2.COLOR_HSV2BGR)


def surface_texture(rng: np.random.Generator, kind: str, size: int = 256) -> np.ndarray:
    """BGR uint8 textures of room surfaces (smooth, see :func:`cloth_texture`): ``floor`` (a
    speckled grey-beige), ``wood`` (grain), ``plaster`` (a painted wall: nearly uniform, faint
    mottling), ``wallpaper`` (a printed pattern)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    fine, coarse = smooth_noise(rng, size, 1.5), smooth_noise(rng, size, 10.0)
    if kind == "floor":
        h, s, v = 30.0, 0.12, 0.5 + 0.12 * fine + 0.08 * coarse
    elif kind == "wood":
        grain = np.sin(2 * math.pi * (xx / 9.0 + 0.5 * coarse))
        h, s, v = 28.0, 0.55, 0.4 + 0.08 * grain + 0.05 * fine
    elif kind == "plaster":
        h, s, v = 40.0, 0.06, 0.86 + 0.004 * coarse
    elif kind == "wallpaper":
        motif = np.sin(2 * math.pi * xx / 20.0) * np.sin(2 * math.pi * yy / 20.0)
        h, s, v = 140.0, 0.25, 0.6 + 0.12 * motif + 0.05 * fine
    else:
        raise ValueError(f"kind: unknown surface {kind!r}")
    hsv = np.dstack([np.full((size, size), h / 2.0), np.full((size, size), 255.0 * s),
                     255.0 * np.clip(v, 0, 1)])  # fmt: skip
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2BGR)


@dataclass(frozen=True)
class Person:
    """A humanoid to place: centre (x, y) on the floor [m], facing [rad], height [m], gait
    phase [rad] (None: standing still), stride amplitude [rad] of the hips."""

    x: float
    y: float
    facing: float = math.pi
    height: float = 1.7
    phase: float | None = None
    stride: float = 0.45


@dataclass(frozen=True)
class Furniture:
    """A piece of furniture: ``kind`` table / chair / wall / doorpost / cabinet, centre (x, y)
    [m], yaw [rad], ``surface`` texture, ``size`` overrides the kind's default (w, d, h)."""

    kind: str
    x: float
    y: float
    yaw: float = 0.0
    surface: str = "wood"
    size: tuple[float, float, float] | None = None


DEFAULT_SIZES = {
    "table": (1.2, 0.8, 0.75),
    "chair": (0.45, 0.45, 0.9),
    "wall": (3.0, 0.1, 2.5),
    "doorpost": (0.1, 0.12, 2.1),
    "cabinet": (0.8, 0.45, 1.1),
}


@dataclass
class Scene:
    """A PyBullet scene (``p.DIRECT``) with a robot-mounted stereo rig at the origin looking
    along +x. ``render()`` returns the frame and the per-person left-image masks.

    ``supersample`` = s > 1 renders the rig at s times its size and area-averages the images
    down (a camera integrating over its pixel's area): TinyRenderer samples each pixel at one
    point, and on its images sub-pixel disparity is off by up to ~0.1–0.3 px in a way that
    depends on the range (texels drawn at whole pixels, or aliased). ``K`` is then the
    down-sampled images' camera matrix."""

    rng: np.random.Generator
    rig: StereoRig = field(default_factory=StereoRig)
    supersample: int = 1
    client: int = -1
    people: list[tuple[Person, int]] = field(default_factory=list)
    furniture: list[tuple[Furniture, list[int]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._tmp = Path(tempfile.mkdtemp(prefix="people-scene-"))
        self._n_tex = 0
        self.out_rig = self.rig
        if self.supersample > 1:
            s = self.supersample
            self.rig = dataclasses.replace(
                self.rig, width=s * self.rig.width, height=s * self.rig.height
            )
        self.client = p.connect(p.DIRECT)
        c = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        self.floor = p.loadURDF("plane.urdf", physicsClientId=c)
        p.changeVisualShape(
            self.floor, -1, textureUniqueId=self._texture(surface_texture(self.rng, "floor", 512)),
            rgbaColor=[1, 1, 1, 1], physicsClientId=c,
        )  # fmt: skip

    def _texture(self, bgr: np.ndarray) -> int:
        self._n_tex += 1
        path = self._tmp / f"tex{self._n_tex}.png"
        cv2.imwrite(str(path), bgr)
        return p.loadTexture(str(path), physicsClientId=self.client)

    # ------------------------------------------------------------------ people
    def add_person(self, person: Person, outfit: int | None = None) -> int:
        """Load, clothe, pose and place one humanoid; returns its body id."""
        c, rng = self.client, self.rng
        scale = person.height / HUMANOID_UNITS_TALL
        body = p.loadURDF(
            HUMANOID_URDF, [0, 0, 0], [0, 0, 0, 1], globalScaling=scale, useFixedBase=True,
            flags=p.URDF_MAINTAIN_LINK_ORDER, physicsClientId=c,
        )  # fmt: skip
        k = len(self.people) if outfit is None else outfit
        pick = lambda options: options[int(rng.integers(len(options)))]  # noqa: E731
        colours = {
            SHIRT: SHIRTS[k % len(SHIRTS)],
            TROUSERS: TROUSERS_COLOURS[k % len(TROUSERS_COLOURS)],
            SHOES: pick(SHOE_COLOURS),
            SKIN: pick(SKIN_TONES),
        }
        names = {
            p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j
            for j in range(p.getNumJoints(body, physicsClientId=c))
        }
        for group, colour in colours.items():
            tex = self._texture(cloth_texture(rng, colour))
            for name in group:
                p.changeVisualShape(
                    body, names[name], textureUniqueId=tex, rgbaColor=[1, 1, 1, 1],
                    physicsClientId=c,
                )  # fmt: skip
        self.pose(body, names, person)
        self.people.append((person, body))
        return body

    @staticmethod
    def _about_z(angle: float) -> list[float]:
        """The quaternion of a rotation about the humanoid's own z axis (its right, in its
        Y-up frame: positive swings a hanging limb forward)."""
        return [0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle)]

    def pose(self, body: int, names: dict[str, int], person: Person) -> None:
        """Standing (arms slightly out), or mid-stride at ``phase``; then the feet on the floor
        and the root over (x, y), facing ``facing``."""
        c = self.client
        if person.phase is None:
            hip_r = hip_l = 0.0
            knee_r = knee_l = 0.0
            arm_r = arm_l = 0.0
        else:
            s = math.sin(person.phase)
            hip_r, hip_l = person.stride * s, -person.stride * s
            knee_r = -0.6 * max(0.0, -s) - 0.1
            knee_l = -0.6 * max(0.0, s) - 0.1
            arm_r, arm_l = -0.5 * person.stride * s, 0.5 * person.stride * s
        spherical = {
            "right_hip": hip_r, "left_hip": hip_l,
            "right_shoulder": arm_r, "left_shoulder": arm_l,
            "chest": 0.0, "neck": 0.0, "right_ankle": 0.0, "left_ankle": 0.0,
        }  # fmt: skip
        for name, angle in spherical.items():
            p.resetJointStateMultiDof(
                body, names[name], self._about_z(angle), [0, 0, 0], physicsClientId=c
            )
        # arms hang a little away from the body (about the humanoid's x, its forward axis)
        for name, side in (("right_shoulder", 1.0), ("left_shoulder", -1.0)):
            swing = spherical[name]
            q = p.multiplyTransforms(
                [0, 0, 0], self._about_z(swing), [0, 0, 0],
                [side * math.sin(0.5 * 0.12), 0.0, 0.0, math.cos(0.5 * 0.12)],
            )[1]  # fmt: skip
            p.resetJointStateMultiDof(body, names[name], list(q), [0, 0, 0], physicsClientId=c)
        for name, angle in (("right_knee", knee_r), ("left_knee", knee_l)):
            p.resetJointState(body, names[name], angle, physicsClientId=c)
        for name in ("right_elbow", "left_elbow"):
            p.resetJointState(body, names[name], 0.25, physicsClientId=c)
        # Y-up → Z-up (+90° about x), then the heading; root over (x, y), lowest point on z = 0
        q = p.getQuaternionFromEuler([math.pi / 2, 0.0, person.facing])
        p.resetBasePositionAndOrientation(body, [person.x, person.y, 0.0], q, physicsClientId=c)
        low = min(
            p.getAABB(body, j, physicsClientId=c)[0][2]
            for j in range(-1, p.getNumJoints(body, physicsClientId=c))
        )
        p.resetBasePositionAndOrientation(body, [person.x, person.y, -low], q, physicsClientId=c)

    # ------------------------------------------------------------------ furniture
    def add_furniture(self, item: Furniture) -> list[int]:
        """Boxes (and cylinders for chair and table legs) textured with ``item.surface``."""
        c = self.client
        w, d, h = item.size or DEFAULT_SIZES[item.kind]
        tex = self._texture(surface_texture(self.rng, item.surface))
        parts: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = []
        if item.kind == "table":
            parts.append(((0, 0, h - 0.02), (w / 2, d / 2, 0.02)))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    parts.append(((sx * (w / 2 - 0.05), sy * (d / 2 - 0.05), (h - 0.04) / 2),
                                  (0.025, 0.025, (h - 0.04) / 2)))  # fmt: skip
        elif item.kind == "chair":
            seat = 0.45
            parts.append(((0, 0, seat - 0.02), (w / 2, d / 2, 0.02)))
            parts.append(((-d / 2 + 0.02, 0, (seat + h) / 2), (0.02, w / 2, (h - seat) / 2)))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    parts.append(((sx * (d / 2 - 0.03), sy * (w / 2 - 0.03), (seat - 0.04) / 2),
                                  (0.02, 0.02, (seat - 0.04) / 2)))  # fmt: skip
        else:  # wall, doorpost, cabinet: one box
            parts.append(((0, 0, h / 2), (w / 2, d / 2, h / 2)))
        bodies = []
        cy, sy_ = math.cos(item.yaw), math.sin(item.yaw)
        for (ox, oy, oz), half in parts:
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            body = p.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=vis,
                basePosition=[item.x + cy * ox - sy_ * oy, item.y + sy_ * ox + cy * oy, oz],
                baseOrientation=p.getQuaternionFromEuler([0, 0, item.yaw]), physicsClientId=c,
            )  # fmt: skip
            p.changeVisualShape(
                body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=c
            )
            bodies.append(body)
        self.furniture.append((item, bodies))
        return bodies

    # ------------------------------------------------------------------ rendering
    def render(self) -> tuple[StereoFrame, list[np.ndarray]]:
        """The stereo pair from the robot at the origin facing +x, and each person's mask in
        the left image (in the order added; with supersampling, the pixels at least half
        covered by the person)."""
        ids = {body: k for k, (_, body) in enumerate(self.people)}
        frame = render_stereo(
            self.client, self.rig, [0.0, 0.0, WHEEL_RADIUS], [0, 0, 0, 1], WHEEL_RADIUS,
            t=0.0, people=ids or None,
        )  # fmt: skip
        masks = [frame.people == k for k in range(len(self.people))]
        s = self.supersample
        if s == 1:
            return frame, masks
        size = (self.out_rig.width, self.out_rig.height)

        def down(a: np.ndarray) -> np.ndarray:
            return cv2.resize(a, size, interpolation=cv2.INTER_AREA)

        depth = np.where(np.isfinite(frame.depth), frame.depth, 1e3).astype(np.float32)
        frame = dataclasses.replace(
            frame, left=down(frame.left), right=down(frame.right), depth=down(depth)
        )
        return frame, [down(m.astype(np.float32)) >= 0.5 for m in masks]

    @property
    def K(self) -> np.ndarray:
        """The camera matrix of the images ``render()`` returns: with supersampling s, a
        pixel averages an s×s block whose centre is (s − 1)/2 past its first pixel."""
        if self.supersample == 1:
            return self.rig.K
        s = self.supersample
        K = self.rig.K.copy()
        K[0, 0] /= s
        K[1, 1] /= s
        K[0, 2] = (K[0, 2] - 0.5 * (s - 1)) / s
        K[1, 2] = (K[1, 2] - 0.5 * (s - 1)) / s
        return K

    def _segmentation(self) -> np.ndarray:
        """The left camera's segmentation buffer (body ids)."""
        T_left, _ = self.rig.camera_poses([0.0, 0.0, WHEEL_RADIUS], [0, 0, 0, 1], WHEEL_RADIUS)
        w, h = self.rig.width, self.rig.height
        _, _, _, _, seg = p.getCameraImage(
            w, h, viewMatrix=self.rig.view_matrix(T_left),
            projectionMatrix=self.rig.projection_matrix, renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )  # fmt: skip
        return np.reshape(np.asarray(seg), (h, w))  # body ids, -1 for none

    @property
    def T_robot_cam(self) -> np.ndarray:
        """The footprint-from-left-camera transform (z up from the floor)."""
        return self.rig.mount_pose_robot(0.0)

    def close(self) -> None:
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def torso_truth(scene: Scene, frame: StereoFrame, mask: np.ndarray, person: Person) -> tuple:
    """(offset, width) [m] of a person's torso band (45–75 % of the height) from the
    renderer's depth buffer: how far the median of its visible surface lies in front of the
    body's axis along the line of sight, and its visible width across it (2nd–98th
    percentile). Needs an unsupersampled scene (exact per-pixel depth)."""
    if scene.supersample != 1:
        raise ValueError("scene: torso_truth needs supersample = 1")
    v, u = np.nonzero(mask)
    z = frame.depth[v, u].astype(np.float64)
    K, T = scene.rig.K, scene.T_robot_cam
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=1)
    pts = cam @ T[:3, :3].T + T[:3, 3]
    band = (pts[:, 2] >= 0.45 * person.height) & (pts[:, 2] <= 0.75 * person.height)
    o = T[:3, 3]
    dx, dy = person.x - o[0], person.y - o[1]
    rng = math.hypot(dx, dy)
    ux, uy = dx / rng, dy / rng
    along = (pts[band, 0] - o[0]) * ux + (pts[band, 1] - o[1]) * uy
    across = -(pts[band, 0] - o[0]) * uy + (pts[band, 1] - o[1]) * ux
    lo, hi = np.percentile(across, [2, 98])
    return rng - float(np.median(along)), float(hi - lo)


def humanoid_body(rng: np.random.Generator, distance: float = 3.0) -> dict[str, float]:
    """The DeepMimic humanoid's body-offset model (PeopleDetectorParams' offset_front,
    offset_back, offset_side, width_front, width_side), measured from the renderer's depth
    buffer on the standing humanoid seen from the front, from behind and from the side: the
    truth the detector's defaults (measured on the clothed walking humanoid) are replaced
    with for this body."""
    out = {}
    for name, facing in (("front", math.pi), ("back", 0.0), ("side", math.pi / 2)):
        with Scene(rng) as sc:
            person = Person(distance + sc.rig.mount_forward, sc.rig.baseline / 2, facing=facing)
            sc.add_person(person)
            frame, (mask,) = sc.render()
            offset, width = torso_truth(sc, frame, mask, person)
            out[f"offset_{name}"] = offset
            if name != "back":
                out[f"width_{name}"] = width
    return out
