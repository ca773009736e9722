"""The scenario schema: a whole run's configuration, composed of the parameter classes of the
modules that use them (the robot's, the controllers', perception's, the world's), so each
default and each rule is written once, where it is used. Only the keys that belong to the run
itself (world, perception, duration, seed, start pose, rates, switches) are defined here.

A scenario file (``data/scenarios/*.toml``) and a run's ``config.toml`` share this schema; the
latter is the former fully resolved (every default filled in), so running it reproduces the run.
"""

from __future__ import annotations

from typing import Literal

import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    field_validator,
    model_validator,
)
from pydantic.dataclasses import dataclass

from stereotrack.control.follower import FollowerParams, SafetyParams
from stereotrack.control.pd import SpeedLoopParams
from stereotrack.control.robot import RobotParams
from stereotrack.perception.kalman import KalmanParams
from stereotrack.perception.model import DisparityNoise
from stereotrack.perception.noise import NoiseStages
from stereotrack.perception.people.analytic import AnalyticPeopleParams
from stereotrack.perception.people.appearance import AppearanceParams
from stereotrack.perception.people.pipeline import PeoplePipelineParams
from stereotrack.perception.people.track import IdentityParams, TrackerParams
from stereotrack.perception.stereo.pipeline import PipelineConfig
from stereotrack.sim.params import PARAMS
from stereotrack.sim.worlds.camera import CalibrationError, CameraParams
from stereotrack.sim.worlds.scene import SceneParams
from stereotrack.sim.worlds.targets import PATH_TAGS, CirclePath, PathConfig

WorldName = Literal["model", "pybullet"]
"""``model``: the paper's equations (fast, analytic perception); ``pybullet``: the simulated
robot, people and rendered stereo camera."""
PerceptionName = Literal["ideal", "noisy", "stereo"]
"""``ideal``: ground truth; ``noisy``: ground truth through the stereo error model; ``stereo``:
the stereo pipeline on rendered images (PyBullet world)."""

_WHOLE = 1e-9  # tolerance when checking that one rate is a whole multiple of another
_MAX_RATIO = 1e6  # the most faster steps per slower one (physics per control, control per frame)


@dataclass(frozen=True, config=PARAMS)
class StartConfig:
    """Initial robot pose in the world frame; the robot starts at rest."""

    x: StrictFloat = Field(0.0, description="[m]")
    y: StrictFloat = Field(0.0, description="[m]")
    theta: StrictFloat = Field(0.0, description="[rad] heading, CCW from world +x")


@dataclass(frozen=True, config=PARAMS)
class RatesConfig:
    """Loop rates: physics ≥ control ≥ perception, each a whole multiple of the next."""

    physics: StrictFloat = Field(240.0, gt=0, le=100_000, description="[Hz]")
    control: StrictFloat = Field(120.0, gt=0, description="[Hz]")
    perception: StrictFloat = Field(30.0, gt=0, description="[Hz] also the camera frame rate")

    @model_validator(mode="after")
    def _whole_multiples(self) -> RatesConfig:
        for fast, slow in (("physics", "control"), ("control", "perception")):
            ratio = getattr(self, fast) / getattr(self, slow)
            if ratio > _MAX_RATIO:  # a step count the loops cannot hold
                raise ValueError(
                    f"{slow}: {getattr(self, slow)} Hz is more than {_MAX_RATIO:.0e} times "
                    f"slower than the {fast} rate {getattr(self, fast)} Hz"
                )
            if ratio < 1 - _WHOLE or abs(ratio - round(ratio)) > _WHOLE * ratio:
                raise ValueError(
                    f"{fast}: {getattr(self, fast)} Hz is not a whole multiple of the "
                    f"{slow} rate {getattr(self, slow)} Hz"
                )
        return self

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.physics / self.control)

    @property
    def perception_every(self) -> int:
        """Control steps per perception update."""
        return round(self.control / self.perception)


@dataclass(frozen=True, config=PARAMS)
class ControllerConfig(SafetyParams, SpeedLoopParams, FollowerParams):
    """The high-level fuzzy controllers (eq. 15–18), the safety stop and the PD speed loop
    (eq. 19–20); ``kind`` replaces the high-level controllers by a class of your own
    (:mod:`stereotrack.control.observation`), which then drives the same PD loop.
    ``distance_fis``/``angle_fis`` name a shipped system (``distance``, ``angle``) or a path to
    a ``.fis`` file (relative paths are taken from the scenario file's folder)."""

    distance_fis: StrictStr = "distance"
    angle_fis: StrictStr = "angle"
    kind: StrictStr = Field(
        "paper",
        description='"paper" (the fuzzy controllers above) or "module:Class", a class of your own',
    )

    @field_validator("kind")
    @classmethod
    def _kind(cls, kind: str) -> str:
        if kind == "paper":
            return kind
        module, sep, name = kind.partition(":")
        if not (sep and name.isidentifier() and all(p.isidentifier() for p in module.split("."))):
            raise ValueError(f'{kind!r} is neither "paper" nor "module:Class"')
        return kind


@dataclass(frozen=True, config=PARAMS)
class NoiseConfig(NoiseStages, CalibrationError, DisparityNoise):
    """What degrades perception: the stereo error model's σ's (``--perception noisy``, and the
    σ the stereo pipeline reports), image noise on the rendered pair and timing faults on the
    estimates, and a calibration error of the rendered right camera that perception does not
    know about. With ``model_fov`` the ideal and noisy stages see the person only within the
    camera's horizontal field of view, as the rendered camera does (off by default: the
    paper's cases assume continuous sight; stereo perception has its images' real field of
    view and ignores the key). ``people``: how analytic perception (ideal, noisy) sees people
    when the tracker runs (range, misses, occlusion, appearance confusion)."""

    model_fov: StrictBool = False
    people: AnalyticPeopleParams = Field(default_factory=AnalyticPeopleParams)


@dataclass(frozen=True, config=PARAMS)
class FilterConfig(KalmanParams):
    """The optional constant-velocity Kalman filter between perception and the controllers;
    off reproduces the paper's raw-estimate loop."""

    enabled: StrictBool = False


@dataclass(frozen=True, config=PARAMS)
class TrackerConfig(TrackerParams):
    """Following one person among several: every person is detected and tracked, and the
    target is the tracked person chosen at the start (the confirmed person nearest the optical
    axis within ``identity.select_range``) and kept by motion and appearance. Off: the single-
    target perception of the paper's cases (one point, or the colour/depth/oracle detector of
    the stereo pipeline)."""

    enabled: StrictBool = True
    identity: IdentityParams = Field(default_factory=IdentityParams)
    appearance: AppearanceParams = Field(default_factory=AppearanceParams)


TargetConfig = PathConfig
TARGET_TAGS = PATH_TAGS


class ScenarioConfig(BaseModel):
    """A whole run: what world, which perception, how long, which seed, and every parameter."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: StrictStr = "scenario"
    description: StrictStr = ""
    world: WorldName = "model"
    perception: PerceptionName = "ideal"
    duration: StrictFloat = Field(60.0, gt=0, le=1e6, description="[s] simulated")
    seed: StrictInt = Field(0, ge=0, description="seed of the run's random generator")
    robot: RobotParams = Field(default_factory=RobotParams)
    start: StartConfig = Field(default_factory=StartConfig)
    rates: RatesConfig = Field(default_factory=RatesConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    target: TargetConfig = Field(default_factory=CirclePath)
    camera: CameraParams = Field(default_factory=CameraParams)
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
    stereo: PipelineConfig = Field(default_factory=PipelineConfig)
    stereo_people: PeoplePipelineParams = Field(default_factory=PeoplePipelineParams)
    filter: FilterConfig = Field(default_factory=FilterConfig)
    tracker: TrackerConfig = Field(default_factory=TrackerConfig)
    scene: SceneParams = Field(default_factory=SceneParams)

    @field_validator("name")
    @classmethod
    def _plain_name(cls, name: str) -> str:
        # the name becomes part of the default output folder: no path, no control characters
        if not 0 < len(name) <= 100:
            raise ValueError("1 to 100 characters")
        if name.startswith(".") or any(c in "/\\" or not c.isprintable() for c in name):
            raise ValueError("no '/', '\\', leading '.' or control characters")
        return name

    @model_validator(mode="after")
    def _stereo_needs_images(self) -> ScenarioConfig:
        if self.perception == "stereo" and self.world != "pybullet":
            raise ValueError(
                f"perception: 'stereo' needs a rendering world (world = \"pybullet\"), not "
                f"{self.world!r}"
            )
        return self

    def to_toml(self) -> str:
        """The fully resolved configuration as TOML (unset optional values are left out)."""
        return tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))
