"""The PyBullet world: a torque-driven differential-drive robot, a walking human proxy, a
textured floor, optional clutter, and the robot's stereo camera pair.

The only module besides :mod:`.camera` that touches ``pybullet``. One physics client per world
(``p.DIRECT``, headless), a fixed time step, every call tagged with the client id, so several
worlds in one process do not interfere. Same calls in the same order give the same result.

The robot (:func:`robot_urdf`)
------------------------------
Generated from :class:`RobotParams` so that its reduced dynamics are exactly the paper's eq. 13:

* The base link's frame is the axle midpoint (the paper's point I; REP-103), at wheel-centre
  height. Two driven wheels (3 cm wide cylinders of radius r to look at) on continuous joints
  about +y at ±r_c; a positive joint rate rolls the robot forward. Their collision shape is a
  sphere of radius r: it touches the floor in one point, as the paper's rolling model assumes; a
  cylinder's line contact across its width scrubs when the robot turns and resists yaw (with
  3 cm wide cylinders the yaw response was half the model's). Both use ``TORQUE_CONTROL``
  by first disabling PyBullet's default velocity motors (otherwise they silently fight the
  torques); the torques are re-applied every physics step (PyBullet clears them after each).
* The wheels spin: each has J = ½·m_w·r² about its axle, which adds 2J/r² to the robot's
  effective mass and 2J·r_c²/r² to its effective yaw inertia. The chassis mass and inertia are
  reduced by exactly that much, so that the effective M̄ = diag(m, I) of eq. 14 holds, and the
  chassis centre of mass is placed so that the whole robot's first mass moment is m·d (the C̄
  term). Wheel mass 0.1 kg each.
* Two passive ball casters (2.5 cm spheres, 0.15 m ahead and behind the axle, 10 g each) with
  friction ``scene.caster_friction`` (0 by default: they slide, as a ball caster rolls); the rear
  one stands 3 mm clear of the floor, so the robot rests on the wheels and the front caster and
  the rear one only catches a backward pitch. With the centre of mass 5 cm ahead of the axle,
  the wheels carry ≈ 2/3 of the weight: ≈ 11.8 N each, so with μ = ``scene.wheel_friction``
  = 1 a wheel transmits at most ≈ 0.59 N·m before it slips.
* No joint damping, no linear/angular damping (PyBullet's defaults of 0.04 are switched off): the
  paper's model has F(q̇) = 0.

The human proxy
---------------
A static (kinematic) multibody moved along the scenario's path every physics step and facing
its walking direction: a torso (``scene.human.width`` × ``depth``), a head and two legs that
swing with the distance walked (``gait``). ``scene.human.shape = "round"``: an
elliptic-cylinder torso and cylinder legs, so that the outline lies at the body's centre depth
whichever way it faces (perception.pipeline's default range cue relies on it); ``"box"``: a box
torso and box legs, whose outline seen exactly from behind is its back face. All of it is
covered in a fine, high-contrast texture of saturated orange (hue ≈ 15°, value 0.35–1) — block
matching needs texture, and the colour stands out from the grey floor for a colour detector.
Mass 0 means the robot cannot push it; ``collide = false`` makes it visual only. Robot–human
contacts are counted once per new contact (checked every control step).

People and rooms (opt-in: ``humanoid``, ``people``, ``room``; without them the world is
exactly today's)
---------------------------------------------------------------------------------------
``humanoid`` replaces the proxy by a dressed, walking humanoid (:mod:`.humanoid`,
:mod:`.clothing`) on the target's path; ``people`` adds distractors on their own paths, who
wait rather than walk into the robot (:mod:`.people`); ``room`` builds walls, doors, posters,
furniture and a light direction round the scene (:mod:`.room`). Bodies, clothing and room are
drawn from ``rng``: children spawned in a fixed order (people, then room; person i from child i
of the people's). :meth:`PyBulletWorld.people_states` gives everyone's pose, rendered frames
carry a per-person id image (``StereoFrame.people``), and robot–person and robot–room contacts
are counted apart (:meth:`~PyBulletWorld.people_collisions`,
:meth:`~PyBulletWorld.furniture_collisions`; the target's are also ``collisions()``).
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pybullet_data

from stereotrack.control.robot import RobotParams
from stereotrack.sim.output.files import write_image
from stereotrack.sim.worlds.bullet import p
from stereotrack.sim.worlds.camera import CalibrationError, CameraParams, StereoRig
from stereotrack.sim.worlds.clothing import draw_clothing
from stereotrack.sim.worlds.humanoid import HumanoidBody
from stereotrack.sim.worlds.people import (
    MOVING_SPEED,
    Person,
    PersonMotion,
    PersonParams,
    PersonState,
    advance_people,
    person_motions,
)
from stereotrack.sim.worlds.protocol import TargetPath
from stereotrack.sim.worlds.render import render_stereo, select_renderer
from stereotrack.sim.worlds.room import RoomParams, plan_room
from stereotrack.sim.worlds.room_build import build_room
from stereotrack.sim.worlds.scene import ObstacleParams, SceneParams
from stereotrack.sim.worlds.targets import PolylinePath

if TYPE_CHECKING:
    from collections.abc import Sequence

WHEEL_MASS = 0.1  # kg
WHEEL_WIDTH = 0.03  # m
CASTER_MASS = 0.01  # kg
CASTER_RADIUS = 0.025  # m
CASTER_X = 0.15  # m, front (+) and rear (−) caster positions
REAR_CASTER_CLEARANCE = 0.003  # m
CHASSIS_SIZE = (0.36, 0.30, 0.08)  # m
TEXTURE_SEED = 20170  # fixed: assets are part of the world, not of a run's randomness
HUMAN_RGB_HUE = 15.0  # degrees
CROSSING_THICKNESS = 0.3  # m, the crossing box along the line of sight
PARKED = (0.0, 0.0, -50.0)  # m, where off-stage scene bodies wait (below the opaque floor)
PROXY_HEIGHT = 1.7  # m, the proxies' nominal height (``scene.human.height`` unset)
CLUTTER_BOTTOM = 0.8  # m above the floor: a 1.7 m person's hips
CLUTTER_SIZES = ((0.35, 0.55), (0.2, 0.3), (0.6, 0.8))  # m, [width, depth, height] ranges
ROOM_PATH_HORIZON = 300.0  # s of every path the room's furniture keeps clear of


@dataclass(frozen=True)
class ClutterBox:
    """One clutter box: centre (x, y, z) [m] in the world frame, yaw [rad], and
    size = (along its x, along its y, height) [m]."""

    x: float
    y: float
    z: float
    yaw: float
    size: tuple[float, float, float]


def clutter_boxes(
    n: int,
    ring: tuple[float, float],
    centre: tuple[float, float],
    rng: np.random.Generator,
) -> list[ClutterBox]:
    """``n`` torso-like boxes placed at random over the ring ``ring`` = (inner, outer) [m]
    around ``centre`` (the robot's start), uniformly over its area (radius √U(r_i², r_o²),
    angle U(0, 2π)), yaw U(−π, π), depth along the box's x, width along its y, height from
    :data:`CLUTTER_SIZES`, bottom at :data:`CLUTTER_BOTTOM`.

    One ``rng.random((n, 6))`` draw, row i for box i: the same generator state gives the same
    boxes, and n boxes are the first n of any larger number."""
    inner, outer = ring
    u = rng.random((n, 6))
    radius = np.sqrt(inner**2 + u[:, 0] * (outer**2 - inner**2))
    angle = 2.0 * math.pi * u[:, 1]
    yaw = math.pi * (2.0 * u[:, 2] - 1.0)
    (w0, w1), (d0, d1), (h0, h1) = CLUTTER_SIZES
    width, depth = w0 + (w1 - w0) * u[:, 3], d0 + (d1 - d0) * u[:, 4]
    height = h0 + (h1 - h0) * u[:, 5]
    return [
        ClutterBox(
            float(centre[0] + radius[i] * math.cos(angle[i])),
            float(centre[1] + radius[i] * math.sin(angle[i])),
            float(CLUTTER_BOTTOM + 0.5 * height[i]),
            float(yaw[i]),
            (float(depth[i]), float(width[i]), float(height[i])),
        )
        for i in range(n)
    ]


def robot_urdf(robot: RobotParams, camera: CameraParams | None = None) -> str:
    """URDF text of the robot, with chassis mass/inertia chosen so that the effective reduced
    dynamics (wheel spin included) equal eq. 13–14 for ``robot``; see the module docstring."""
    r, rc, m, inertia, d = (
        robot.wheel_radius, robot.half_axle, robot.mass, robot.inertia, robot.com_offset,
    )  # fmt: skip
    spin = 0.5 * WHEEL_MASS * r * r  # J, about the wheel axle
    wheel_diam_inertia = WHEEL_MASS * (3 * r * r + WHEEL_WIDTH**2) / 12.0
    body_mass = m - 2.0 * spin / (r * r)
    chassis_mass = body_mass - 2 * WHEEL_MASS - 2 * CASTER_MASS
    if chassis_mass <= 0:
        raise ValueError(f"robot.mass: {m} kg is too light for the PyBullet robot's wheels")
    chassis_x = m * d / chassis_mass  # casters cancel: ±CASTER_X
    izz = (
        inertia
        - 2.0 * spin * rc * rc / (r * r)
        - chassis_mass * chassis_x**2
        - 2.0 * (WHEEL_MASS * rc * rc + wheel_diam_inertia)
        - 2.0 * CASTER_MASS * CASTER_X**2
    )
    if izz <= 0:
        raise ValueError(
            f"robot.inertia: {inertia} kg·m² is less than the PyBullet robot's wheels and "
            "casters alone contribute"
        )
    sx, sy, sz = CHASSIS_SIZE
    ixx = 0.5 * izz + chassis_mass * sz * sz / 12.0
    chassis_z = 0.5 * sz - 0.01  # chassis from 1 cm below to 7 cm above the axle
    caster_z = CASTER_RADIUS - r
    mast = ""
    if camera is not None:
        h = camera.mount_height - r
        mast = f"""
    <visual>
      <origin xyz="{camera.mount_forward - 0.04} 0 {0.5 * h}"/>
      <geometry><box size="0.03 0.03 {h}"/></geometry>
      <material name="grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <visual>
      <origin xyz="{camera.mount_forward - 0.02} 0 {h}"/>
      <geometry><box size="0.04 {camera.baseline + 0.06} 0.04"/></geometry>
      <material name="grey"/>
    </visual>"""

    def wheel(name: str, y: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><mass value="{WHEEL_MASS}"/>
      <inertia ixx="{wheel_diam_inertia}" iyy="{spin}" izz="{wheel_diam_inertia}"
               ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin rpy="{math.pi / 2} 0 0"/>
      <geometry><cylinder radius="{r}" length="{WHEEL_WIDTH}"/></geometry>
      <material name="black"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision><geometry><sphere radius="{r}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="continuous">
    <parent link="chassis"/><child link="{name}"/>
    <origin xyz="0 {y} 0"/><axis xyz="0 1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>"""

    def caster(name: str, x: float, z: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><mass value="{CASTER_MASS}"/>
      <inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="{CASTER_RADIUS}"/></geometry>
      <material name="grey"/></visual>
    <collision><geometry><sphere radius="{CASTER_RADIUS}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="fixed">
    <parent link="chassis"/><child link="{name}"/><origin xyz="{x} 0 {z}"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<robot name="stereotrack_robot">
  <link name="chassis">
    <inertial>
      <origin xyz="{chassis_x} 0 0"/>
      <mass value="{chassis_mass}"/>
      <inertia ixx="{ixx}" iyy="{ixx}" izz="{izz}" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {chassis_z}"/>
      <geometry><box size="{sx} {sy} {sz}"/></geometry>
      <material name="blue"><color rgba="0.15 0.25 0.6 1"/></material>
    </visual>{mast}
    <collision>
      <origin xyz="0 0 {chassis_z}"/>
      <geometry><box size="{sx} {sy} {sz}"/></geometry>
    </collision>
  </link>{wheel("wheel_right", -rc)}{wheel("wheel_left", rc)}{caster("caster_front", CASTER_X, caster_z)}{caster("caster_rear", -CASTER_X, caster_z + REAR_CASTER_CLEARANCE)}
</robot>
"""  # noqa: E501


def elliptic_cylinder(
    a: float, b: float, height: float, n: int = 32
) -> tuple[list, list, list, list]:
    """A closed elliptic cylinder mesh for ``createVisualShape(GEOM_MESH, …)``: semi-axes ``a``
    along x and ``b`` along y, z in [−height/2, height/2]; (vertices, triangle indices, uvs,
    normals). The side's u runs once round the ellipse and v up it, so the texture wraps it."""
    verts, uvs, normals, idx = [], [], [], []
    for k in range(n + 1):
        t = 2.0 * math.pi * k / n
        nx, ny = b * math.cos(t), a * math.sin(t)
        norm = math.hypot(nx, ny)
        for z, v in ((-0.5 * height, 0.0), (0.5 * height, 1.0)):
            verts.append([a * math.cos(t), b * math.sin(t), z])
            uvs.append([k / n, v])
            normals.append([nx / norm, ny / norm, 0.0])
    for k in range(n):
        i0, i1, i2, i3 = 2 * k, 2 * k + 1, 2 * k + 2, 2 * k + 3
        idx += [i0, i2, i1, i1, i2, i3]
    for z, up in ((-0.5 * height, False), (0.5 * height, True)):  # the two caps, as fans
        centre = len(verts)
        verts.append([0.0, 0.0, z])
        uvs.append([0.5, 0.5])
        normals.append([0.0, 0.0, 1.0 if up else -1.0])
        for k in range(n + 1):
            t = 2.0 * math.pi * k / n
            verts.append([a * math.cos(t), b * math.sin(t), z])
            uvs.append([0.5 + 0.5 * math.cos(t), 0.5 + 0.5 * math.sin(t)])
            normals.append([0.0, 0.0, 1.0 if up else -1.0])
        for k in range(n):
            j, j1 = centre + 1 + k, centre + 2 + k
            idx += [centre, j, j1] if up else [centre, j1, j]
    return verts, idx, uvs, normals


def _texture(path: Path, size: int, hsv_fn) -> Path:
    """Write a procedural texture PNG (fixed seed) and return its path."""
    rng = np.random.default_rng(TEXTURE_SEED)
    hsv = hsv_fn(rng, size)
    bgr = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2BGR)
    write_image(path, bgr)
    return path


def _blocks(rng: np.random.Generator, size: int, block: int) -> np.ndarray:
    n = size // block
    return np.kron(rng.random((n, n)), np.ones((block, block)))


def _human_hsv(rng: np.random.Generator, size: int) -> np.ndarray:
    value = 0.35 + 0.65 * (0.5 * _blocks(rng, size, 8) + 0.5 * _blocks(rng, size, 32))
    value = np.clip((value - 0.35) * 1.6 + 0.35, 0.35, 1.0)
    h = np.full((size, size), HUMAN_RGB_HUE / 2.0)  # OpenCV hue is degrees / 2
    s = 200 + 55 * _blocks(rng, size, 16)
    return np.dstack([h, s, 255 * value])


def _floor_hsv(rng: np.random.Generator, size: int) -> np.ndarray:
    value = 0.25 + 0.5 * (0.6 * _blocks(rng, size, 4) + 0.4 * _blocks(rng, size, 16))
    return np.dstack([np.full((size, size), 100.0), np.full((size, size), 20.0), 255 * value])


class PyBulletWorld:
    """The :class:`~stereotrack.sim.worlds.protocol.World` interface over a PyBullet simulation.

    Args:
        robot: physical parameters (the URDF is generated from them).
        target: the human's path. start: initial robot pose (x, y, θ).
        physics_rate: fixed time step rate [Hz] (``rates.physics``; 240 is PyBullet's own).
        scene: human, clutter and friction. camera: the stereo rig's configuration.
        right_error: a calibration error the right camera is rendered with, which perception
            does not know about, or None.
        clutter: :class:`ClutterBox` es to add (``scene.clutter``; see :func:`clutter_boxes`),
            textured like the human, visual only.
        humanoid: the target as a walking, dressed humanoid (:mod:`.humanoid`) with these
            parameters instead of today's proxy (``scene.human.shape``).
        people: distractors (ids 1, 2, …), humanoids on their own paths (:mod:`.people`).
        room: walls, furniture and light round the scene (:mod:`.room`).
        rng: the generator people (bodies, clothing) and the room are drawn from; required
            with any of the three.

    ``scene.crossing`` (when on) adds one visual-only box, re-placed every physics step
    across the line from the camera (the stereo pair's midpoint on the floor plane,
    ``camera.mount_forward`` ahead of the axle) to the human: see
    sim.worlds.scene.CrossingParams.
    """

    def __init__(
        self,
        robot: RobotParams,
        target: TargetPath,
        start: tuple[float, float, float],
        physics_rate: float,
        scene: SceneParams | None = None,
        camera: CameraParams | None = None,
        right_error: CalibrationError | None = None,
        clutter: Sequence[ClutterBox] = (),
        *,
        humanoid: PersonParams | None = None,
        people: Sequence[Person] = (),
        room: RoomParams | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.robot, self.target = robot, target
        self._people_spec = (humanoid, list(people), room)
        if rng is None and (humanoid is not None or people or (room and room.layout != "none")):
            raise ValueError("PyBulletWorld: people and rooms are drawn from a generator: pass rng")
        self._rng = rng
        self._clutter_spec = list(clutter)
        self.scene = scene or SceneParams()
        self.camera = camera or CameraParams()
        self.physics_dt = 1.0 / physics_rate
        self.right_error = right_error
        self._steps = 0
        self._tmp = Path(tempfile.mkdtemp(prefix="stereotrack-world-"))
        self.client = p.connect(p.DIRECT)
        self.renderer = None
        self._renderer_flag = p.ER_TINY_RENDERER
        self._rig = None
        # time spent rendering (perf_counter seconds, every render_stereo call) — for the bench
        self.render_seconds = 0.0
        self.render_calls = 0
        try:
            self._build(start)
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ construction
    def _build(self, start: tuple[float, float, float]) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt,
            numSubSteps=0,
            numSolverIterations=50,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        self.floor = p.loadURDF("plane.urdf", physicsClientId=c)
        floor_tex = p.loadTexture(
            str(_texture(self._tmp / "floor.png", 512, _floor_hsv)), physicsClientId=c
        )
        p.changeVisualShape(
            self.floor, -1, textureUniqueId=floor_tex, rgbaColor=[1, 1, 1, 1], physicsClientId=c
        )
        p.changeDynamics(self.floor, -1, lateralFriction=1.0, physicsClientId=c)

        urdf = self._tmp / "robot.urdf"
        urdf.write_text(robot_urdf(self.robot, self.camera))
        x, y, th = start
        self.body = p.loadURDF(
            str(urdf),
            [x, y, self.robot.wheel_radius],
            p.getQuaternionFromEuler([0, 0, th]),
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        joints = {
            p.getJointInfo(self.body, j, physicsClientId=c)[1].decode(): j
            for j in range(p.getNumJoints(self.body, physicsClientId=c))
        }
        self.wheels = (joints["wheel_right_joint"], joints["wheel_left_joint"])
        self._com_offset = p.getDynamicsInfo(self.body, -1, physicsClientId=c)[3][0]
        casters = (joints["caster_front_joint"], joints["caster_rear_joint"])
        for link in (-1, *self.wheels, *casters):
            p.changeDynamics(
                self.body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=c
            )
        for j in self.wheels:
            p.setJointMotorControl2(self.body, j, p.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
            p.changeDynamics(
                self.body,
                j,
                lateralFriction=self.scene.wheel_friction,
                rollingFriction=0.0,
                spinningFriction=0.0,
                jointDamping=0.0,
                physicsClientId=c,
            )
        for j in casters:
            p.changeDynamics(
                self.body,
                j,
                lateralFriction=self.scene.caster_friction,
                rollingFriction=0.0,
                spinningFriction=0.0,
                physicsClientId=c,
            )
        self._tau = (0.0, 0.0)
        self._human_texture = None
        if self._people_spec[0] is None:
            self._build_human()
        self._build_people()
        self.obstacles = [self._build_obstacle(o) for o in self.scene.obstacles]
        self._movers = [
            (
                body,
                PolylinePath(waypoints=[o.position, *o.waypoints], speed=o.speed, loop=o.loop),
                0.5 * o.size[2],
            )
            for body, o in zip(self.obstacles, self.scene.obstacles, strict=True)
            if o.waypoints
        ]
        self.clutter = [self._build_clutter(b) for b in self._clutter_spec]
        crossing = self.scene.crossing
        self.crossing, self._schedule = None, None
        self._crossing_parked = True  # created at PARKED
        if crossing.enabled:
            self._schedule = crossing
            half = [0.5 * CROSSING_THICKNESS, 0.5 * crossing.width, 0.5 * crossing.height]
            vis = p.createVisualShape(
                p.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.35, 0.4, 1], physicsClientId=c
            )
            self.crossing = p.createMultiBody(
                baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis,
                basePosition=PARKED, physicsClientId=c,
            )  # fmt: skip
        self._contact = False
        self._collisions = 0
        self._walked = 0.0
        self._last_target = self.target.position(0.0)
        if self._target_body is None:
            self._place_human(0.0)
        self._place_people(0.0)
        if self.crossing is not None:
            self._place_crossing(0.0)
        self._build_room()

    def _build_human(self) -> None:
        c, h = self.client, self.scene.human
        scale = (h.height or PROXY_HEIGHT) / PROXY_HEIGHT
        leg_len, torso_h, head_r = 0.8 * scale, 0.7 * scale, 0.11 * scale
        leg_w = 0.3 * h.width
        tex = p.loadTexture(
            str(_texture(self._tmp / "human.png", 256, _human_hsv)), physicsClientId=c
        )

        def shape(geom: int, offset, collision: dict | None = None, **size) -> tuple[int, int]:
            """A visual shape and, with ``collide``, its collision twin (``collision``: the
            collision shape's own size arguments where they differ, e.g. a cylinder's
            ``height`` for the visual's ``length``, or a mesh without its uvs)."""
            vis = p.createVisualShape(geom, visualFramePosition=offset, physicsClientId=c, **size)
            if not h.collide:
                return vis, -1
            col = p.createCollisionShape(
                geom, collisionFramePosition=offset, physicsClientId=c,
                **(size if collision is None else collision),
            )  # fmt: skip
            return vis, col

        torso_at = (0, 0, leg_len + 0.5 * torso_h)
        leg_at = (0, 0, -0.5 * leg_len)
        # the round proxy, also when no humanoid was given for shape "humanoid" (the default)
        if h.shape != "box":  # an elliptic-cylinder torso (mesh) and cylinder legs
            verts, idx, uvs, normals = elliptic_cylinder(0.5 * h.depth, 0.5 * h.width, torso_h)
            torso_vis, torso_col = shape(
                p.GEOM_MESH, torso_at, {"vertices": verts},
                vertices=verts, indices=idx, uvs=uvs, normals=normals,
            )  # fmt: skip
            r_leg = 0.5 * min(leg_w, 0.6 * h.depth)
            leg_collision = {"radius": r_leg, "height": leg_len}
            legs = [
                shape(p.GEOM_CYLINDER, leg_at, leg_collision, radius=r_leg, length=leg_len)
                for _ in range(2)
            ]
        else:
            torso_vis, torso_col = shape(
                p.GEOM_BOX, torso_at, halfExtents=[0.5 * h.depth, 0.5 * h.width, 0.5 * torso_h]
            )
            leg_half = [0.5 * 0.6 * h.depth, 0.5 * leg_w, 0.5 * leg_len]
            legs = [shape(p.GEOM_BOX, leg_at, halfExtents=leg_half) for _ in range(2)]
        head = shape(p.GEOM_SPHERE, (0, 0, 0), radius=head_r)
        link_vis = [legs[0][0], legs[1][0], head[0]]
        link_col = [legs[0][1], legs[1][1], head[1]]
        hip_y = 0.5 * h.width - 0.5 * leg_w
        self.human = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=torso_col,
            baseVisualShapeIndex=torso_vis,
            basePosition=[0, 0, 0],
            linkMasses=[0.0, 0.0, 0.0],
            linkCollisionShapeIndices=link_col,
            linkVisualShapeIndices=link_vis,
            linkPositions=[
                [0, hip_y, leg_len],
                [0, -hip_y, leg_len],
                [0, 0, leg_len + torso_h + head_r],
            ],
            linkOrientations=[[0, 0, 0, 1]] * 3,
            linkInertialFramePositions=[[0, 0, 0]] * 3,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3,
            linkParentIndices=[0, 0, 0],
            linkJointTypes=[p.JOINT_REVOLUTE, p.JOINT_REVOLUTE, p.JOINT_FIXED],
            linkJointAxis=[[0, 1, 0], [0, 1, 0], [0, 0, 1]],
            physicsClientId=c,
        )
        for link in range(-1, 3):
            p.changeVisualShape(
                self.human, link, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=c
            )
        self._human_texture = tex
        self._stride = 1.4 * scale  # m per full gait cycle
        self._swing = 0.35 if h.gait else 0.0  # rad hip amplitude

    def _build_obstacle(self, o: ObstacleParams) -> int:
        c = self.client
        height = o.size[2]
        if o.shape == "box":
            half = [0.5 * o.size[0], 0.5 * o.size[1], 0.5 * height]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            vis = p.createVisualShape(
                p.GEOM_BOX, halfExtents=half, rgbaColor=[*o.color, 1], physicsClientId=c
            )
        else:
            col = p.createCollisionShape(
                p.GEOM_CYLINDER, radius=o.radius, height=height, physicsClientId=c
            )
            vis = p.createVisualShape(
                p.GEOM_CYLINDER, radius=o.radius, length=height, rgbaColor=[*o.color, 1],
                physicsClientId=c,
            )  # fmt: skip
        return p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[o.position[0], o.position[1], 0.5 * height],
            baseOrientation=p.getQuaternionFromEuler([0, 0, o.yaw]),
            physicsClientId=c,
        )

    def _build_clutter(self, b: ClutterBox) -> int:
        c = self.client
        if self._human_texture is None:  # the humanoid target: clutter keeps the proxy's look
            self._human_texture = p.loadTexture(
                str(_texture(self._tmp / "human.png", 256, _human_hsv)), physicsClientId=c
            )
        half = [0.5 * b.size[0], 0.5 * b.size[1], 0.5 * b.size[2]]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        body = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=vis,
            basePosition=[b.x, b.y, b.z], baseOrientation=p.getQuaternionFromEuler([0, 0, b.yaw]),
            physicsClientId=c,
        )  # fmt: skip
        p.changeVisualShape(
            body, -1, textureUniqueId=self._human_texture, rgbaColor=[1, 1, 1, 1],
            physicsClientId=c,
        )  # fmt: skip
        return body

    def _place_crossing(self, t: float) -> None:
        """Put the crossing box where the schedule says, across the camera–human line."""
        c = self.client
        s = self._schedule.offset(t)
        if s is None:
            if not self._crossing_parked:  # off stage: park it once, not every physics step
                p.resetBasePositionAndOrientation(
                    self.crossing, PARKED, [0, 0, 0, 1], physicsClientId=c
                )
                self._crossing_parked = True
            return
        self._crossing_parked = False
        x, y, th = self.robot_pose()
        cx = x + self.camera.mount_forward * math.cos(th)
        cy = y + self.camera.mount_forward * math.sin(th)
        hx, hy = self._last_target
        dx, dy = hx - cx, hy - cy
        length = math.hypot(dx, dy)
        ux, uy = (dx / length, dy / length) if length > 1e-9 else (math.cos(th), math.sin(th))
        mx, my = 0.5 * (cx + hx) - s * uy, 0.5 * (cy + hy) + s * ux  # midpoint + s·(left normal)
        p.resetBasePositionAndOrientation(
            self.crossing, [mx, my, 0.5 * self.scene.crossing.height],
            p.getQuaternionFromEuler([0, 0, math.atan2(uy, ux)]), physicsClientId=c,
        )  # fmt: skip

    # ------------------------------------------------------------------ the human
    def _place_human(self, t: float) -> None:
        x, y = self.target.position(t)
        lx, ly = self._last_target
        self._walked += math.hypot(x - lx, y - ly)
        self._last_target = (x, y)
        c = self.client
        p.resetBasePositionAndOrientation(
            self.human, [x, y, 0.0], p.getQuaternionFromEuler([0, 0, self.target.heading(t)]),
            physicsClientId=c,
        )  # fmt: skip
        if self._swing:
            a = self._swing * math.sin(2.0 * math.pi * self._walked / self._stride)
            p.resetJointState(self.human, 0, a, physicsClientId=c)
            p.resetJointState(self.human, 1, -a, physicsClientId=c)

    # ------------------------------------------------------------------ World interface
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self._steps * self.physics_dt

    def base_pose(self) -> tuple[tuple, tuple]:
        """The base link frame's full pose (position [m], quaternion x, y, z, w).

        PyBullet reports the base's centre of mass; the link frame (the axle midpoint) is
        ``chassis_x`` behind it along the body's x axis.
        """
        pos, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        fx, fy, fz = self._body_x(quat)
        off = self._com_offset
        return (pos[0] - off * fx, pos[1] - off * fy, pos[2] - off * fz), quat

    @staticmethod
    def _body_x(quat) -> tuple[float, float, float]:
        x, y, z, w = quat
        return 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, θ) of the axle midpoint (the base frame) [m, m, rad], θ = yaw in (−π, π]."""
        pos, quat = self.base_pose()
        x, y, z, w = quat
        return pos[0], pos[1], math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def _axle_velocity(self) -> tuple[float, float, float]:
        """World-frame (ẋ, ẏ) of the axle midpoint [m/s] and yaw rate [rad/s]."""
        c = self.client
        (vx, vy, _), (wx, wy, wz) = p.getBaseVelocity(self.body, physicsClientId=c)
        _, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        fx, fy, fz = self._body_x(quat)
        off = self._com_offset
        # v_axle = v_com + ω × (r_axle − r_com), r_axle − r_com = −off·x̂_body
        return vx - off * (wy * fz - wz * fy), vy - off * (wz * fx - wx * fz), wz

    def wheel_rates(self) -> tuple[float, float]:
        """(φ̇_R, φ̇_L) [rad/s] from the wheel joints, as encoders would report them."""
        right, left = p.getJointStates(self.body, self.wheels, physicsClientId=self.client)
        return right[1], left[1]

    def body_velocity(self) -> tuple[float, float]:
        """True (v, ω): the axle midpoint's forward speed [m/s] and the yaw rate [rad/s]."""
        vx, vy, wz = self._axle_velocity()
        _, _, th = self.robot_pose()
        return vx * math.cos(th) + vy * math.sin(th), wz

    def lateral_slip(self) -> float:
        """The eq. 5 residual −ẋ·sinθ + ẏ·cosθ [m/s] of the axle midpoint (0 without slip)."""
        vx, vy, _ = self._axle_velocity()
        _, _, th = self.robot_pose()
        return -vx * math.sin(th) + vy * math.cos(th)

    def target_position(self) -> tuple[float, float]:
        """The person's centre on the floor in the world frame [m]: their path point (a
        humanoid's pelvis sways about it with the stride, by about ±2 cm)."""
        return self._last_target

    def apply_torques(self, tau_r: float, tau_l: float) -> None:
        """Set the wheel torques [N·m] applied at every physics step until changed."""
        if not (math.isfinite(tau_r) and math.isfinite(tau_l)):
            raise ValueError(f"non-finite wheel torque ({tau_r}, {tau_l})")
        self._tau = (tau_r, tau_l)

    def step(self, n: int = 1) -> None:
        """Advance n physics steps: move the human, apply the torques, step; then count a new
        robot–human contact."""
        c, body, wheels = self.client, self.body, self.wheels
        forces = list(self._tau)
        for _ in range(n):
            p.setJointMotorControlArray(
                body, wheels, p.TORQUE_CONTROL, forces=forces, physicsClientId=c
            )
            p.stepSimulation(physicsClientId=c)
            self._steps += 1
            if self._target_body is None:
                self._place_human(self.time)
            if self._motions:
                self._place_people(self.time)
            for mover, path, z in self._movers:
                x, y = path.position(self.time)
                p.resetBasePositionAndOrientation(mover, [x, y, z], [0, 0, 0, 1], physicsClientId=c)
            if self.crossing is not None:
                self._place_crossing(self.time)
        if self._target_body is None:
            touching = bool(p.getContactPoints(body, self.human, physicsClientId=c))
            if touching and not self._contact:
                self._collisions += 1
            self._contact = touching
        if self._contact_watch:
            self._count_contacts()

    def collisions(self) -> int | None:
        """Number of robot–human (target) contacts so far (each new contact counts once)."""
        return self._collisions

    def _ensure_rig(self):
        """Select the renderer and build the stereo rig (once)."""
        if self._rig is None:
            cam = self.camera
            self._renderer_flag, self.renderer, _ = select_renderer(self.client, cam.renderer)
            self._rig = StereoRig(**{**dataclasses.asdict(cam), "renderer": self.renderer})
        return self._rig

    def render_stereo(self):
        """Render the stereo pair at the current state (see :mod:`.camera`). The wall time it
        takes is added to ``render_seconds`` (and ``render_calls`` counts the calls)."""
        self.sync_people()
        t0 = time.perf_counter()
        rig = self._ensure_rig()
        pos, quat = self.base_pose()
        frame = render_stereo(
            self.client, rig, pos, quat, self.robot.wheel_radius,
            t=self.time, mask_body=self.human, renderer=self._renderer_flag,
            right_error=self.right_error, people=self._segment or None,
            light_direction=self._light,
        )  # fmt: skip
        self.render_seconds += time.perf_counter() - t0
        self.render_calls += 1
        return frame

    @property
    def rig(self):
        """The stereo rig (built on first use, without rendering)."""
        return self._ensure_rig()

    # ------------------------------------------------------------------ people and rooms
    def _build_people(self) -> None:
        """The humanoid target and the distractors, each with a body and clothing drawn from
        their own child of the people generator (child i for person i)."""
        humanoid, people, _ = self._people_spec
        self._motions: list[PersonMotion] = []
        self._bodies: list[HumanoidBody | None] = []
        self._target_body = None
        self._segment: dict[int, int] = {}
        self._colliders: dict[int, list] = {}  # person id -> [collider uid, touching, count]
        self._room, self._light = None, None
        self._room_contact, self._furniture_collisions = False, 0
        self._contact_watch = False
        self._any_yield = False
        if humanoid is None and not people:
            return
        people_rng, self._room_rng = self._rng.spawn(2)
        specs = [Person(self.target, humanoid or PersonParams()), *people]
        children = people_rng.spawn(len(specs))
        drawn = []
        for child, spec in zip(children, specs, strict=True):
            u = child.random(2)
            height = spec.params.height or float(1.55 + 0.35 * u[0])
            build = spec.params.build or float(0.9 + 0.25 * u[1])
            drawn.append((height, build, draw_clothing(spec.params.clothing, child)))
        for i, spec in enumerate(specs):
            k = spec.params.same_clothes_as
            if k is None:
                continue
            if k >= len(specs) or k == i or (k == 0 and humanoid is None):
                raise ValueError(
                    f"people[{i - 1}].same_clothes_as: {k} is not another dressed person"
                )
            drawn[i] = (*drawn[i][:2], drawn[k][2].worn_by_another(children[i]))
        self._motions = person_motions(specs)
        self._any_yield = len(specs) > 1
        dt = self.physics_dt
        for i, (spec, (height, build, clothing)) in enumerate(zip(specs, drawn, strict=True)):
            if i == 0 and humanoid is None:
                self._bodies.append(None)
                continue
            body = HumanoidBody(
                self.client, height, build, clothing, self._tmp, f"person{i}",
                collide=spec.params.collide, collision_radius=spec.params.radius,
            )  # fmt: skip
            x0, y0 = spec.path.position(0.0)
            x1, y1 = spec.path.position(dt)
            body.walking = 1.0 if math.hypot(x1 - x0, y1 - y0) > MOVING_SPEED * dt else 0.0
            self._bodies.append(body)
            self._segment[body.body] = i
            if body.collider is not None:
                self._colliders[i] = [body.collider, False, 0]
                self._contact_watch = True
        if humanoid is not None:
            self._target_body = self._bodies[0]
            self.human = self._target_body.body
        else:
            self._segment[self.human] = 0

    def _place_people(self, t: float) -> None:
        """Advance every person to time t and pose their bodies (yielding to the robot)."""
        if not self._motions:
            return
        pose = self.robot_pose() if self._any_yield else None
        dt = self.physics_dt
        advance_people(self._motions, t, pose)
        for motion, body in zip(self._motions, self._bodies, strict=True):
            if body is not None:
                body.advance(motion.x, motion.y, motion.yaw, motion.walked, motion.moving, dt)
        if self._target_body is not None:
            m = self._motions[0]
            self._last_target = (m.x, m.y)

    def sync_people(self) -> None:
        """Write every humanoid's current pose to PyBullet (rendering does it itself; call it
        before reading their links' poses)."""
        for body in self._bodies:
            if body is not None:
                body.sync()

    def _build_room(self) -> None:
        """The room of ``room`` (if any), fitted round every person's path and the start."""
        _, people, room = self._people_spec
        if room is None or room.layout == "none":
            return
        if not self._motions:
            self._room_rng = self._rng.spawn(2)[1]
        paths = [self.target, *(q.path for q in people)]
        ts = np.arange(0.0, ROOM_PATH_HORIZON, 0.1)
        keep = [
            np.stack(path.positions(ts), axis=1)
            if hasattr(path, "positions")
            else np.array([path.position(float(t)) for t in ts])
            for path in paths
        ]
        x, y, _ = self.robot_pose()
        keep.append(np.array([[x, y]]))
        plan = plan_room(room, self._room_rng, np.vstack(keep))
        self._room = build_room(self.client, plan, self.floor, self._tmp)
        self._light = plan.light
        self._contact_watch = True

    def _count_contacts(self) -> None:
        """Count new robot–person and robot–room contacts (the target's are ``collisions``)."""
        c = self.client
        hits = {cp[2] for cp in p.getContactPoints(bodyA=self.body, physicsClientId=c)}
        for entry in self._colliders.values():
            touching = entry[0] in hits
            if touching and not entry[1]:
                entry[2] += 1
            entry[1] = touching
        if self._target_body is not None and 0 in self._colliders:
            self._collisions = self._colliders[0][2]
        if self._room is not None:
            touching = any(b in hits for b in self._room.solid)
            if touching and not self._room_contact:
                self._furniture_collisions += 1
            self._room_contact = touching

    def people_states(self) -> list[PersonState]:
        """Every person's (id, x, y, yaw, moving) now: the target is id 0 (the proxy's yaw is
        its path heading), the distractors 1, 2, …."""
        if not self._motions:
            x, y = self._last_target
            return [PersonState(0, x, y, self.target.heading(self.time), True)]
        out = [m.state(i) for i, m in enumerate(self._motions)]
        if self._target_body is None:
            x, y = self._last_target
            out[0] = PersonState(0, x, y, self.target.heading(self.time), out[0].moving)
        return out

    def people_collisions(self) -> dict[int, int]:
        """Robot–person contacts so far by person id (each new contact counts once); the
        target's (id 0) is also :meth:`collisions`. People with ``collide = false`` have none."""
        out = {pid: entry[2] for pid, entry in self._colliders.items()}
        if self._target_body is None:
            out[0] = self._collisions
        return dict(sorted(out.items()))

    def furniture_collisions(self) -> int | None:
        """Robot–room contacts so far (walls, closed doors, furniture; each new contact counts
        once); None without a room."""
        return None if self._room is None else self._furniture_collisions

    @property
    def room_plan(self):
        """The :class:`.room.RoomPlan` built, or None."""
        return None if self._room is None else self._room.plan

    def close(self) -> None:
        """Disconnect the physics client and remove the generated assets."""
        if getattr(self, "client", None) is not None and self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1
        shutil.rmtree(self._tmp, ignore_errors=True)
