"""What a world holds besides the robot (section ``[scene]``): the human proxy, obstacles,
clutter, the scene faults, and the contact friction. The model world has no images for most of
it to appear in and ignores what it cannot represent, so one scenario runs in both worlds."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, StrictBool, StrictFloat, StrictInt, field_validator, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.scene import CrossingSchedule
from stereotrack.sim.params import PARAMS
from stereotrack.sim.worlds.people import PersonParams
from stereotrack.sim.worlds.room import RoomParams
from stereotrack.sim.worlds.targets import PathConfig, Point, SidestepParams

Size3 = tuple[StrictFloat, StrictFloat, StrictFloat]
Color = tuple[
    Annotated[StrictFloat, Field(ge=0, le=1)],
    Annotated[StrictFloat, Field(ge=0, le=1)],
    Annotated[StrictFloat, Field(ge=0, le=1)],
]


HumanShape = Literal["humanoid", "round", "box"]
"""The target's body: a dressed, walking humanoid, or one of the two geometric proxies."""


@dataclass(frozen=True, config=PARAMS)
class HumanParams(PersonParams):
    """The target's body in the PyBullet world (section ``[scene.human]``; the model world's
    people are points): a person (height, build, clothing, collisions) and its ``shape``.

    ``humanoid`` is the walking, dressed humanoid; ``round`` (an elliptic-cylinder torso of
    ``width`` × ``depth``, cylinder legs swinging with ``gait``) and ``box`` (a box torso and
    box legs) are the uniformly orange proxies of the colour detector, ``height`` tall
    (1.7 m when unset). ``collide = false`` makes the body visual only, so a robot told to
    reach d_d = 0 can drive through it (the paper's cases)."""

    shape: HumanShape = "humanoid"
    width: StrictFloat = Field(0.45, ge=0.1, le=1.5, description="[m] proxy shoulder width")
    depth: StrictFloat = Field(0.25, ge=0.05, le=1.0, description="[m] proxy chest depth")
    gait: StrictBool = Field(True, description="[-] the proxy swings its legs as it walks")


@dataclass(frozen=True, config=PARAMS)
class DistractorParams(PersonParams):
    """Someone else in the scene (``[[scene.people]]``): a person walking their own ``route``
    (a path like the target's: ``{path = "polyline", waypoints = [...], speed = ...}``;
    circle and rectangle too). They walk through other people's paths as scripted, but wait
    rather than walk into the robot."""

    route: PathConfig = Field(description="the person's path, world frame")


@dataclass(frozen=True, config=PARAMS)
class ObstacleParams:
    """An obstacle standing on the floor (``[[scene.obstacles]]``): a box (``size`` = [x, y, z])
    or a cylinder (``radius``, ``size[2]`` = height) at ``position``, turned by ``yaw``. With
    ``waypoints`` it moves kinematically from ``position`` through them at ``speed``, looping
    if ``loop``: an occluder crossing between robot and human. ``color`` is RGB in [0, 1]; the
    proxy's own hue (about [0.9, 0.35, 0.1]) makes clutter a colour detector mistakes for it.
    """

    position: Point = Field(description="[m] world frame")
    shape: Literal["box", "cylinder"] = "box"
    size: Size3 = Field((0.5, 0.5, 1.0), description="[m] [x, y, z]")
    radius: StrictFloat = Field(0.25, gt=0, description="[m] cylinder")
    yaw: StrictFloat = Field(0.0, description="[rad]")
    color: Color = (0.45, 0.45, 0.5)
    waypoints: list[Point] | None = Field(None, min_length=1, description="[m]")
    speed: StrictFloat = Field(1.0, gt=0, description="[m/s] along the waypoints")
    loop: StrictBool = True

    @field_validator("size")
    @classmethod
    def _positive_size(cls, size: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(size) <= 0:
            raise ValueError(f"must be positive, got {list(size)}")
        return size


@dataclass(frozen=True, config=PARAMS)
class CrossingParams(CrossingSchedule):
    """Occluders crossing the line of sight (``[scene.crossing]``, off unless ``period`` > 0):
    every ``period`` a tall box walks across the line from the camera to the human, at its
    midpoint, perpendicular to it, from the camera's right to its left, placed afresh every
    physics step relative to the current camera and human positions so that it always crosses
    whatever the robot does (:class:`~stereotrack.perception.scene.CrossingSchedule` gives the
    timing). Its thickness along the line of sight is 0.3 m and it is visual only. Analytic
    perception (ideal, noisy) is blanked over the same intervals, so both worlds blank
    comparable frames."""

    height: StrictFloat = Field(2.2, gt=0, le=5.0, description="[m] standing on the floor")


@dataclass(frozen=True, config=PARAMS)
class SceneParams:
    """Everything in the world besides the robot: the target's body (``human``), other people
    (``people``, ids 1, 2, … in their order), the room round them (``room``), obstacles.
    ``clutter``: that many boxes of the proxy's
    hue and texture, sized like a torso, at a torso's height, turned at random, placed
    uniformly over the ring ``clutter_ring`` = [inner, outer] around the robot's start from the
    run's scene generator; visual only, PyBullet only. ``wheel_friction`` is μ between the
    wheels and the floor, ``caster_friction`` that of the passive ball casters (≈ 0: they
    slide as a ball caster rolls)."""

    human: HumanParams = Field(default_factory=HumanParams)
    people: list[DistractorParams] = Field(default_factory=list)
    room: RoomParams = Field(default_factory=RoomParams)
    obstacles: list[ObstacleParams] = Field(default_factory=list)
    wheel_friction: StrictFloat = Field(1.0, gt=0, le=5.0, description="[-] μ")
    caster_friction: StrictFloat = Field(0.0, ge=0, le=5.0, description="[-] μ")
    sidestep: SidestepParams = Field(default_factory=SidestepParams)
    crossing: CrossingParams = Field(default_factory=CrossingParams)
    clutter: StrictInt = Field(0, ge=0, le=200, description="[-] boxes; 0 = off")
    clutter_ring: tuple[StrictFloat, StrictFloat] = Field(
        (6.0, 10.0), description="[m] [inner, outer] radius around the start"
    )

    @model_validator(mode="after")
    def _ring(self) -> SceneParams:
        inner, outer = self.clutter_ring
        if not (0 <= inner <= outer and outer > 0):
            raise ValueError(
                f"clutter_ring: expected [inner, outer] with 0 <= inner <= outer and outer > 0, "
                f"got [{inner}, {outer}]"
            )
        return self
