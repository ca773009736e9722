"""Configuration → objects: the one place that reads a scenario's schema and builds what a run
is made of (the world, the perception stage, the controllers, the timing faults, the filter)
from the parameter objects it holds, with the run's random generators. Everything else takes
those objects, never the schema."""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stereotrack.control import follower as reference
from stereotrack.control.fuzzy import FuzzyController, shipped_fis_path
from stereotrack.control.robot import RobotParams
from stereotrack.perception.kalman import ConstantVelocityKF, make_filter
from stereotrack.perception.model import IdealPerception, NoisyPerception, StereoErrorModel
from stereotrack.perception.noise import Chain, ImageNoise
from stereotrack.perception.people.analytic import AnalyticPeople
from stereotrack.perception.people.track import PeopleTracker
from stereotrack.perception.scene import CrossingOcclusion, FieldOfView
from stereotrack.perception.stage import PerceptionStage
from stereotrack.sim.config.schema import ScenarioConfig
from stereotrack.sim.engine.single import Odometry, SpeedController, TargetFollower
from stereotrack.sim.errors import ConfigError
from stereotrack.sim.fis_cache import load_fis_cached
from stereotrack.sim.people_stage import AnalyticPeopleStage
from stereotrack.sim.worlds.crowd import crowd_routes
from stereotrack.sim.worlds.model import ModelWorld, PeopleModelWorld
from stereotrack.sim.worlds.people import Person, PersonParams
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


def crowd_generator(seed: int) -> np.random.Generator:
    """The crowd's routes' generator: the fourth child of ``default_rng(seed)`` (after
    :func:`generators`' three, whose streams it leaves unchanged)."""
    return np.random.default_rng(seed).spawn(4)[3]


def controller_generator(seed: int) -> np.random.Generator:
    """A user's controller's generator: the fifth child of ``default_rng(seed)`` (after
    :func:`generators`' three and :func:`crowd_generator`'s, whose streams it leaves alone)."""
    return np.random.default_rng(seed).spawn(5)[4]


class ControllerError(RuntimeError):
    """A user's controller failed while the run was going: one line naming its class."""


def make_user_controller(cfg: ScenarioConfig):
    """The class named by ``controller.kind = "module:Class"`` built as ``Class(config, rng)``
    (None for ``"paper"``); an import or construction problem is a :class:`ConfigError`."""
    kind = cfg.controller.kind
    if kind == "paper":
        return None
    module_name, _, class_name = kind.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise ConfigError(
            f"controller.kind: cannot import {module_name!r}: {type(exc).__name__}: {exc}"
        ) from None
    cls = getattr(module, class_name, None)
    if not callable(cls):
        raise ConfigError(f"controller.kind: module {module_name!r} has no class {class_name!r}")
    try:
        controller = cls(cfg, controller_generator(cfg.seed))
    except Exception as exc:
        raise ConfigError(
            f"controller.kind: {kind}(config, rng) failed: {type(exc).__name__}: {exc}"
        ) from None
    if not callable(controller):
        raise ConfigError(f"controller.kind: a {kind} is not callable as controller(obs)")
    return controller


def scene_people(cfg: ScenarioConfig) -> list[Person]:
    """The people besides the target, by id from 1: ``[[scene.people]]`` in order, then the
    ``[scene.crowd]`` walkers (their routes drawn from :func:`crowd_generator`)."""
    people = [Person(d.route, d) for d in cfg.scene.people]
    crowd = cfg.scene.crowd
    if crowd.count:
        start = (cfg.start.x, cfg.start.y)
        routes = crowd_routes(crowd, make_target(cfg), start, crowd_generator(cfg.seed))
        people += [Person(route, PersonParams()) for route in routes]
    return people


def make_target(cfg: ScenarioConfig) -> TargetPath:
    """The human's path (``target``), with ``scene.sidestep`` if it is on."""
    s = cfg.scene.sidestep
    return Sidestep(cfg.target, s) if s.enabled else cfg.target


def load_controller(spec: str, key: str) -> FuzzyController:
    """A shipped fuzzy system name or a .fis path; problems name the config key."""
    path = Path(spec)
    try:
        return load_fis_cached(path if path.is_file() else shipped_fis_path(spec))
    except ValueError as exc:  # FisError: an unknown name, a missing or malformed file
        raise ConfigError(f"controller.{key}: {exc}") from None


def with_people(cfg: ScenarioConfig) -> bool:
    """Whether the run has people to track or to show: the tracker is on, or the scene has
    distractors or a room."""
    s = cfg.scene
    return cfg.tracker.enabled or bool(s.people) or s.crowd.count > 0 or s.room.layout != "none"


def make_world(cfg: ScenarioConfig, scene_rng: np.random.Generator | None = None) -> World:
    """The world named by ``cfg.world``; ``scene_rng`` places the clutter, dresses the people
    and furnishes the room (default: the run's scene generator, :func:`generators`)."""
    start = (cfg.start.x, cfg.start.y, cfg.start.theta)
    target = make_target(cfg)
    distractors = scene_people(cfg)
    if cfg.world == "model":
        if not with_people(cfg):
            return ModelWorld(cfg.robot, target, start, cfg.rates.physics)
        people = [Person(target, cfg.scene.human), *distractors]
        return PeopleModelWorld(cfg.robot, target, start, cfg.rates.physics, people)
    # the PyBullet world is imported only when used: pybullet is slow to import
    from stereotrack.sim.worlds.pybullet import PyBulletWorld, clutter_boxes

    rng = scene_rng if scene_rng is not None else generators(cfg.seed)[2]
    clutter = []
    if cfg.scene.clutter:
        clutter = clutter_boxes(cfg.scene.clutter, cfg.scene.clutter_ring, start[:2], rng)
    human = cfg.scene.human
    return PyBulletWorld(
        cfg.robot, target, start, cfg.rates.physics, cfg.scene, cfg.camera, cfg.noise, clutter,
        humanoid=human if human.shape == "humanoid" else None, people=distractors,
        room=cfg.scene.room, rng=rng,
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
    odometry: Odometry | None = None,
) -> PerceptionStage:
    """The perception stage named by ``cfg.perception``, with its own generator; image noise
    applies to rendered pairs, i.e. stereo perception. Ideal and noisy perception come
    wrapped in :func:`scene_faults`; stereo sees the scene itself. With the tracker on,
    everyone is detected and tracked and the stage reports the tracker's target."""
    if image_noise is not None and cfg.perception != "stereo":
        raise ConfigError(
            "noise: image noise (image_sigma, shot_gain, blur_sigma, brightness, contrast, gamma,"
            f" jpeg_quality) needs rendered images: --perception stereo, not {cfg.perception!r}"
        )
    if cfg.tracker.enabled:
        return make_people_perception(cfg, rng, world, image_noise, odometry or Odometry(cfg.robot))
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


def make_tracker(cfg: ScenarioConfig) -> PeopleTracker:
    """The multi-person tracker of ``[tracker]``."""
    tr = cfg.tracker
    return PeopleTracker(tr, tr.identity, tr.appearance)


def make_people_perception(
    cfg: ScenarioConfig,
    rng: np.random.Generator,
    world: World,
    image_noise: ImageNoise | None,
    odometry: Odometry,
) -> PerceptionStage:
    """Everyone detected and tracked (``tracker.enabled``): analytically for ideal and noisy
    perception (ideal: without noise), from the rendered pair's geometry for stereo
    (``[stereo_people]``)."""
    if cfg.perception == "stereo":
        if not hasattr(world, "render_stereo"):
            raise ConfigError(
                "perception: 'stereo' needs a rendering world (--world pybullet), "
                f"not {cfg.world!r}"
            )
        from stereotrack.sim.stereo_stage import StereoPeopleStage  # imports the PyBullet world

        tr = cfg.tracker
        return StereoPeopleStage(
            world, cfg.stereo_people, make_tracker(cfg), odometry, cfg.controller, tr.appearance,
            image_noise,
        )  # fmt: skip
    noise = cfg.noise
    ideal = cfg.perception == "ideal"
    model = StereoErrorModel(
        focal_px=cfg.camera.focal_px, baseline=cfg.camera.baseline,
        sigma_d=0.0 if ideal else noise.sigma_d, sigma_u=0.0 if ideal else noise.sigma_u,
    )  # fmt: skip
    seen = dataclasses.replace(noise.people, footprint_sigma=0.0) if ideal else noise.people
    # the calibration error, as for a single target (ideal perception has none)
    scale = 1.0 if ideal else noise.calib_baseline_scale
    offset = (
        0.0 if ideal else cfg.camera.focal_px * math.tan(noise.calib_yaw) - noise.calib_cx_offset
    )
    detector = AnalyticPeople(
        seen, model, cfg.camera.hfov, rng, 0, cfg.tracker.appearance, scale, offset
    )
    look = [cfg.scene.human, *(p.params for p in scene_people(cfg))]
    for pid, person in enumerate(look):
        if person.same_clothes_as is not None:  # a look-alike in the scene looks alike here too
            detector.dress(pid, detector.clothing(person.same_clothes_as))
    radii = [p.radius for p in look]
    return AnalyticPeopleStage(
        world, detector, make_tracker(cfg), odometry, radii, cfg.controller, cfg.scene.crossing
    )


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
    radii: list[float]  # [m] each person's body radius, by id
    hfov: float  # [rad] the camera's horizontal field of view
    range_max: float  # [m] farthest a person counts as visible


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
    controller: object | None = None  # a user's controller (controller.kind), else the follower


def build(cfg: ScenarioConfig) -> Parts:
    """Build the parts of a run. All randomness comes from one generator seeded by ``cfg.seed``;
    each consumer gets its own child (spawned in a fixed order), so adding a consumer later
    does not change the others' streams. The follower, the PD law and the odometry are the
    compiled laws with one lane (:mod:`stereotrack.sim.engine.single`), the same code the
    model-world kernel runs; with people, the follower is the reference one
    (:class:`stereotrack.control.follower.TargetFollower`) with the safety stop, which the
    kernel does not have."""
    perception_rng, noise_rng, scene_rng = generators(cfg.seed)
    image_noise, fault_stages = cfg.noise.build(noise_rng)
    c = cfg.controller
    speed = SpeedController(cfg.robot, c, period=1.0 / cfg.rates.control)
    distance = load_controller(c.distance_fis, "distance_fis")
    angle = load_controller(c.angle_fis, "angle_fis")
    if cfg.tracker.enabled:  # the safety stop needs perception that sees people
        follower = reference.TargetFollower(distance, angle, c, c)
    else:
        follower = TargetFollower(distance, angle, c)
    odometry = Odometry(cfg.robot)
    user = make_user_controller(cfg)
    world = make_world(cfg, scene_rng)
    try:
        perception = make_perception(cfg, perception_rng, world, image_noise, odometry)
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
        radii=[p.radius for p in (cfg.scene.human, *(q.params for q in scene_people(cfg)))],
        hfov=cfg.camera.hfov,
        range_max=cfg.noise.people.range_max,
    )
    return Parts(
        config=cfg,
        world=world,
        perception=perception,
        follower=follower,
        speed=speed,
        odometry=odometry,
        settings=settings,
        faults=Chain(fault_stages) if fault_stages else None,
        filter=make_filter(cfg.filter) if cfg.filter.enabled else None,
        controller=user,
    )
