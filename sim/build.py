"""Configuration → objects: the one place that reads a scenario's schema and builds what a run
is made of (the world, the perception stage, the controllers, the timing faults, the filter)
from the parameter objects it holds, with the run's random generators. Everything else takes
those objects, never the schema."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereotrack.control.fuzzy import FuzzyController, shipped_fis_path
from stereotrack.control.robot import RobotParams
from stereotrack.perception.kalman import ConstantVelocityKF
from stereotrack.perception.model import IdealPerception, NoisyPerception, StereoErrorModel
from stereotrack.perception.noise import Chain, ImageNoise
from stereotrack.perception.scene import CrossingOcclusion, FieldOfView
from stereotrack.perception.stage import PerceptionStage
from stereotrack.sim.config.schema import ScenarioConfig
from stereotrack.sim.engine.single import Odometry, SpeedController, TargetFollower
from stereotrack.sim.errors import ConfigError
from stereotrack.sim.fis_cache import load_fis_cached
from stereotrack.sim.worlds.model import ModelWorld
from stereotrack.sim.worlds.protocol import TargetPath, World
from stereotrack.sim.worlds.targets import Sidestep


def generators(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The run's generators, children of ``default_rng(seed)`` spawned in a fixed order:
    (perception, noise stages, scene). The scene's was spawned after the first two, so adding
    it left their streams unchanged."""
    rng = np.random.default_rng(seed)
    perception_rng, noise_rng = rng.spawn(2)
    (scene_rng,) = rng.spawn(1)
    return perception_rng, noise_rng, scene_rng


def make_target(cfg: ScenarioConfig) -> TargetPath:
    """The human's path (``target``), with ``scene.sidestep`` if it is on."""
    s = cfg.scene.sidestep
    return Sidestep(cfg.target, s) if s.enabled else cfg.target


def load_controller(spec: str, key: str) -> FuzzyController:
    """A shipped fuzzy system name or a .fis path; problems name the config key."""
    path = Path(spec)
    if not path.is_file():
        try:
            path = shipped_fis_path(spec)
        except ValueError as exc:
            raise ConfigError(f"controller.{key}: {exc}") from None
    return load_fis_cached(path)


def make_world(cfg: ScenarioConfig, scene_rng: np.random.Generator | None = None) -> World:
    """The world named by ``cfg.world``; ``scene_rng`` places the clutter (default: the run's
    scene generator, :func:`generators`)."""
    start = (cfg.start.x, cfg.start.y, cfg.start.theta)
    if cfg.world == "model":
        return ModelWorld(cfg.robot, make_target(cfg), start, cfg.rates.physics)
    # the PyBullet world is imported only when used: pybullet is slow to import
    from stereotrack.sim.worlds.pybullet import PyBulletWorld, clutter_boxes

    clutter = []
    if cfg.scene.clutter:
        rng = scene_rng if scene_rng is not None else generators(cfg.seed)[2]
        clutter = clutter_boxes(cfg.scene.clutter, cfg.scene.clutter_ring, start[:2], rng)
    return PyBulletWorld(
        cfg.robot, make_target(cfg), start, cfg.rates.physics, cfg.scene, cfg.camera,
        cfg.noise, clutter,
    )  # fmt: skip


def scene_faults(cfg: ScenarioConfig, world: World, perception: PerceptionStage) -> PerceptionStage:
    """Analytic perception wrapped in the scene faults that hide the target from it: the
    camera's field of view (``noise.model_fov``) and the crossing occluder
    (``scene.crossing``). Off ⇒ ``perception`` itself."""
    if cfg.noise.model_fov:
        perception = FieldOfView(perception, cfg.camera.hfov)
    if cfg.scene.crossing.enabled:
        perception = CrossingOcclusion(perception, cfg.scene.crossing, lambda: world.time)
    return perception


def noisy_perception(cfg: ScenarioConfig, rng: np.random.Generator) -> NoisyPerception:
    """The stereo error model of ``cfg.camera`` and ``cfg.noise`` with the calibration error,
    seen through the disparity it corrupts."""
    n = cfg.noise
    model = StereoErrorModel(
        focal_px=cfg.camera.focal_px, baseline=cfg.camera.baseline,
        sigma_d=n.sigma_d, sigma_u=n.sigma_u,
    )  # fmt: skip
    offset = cfg.camera.focal_px * math.tan(n.calib_yaw) - n.calib_cx_offset
    return NoisyPerception(model, rng, n.calib_baseline_scale, offset)


def make_perception(
    cfg: ScenarioConfig,
    rng: np.random.Generator,
    world: World,
    image_noise: ImageNoise | None = None,
) -> PerceptionStage:
    """The perception stage named by ``cfg.perception``, with its own generator; image noise
    applies to rendered pairs, i.e. stereo perception. Ideal and noisy perception come
    wrapped in :func:`scene_faults`; stereo sees the scene itself."""
    if image_noise is not None and cfg.perception != "stereo":
        raise ConfigError(
            "noise: image noise (image_sigma, shot_gain, blur_sigma, brightness, contrast, gamma,"
            f" jpeg_quality) needs rendered images: --perception stereo, not {cfg.perception!r}"
        )
    if cfg.perception == "ideal":
        return scene_faults(cfg, world, IdealPerception())
    if cfg.perception == "noisy":
        return scene_faults(cfg, world, noisy_perception(cfg, rng))
    if not hasattr(world, "render_stereo"):
        raise ConfigError(
            f"perception: 'stereo' needs a rendering world (--world pybullet), not {cfg.world!r}"
        )
    from stereotrack.sim.stereo_stage import StereoPerception  # imports the PyBullet world

    return StereoPerception(world, cfg.stereo, image_noise, cfg.noise)


@dataclass(frozen=True)
class RunSettings:
    """What the loop needs to know besides its parts: timing, set points, and what the
    summary reports about the run."""

    control_rate: float  # [Hz]
    n_steps: int  # control steps to run
    perception_every: int  # control steps per perception update
    substeps: int  # physics steps per control step
    d_d: float  # [m]
    phi_d: float  # [rad]
    robot: RobotParams
    seed: int
    world: str
    perception: str


@dataclass
class Parts:
    """Everything a run needs, built and validated before anything is written."""

    config: ScenarioConfig
    world: World
    perception: PerceptionStage
    follower: TargetFollower
    speed: SpeedController
    odometry: Odometry
    settings: RunSettings
    faults: Chain | None = None  # timing faults on the estimates (latency, drops, jitter)
    filter: ConstantVelocityKF | None = None


def build(cfg: ScenarioConfig) -> Parts:
    """Build the parts of a run. All randomness comes from one generator seeded by ``cfg.seed``;
    each consumer gets its own child (spawned in a fixed order), so adding a consumer later
    does not change the others' streams. The follower, the PD law and the odometry are the
    compiled laws with one lane (:mod:`stereotrack.sim.engine.single`), the same code the
    model-world kernel runs."""
    perception_rng, noise_rng, scene_rng = generators(cfg.seed)
    image_noise, fault_stages = cfg.noise.build(noise_rng)
    c = cfg.controller
    speed = SpeedController(cfg.robot, c, period=1.0 / cfg.rates.control)
    follower = TargetFollower(
        load_controller(c.distance_fis, "distance_fis"),
        load_controller(c.angle_fis, "angle_fis"),
        c,
    )
    world = make_world(cfg, scene_rng)
    try:
        perception = make_perception(cfg, perception_rng, world, image_noise)
    except Exception:
        world.close()
        raise
    r = cfg.rates
    settings = RunSettings(
        control_rate=r.control,
        n_steps=max(1, round(cfg.duration * r.control)),
        perception_every=r.perception_every,
        substeps=r.substeps,
        d_d=c.d_d,
        phi_d=c.phi_d,
        robot=cfg.robot,
        seed=cfg.seed,
        world=cfg.world,
        perception=cfg.perception,
    )
    return Parts(
        config=cfg,
        world=world,
        perception=perception,
        follower=follower,
        speed=speed,
        odometry=Odometry(cfg.robot),
        settings=settings,
        faults=Chain(fault_stages) if fault_stages else None,
        filter=ConstantVelocityKF(cfg.filter) if cfg.filter.enabled else None,
    )
