"""Scenario configuration: one typed, strictly validated object per concern, read from TOML.

A scenario file (``data/scenarios/*.toml``) and a run's ``config.toml`` share this schema; the
latter is the former fully resolved (every default filled in), so running it reproduces the run.
Validation is strict: an unknown key, a wrong type or an out-of-range value is a
:class:`ConfigError` naming the file, the dotted key and the reason.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import pydantic
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from stereotrack.control.pd import PDGains
from stereotrack.control.robot import RobotParams

SCENARIO_DIR = resources.files("stereotrack.data") / "scenarios"
_WHOLE = 1e-9  # tolerance when checking that one rate is a whole multiple of another
Point = Annotated[tuple[float, float], Field(strict=False)]  # TOML gives [x, y] as a list


class ConfigError(ValueError):
    """A configuration problem, as one line: ``file: dotted.key: reason``."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class RobotConfig(_Section):
    """The robot's physical parameters (paper, Section 5); see RobotParams for the symbols."""

    mass: float = Field(3.6, gt=0, description="m [kg]")
    inertia: float = Field(0.1, gt=0, description="I about the axle midpoint [kg·m²]")
    com_offset: float = Field(0.05, ge=0, description="d, CoM ahead of the axle [m]")
    wheel_radius: float = Field(0.05, gt=0, description="r [m]")
    half_axle: float = Field(0.2025, gt=0, description="r_c [m]")

    def params(self) -> RobotParams:
        return RobotParams(**self.model_dump())


class StartConfig(_Section):
    """Initial robot pose in the world frame: x, y [m], theta [rad]; the robot starts at rest."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class RatesConfig(_Section):
    """Loop rates [Hz]: physics ≥ control ≥ perception, each a whole multiple of the next."""

    physics: float = Field(240.0, gt=0, le=100_000)
    control: float = Field(120.0, gt=0)
    perception: float = Field(30.0, gt=0)

    @model_validator(mode="after")
    def _whole_multiples(self) -> RatesConfig:
        for fast, slow in (("physics", "control"), ("control", "perception")):
            ratio = getattr(self, fast) / getattr(self, slow)
            if ratio < 1 - _WHOLE or abs(ratio - round(ratio)) > _WHOLE * ratio:
                raise ValueError(
                    f"{fast} rate {getattr(self, fast)} Hz is not a whole multiple of the "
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


class ControllerConfig(_Section):
    """The high-level fuzzy controllers (eq. 15–18) and the PD speed loop (eq. 19–20).

    ``distance_fis``/``angle_fis`` name a shipped system (``distance``, ``angle``) or a path to a
    ``.fis`` file (relative paths are taken from the scenario file's folder).
    """

    d_d: float = Field(0.0, ge=0, description="desired distance [m] (eq. 15)")
    phi_d: float = Field(0.0, ge=-math.pi, le=math.pi, description="desired bearing [rad]")
    distance_fis: str = "distance"
    angle_fis: str = "angle"
    kpv: float = Field(218.0, gt=0)
    kdv: float = Field(45.0, ge=0)
    kpw: float = Field(181.0, gt=0)
    kdw: float = Field(28.0, ge=0)
    torque_limit: float | None = Field(None, gt=0, description="|τ| per wheel [N·m]; off if unset")
    hold_time: float = Field(0.5, ge=0, description="[s] the last estimate is used when lost")
    search_rate: float = Field(1.0, ge=0, description="[rad/s] turn toward the last bearing")

    def gains(self) -> PDGains:
        return PDGains(kpv=self.kpv, kdv=self.kdv, kpw=self.kpw, kdw=self.kdw)


class CircleTarget(_Section):
    """Eq. 21: centre (1, 1), radius 3, from (4, 1); phase rate 1/3 rad/s = 1 m/s (see targets)."""

    path: Literal["circle"] = "circle"
    center: Point = (1.0, 1.0)
    radius: float = Field(3.0, gt=0)
    phase_rate: float = 1.0 / 3.0
    phase0: float = 0.0


class RectangleTarget(_Section):
    """The paper's rectangle from ``corner`` (the paper's start (0, 0)), counter-clockwise."""

    path: Literal["rectangle"] = "rectangle"
    corner: Point = (0.0, 0.0)
    width: float = Field(4.0, gt=0)
    height: float = Field(3.0, gt=0)
    speed: float = Field(1.0, gt=0)
    clockwise: bool = False


class PolylineTarget(_Section):
    """Waypoints walked at ``speed`` with a dwell time per waypoint, optionally looping."""

    path: Literal["polyline"] = "polyline"
    waypoints: list[Point] = Field(min_length=2)
    speed: float = Field(1.0, gt=0)
    pauses: list[Annotated[float, Field(ge=0)]] | None = None
    loop: bool = False

    @model_validator(mode="after")
    def _pause_count(self) -> PolylineTarget:
        if self.pauses is not None and len(self.pauses) != len(self.waypoints):
            raise ValueError(
                f"pauses has {len(self.pauses)} entries for {len(self.waypoints)} waypoints"
            )
        return self


TargetConfig = Annotated[
    CircleTarget | RectangleTarget | PolylineTarget, Field(discriminator="path")
]
_TARGET_TAGS = {"circle", "rectangle", "polyline"}


class CameraConfig(_Section):
    """The stereo pair on the robot: both cameras share one orientation (a rectified pair), the
    left one at +baseline/2 along the robot's y axis, the right one at −baseline/2.

    ``vfov`` is the vertical field of view [rad]; pixels are square, so f = (height/2)/tan(vfov/2).
    The mount is given in the robot frame (REP-103): ``mount_forward`` ahead of the axle
    midpoint, ``mount_height`` above the floor, ``pitch`` about the robot's y axis (REP-103 sign:
    positive looks down; the default −0.15 rad looks 8.6° up, to see a person's torso from close
    by). The frame rate is ``rates.perception``. ``renderer``: ``auto`` uses PyBullet's EGL
    plugin where a GPU is present and TinyRenderer (CPU) otherwise.
    """

    baseline: float = Field(0.12, gt=0, description="[m]")
    width: int = Field(320, ge=16, le=8192)
    height: int = Field(240, ge=16, le=8192)
    vfov: float = Field(math.radians(45.0), gt=0, lt=math.pi)
    mount_forward: float = Field(0.10, ge=-1.0, le=1.0)
    mount_height: float = Field(0.60, gt=0, le=3.0)
    pitch: float = Field(-0.15, ge=-math.pi / 2, le=math.pi / 2)
    near: float = Field(0.05, gt=0)
    far: float = Field(30.0, gt=0)
    renderer: Literal["auto", "tiny", "egl"] = "auto"

    @model_validator(mode="after")
    def _clip_planes(self) -> CameraConfig:
        if not self.near < self.far:
            raise ValueError(f"near ({self.near}) must be < far ({self.far})")
        return self

    @property
    def focal_px(self) -> float:
        """Focal length f [px]."""
        return 0.5 * self.height / math.tan(0.5 * self.vfov)

    @property
    def hfov(self) -> float:
        """Horizontal field of view [rad]: 2·atan((width/2)/f)."""
        return 2.0 * math.atan(0.5 * self.width / self.focal_px)


PerCamera = Annotated[tuple[float, float], Field(strict=False)]  # [left, right] in TOML


class NoiseConfig(_Section):
    """What degrades perception (perception.noise and perception.model), all off by default
    except the stereo error model's σ's.

    * ``sigma_d`` [px] on the disparity and ``sigma_u`` [px] on the target's image column: the
      analytic stereo error model of ``--perception noisy`` (σ_Z = Z²·σ_d/(f·B)); ``sigma_d`` is
      also the σ the stereo pipeline reports its estimates with.
    * Image noise on the rendered pair (``--perception stereo``): Gaussian ``image_sigma``
      [grey levels], shot noise ``shot_gain`` (σ² = gain·I), ``blur_sigma`` [px], per-camera
      ``brightness`` [grey levels], ``contrast``, ``gamma`` ([left, right]), ``jpeg_quality``
      (0 = off).
    * Timing faults on the estimates (any perception): ``latency_frames`` [camera frames],
      frame drops with rate ``drop_p`` and burst persistence ``drop_burst_p_stay``,
      camera-rate jitter ``jitter_frames`` (each frame delivered U[0, J) frame periods late).
    * Calibration error (PyBullet world): the right camera is *rendered* with its baseline
      scaled by ``calib_baseline_scale``, turned by ``calib_yaw``/``calib_pitch``/``calib_roll``
      [rad] about its optical Y/X/Z axes, its principal point moved by ``calib_cx_offset`` [px];
      perception keeps assuming the nominal calibration.
    * Field of view of analytic perception: with ``model_fov = true`` the ideal and noisy
      stages see the person only within the camera's horizontal field of view
      (``camera.hfov``, from width, height and vfov; perception.scene.FieldOfView), as the
      rendered camera does. Off by default: the paper's cases assume continuous sight. Stereo
      perception has the real field of view of its images and ignores the key.
    """

    sigma_d: float = Field(0.25, ge=0)
    sigma_u: float = Field(0.25, ge=0)
    image_sigma: float = Field(0.0, ge=0)
    shot_gain: float = Field(0.0, ge=0)
    blur_sigma: float = Field(0.0, ge=0)
    brightness: PerCamera = (0.0, 0.0)
    contrast: PerCamera = (1.0, 1.0)
    gamma: PerCamera = (1.0, 1.0)
    jpeg_quality: int = Field(0, ge=0, le=100)
    latency_frames: int = Field(0, ge=0)
    drop_p: float = Field(0.0, ge=0, lt=1)
    drop_burst_p_stay: float = Field(0.0, ge=0, lt=1)
    jitter_frames: float = Field(0.0, ge=0, le=100)
    calib_baseline_scale: float = Field(1.0, gt=0.5, lt=2.0)
    calib_yaw: float = Field(0.0, ge=-0.2, le=0.2)
    calib_pitch: float = Field(0.0, ge=-0.2, le=0.2)
    calib_roll: float = Field(0.0, ge=-0.2, le=0.2)
    calib_cx_offset: float = Field(0.0, ge=-50, le=50)
    model_fov: bool = False

    CALIB_KEYS: ClassVar[tuple[str, ...]] = (
        "calib_baseline_scale", "calib_yaw", "calib_pitch", "calib_roll", "calib_cx_offset",
    )  # fmt: skip

    def right_camera_error(self) -> dict[str, float]:
        """The calibration error's fields, named as sim.camera.RightCameraError takes them."""
        return {k[len("calib_") :]: getattr(self, k) for k in self.CALIB_KEYS}

    def stages(self):
        """The perception.noise.NoiseStages these settings describe."""
        from stereotrack.perception.noise import NoiseStages

        fields = self.model_dump()
        for key in ("sigma_d", "sigma_u", "model_fov", *self.CALIB_KEYS):
            del fields[key]
        return NoiseStages(**fields)


class MatcherSection(_Section):
    """Disparity matcher (OpenCV StereoBM / StereoSGBM) parameters; see perception.stereo."""

    kind: Literal["bm", "sgbm"] = "sgbm"
    num_disparities: int = Field(64, ge=16, le=512, multiple_of=16)
    min_disparity: int = Field(0, ge=-256, le=256)
    block_size: int = Field(5, ge=3, le=51)
    p1: int | None = Field(None, ge=0)
    p2: int | None = Field(None, ge=0)
    uniqueness: int = Field(10, ge=0, le=100)
    speckle_window: int = Field(100, ge=0)
    speckle_range: int = Field(2, ge=0)
    texture_threshold: int = Field(10, ge=0)
    pre_filter_cap: int = Field(31, ge=1, le=63)
    lr_check: int = Field(1, ge=-1)
    mode: Literal["sgbm", "hh", "3way"] = "sgbm"

    @model_validator(mode="after")
    def _odd_block(self) -> MatcherSection:
        if self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd, got {self.block_size}")
        return self


class StereoConfig(_Section):
    """``--perception stereo``: the pipeline of perception.pipeline (its docstring explains the
    point the controller uses); the disparity noise of its error model is ``noise.sigma_d``.
    ``band``, ``match_disparity``, ``max_scale``, ``refine_window``, ``refine_max_pixels``: the
    band search and refinement of perception.pipeline.PipelineConfig; ``band = 0`` with
    ``refine_window = 0`` and ``refine_max_pixels = 0`` is the pre-band (full-range) pipeline.
    ``denoise``: noise-adaptive pre-smoothing (perception.denoise; clean images untouched).
    ``range_cue``, ``silhouette_offset``, ``silhouette_tolerance``: the range from the visible
    surface's disparity or from the silhouette's edges (PipelineConfig explains when each)."""

    detector: Literal["color", "depth", "oracle"] = "color"
    min_pixels: int = Field(150, ge=1)
    border_margin: int = Field(2, ge=0)
    body_width: float = Field(0.45, gt=0, le=2.0)
    body_offset: float = Field(0.09, ge=0, le=1.0)
    roi: bool = True
    band: int = Field(16, ge=0, le=512, multiple_of=16)
    match_disparity: float = Field(16.0, gt=0)
    max_scale: Literal[1, 2, 4, 8] = 4
    refine_window: float = Field(1.0, ge=0)
    refine_max_pixels: int = Field(2000, ge=0)
    denoise: bool = True
    range_cue: Literal["surface", "silhouette"] = "silhouette"
    silhouette_offset: float = Field(0.035, ge=0, le=1.0)
    silhouette_tolerance: float = Field(0.4, gt=0, description="[m]")
    matcher: MatcherSection = MatcherSection()

    def pipeline(self, sigma_d: float):
        """The perception.pipeline.PipelineConfig these settings describe."""
        from stereotrack.perception.stereo.matcher import MatcherConfig
        from stereotrack.perception.stereo.pipeline import PipelineConfig

        fields = self.model_dump()
        return PipelineConfig(
            matcher=MatcherConfig(**fields.pop("matcher")), sigma_d=sigma_d, **fields
        )


class FilterConfig(_Section):
    """The optional constant-velocity Kalman filter (perception.kalman) between perception and
    the controllers; off reproduces the paper's raw-estimate loop."""

    enabled: bool = False
    accel_sigma: float = Field(1.0, gt=0, description="[m/s²] process noise")
    meas_sigma: float = Field(0.05, gt=0, description="[m] measurement noise")
    gate: float = Field(9.21, gt=0, description="squared Mahalanobis distance (χ², 2 dof)")
    max_coast: float = Field(0.5, ge=0, description="[s] prediction through a dropout")


class HumanConfig(_Section):
    """The human proxy of the PyBullet world (the model world's human is a point).

    Sizes [m]. ``collide = false`` makes it visual only, so a robot told to reach d_d = 0 can
    drive through it (the paper's cases). ``gait`` swings its legs as it walks. ``shape``:
    ``round`` (default: an elliptic-cylinder torso of ``width`` × ``depth``, cylinder legs) or
    ``box`` (a box torso and box legs, the proxy before the silhouette range cue).
    """

    height: float = Field(1.7, ge=0.5, le=2.5)
    width: float = Field(0.45, ge=0.1, le=1.5)
    depth: float = Field(0.25, ge=0.05, le=1.0)
    shape: Literal["box", "round"] = "round"
    collide: bool = True
    gait: bool = True


class ObstacleConfig(_Section):
    """Clutter in the PyBullet world: a box (``size`` = [x, y, z] m) or a cylinder
    (``radius``, ``size[2]`` = height) standing on the floor at ``position``, turned by ``yaw``.

    With ``waypoints`` it moves (kinematically, like the human) from ``position`` through them
    at ``speed`` [m/s], looping if ``loop``: an occluder crossing between robot and human.
    ``color`` [r, g, b] in [0, 1]; the human's own hue (about [0.9, 0.35, 0.1]) makes clutter
    that a colour detector can mistake for the person.
    """

    shape: Literal["box", "cylinder"] = "box"
    position: Point
    size: Annotated[tuple[float, float, float], Field(strict=False)] = (0.5, 0.5, 1.0)
    radius: float = Field(0.25, gt=0)
    yaw: float = 0.0
    color: Annotated[tuple[float, float, float], Field(strict=False)] = (0.45, 0.45, 0.5)
    waypoints: list[Point] | None = None
    speed: float = Field(1.0, gt=0)
    loop: bool = True

    @model_validator(mode="after")
    def _positive(self) -> ObstacleConfig:
        if min(self.size) <= 0 or max(self.color) > 1 or min(self.color) < 0:
            raise ValueError("size must be positive and color components within [0, 1]")
        if self.waypoints is not None and len(self.waypoints) < 1:
            raise ValueError("waypoints needs at least one point besides position")
        return self


class SidestepConfig(_Section):
    """The human darts sideways (out of the camera's view) and comes back: a scene fault that
    moves the target itself, so it acts in both worlds (sim.targets.Sidestep).

    From ``time`` [s] the person is displaced by ``offset``·h(t) [m] perpendicular to the
    walking direction at ``time`` (held fixed during the excursion; + = to the walker's left),
    where h rises from 0 to 1 in a raised-cosine ramp of ``ramp`` [s], stays at 1, and falls
    back to 0 in another ``ramp`` so that it is 0 again at ``time + duration``:
    h = (1 − cos(π·s/ramp))/2 on the ramp up, s the time since ``time``. Position and velocity
    are continuous; the peak lateral speed is π·|offset|/(2·ramp). ``ramp = duration/2`` is a
    pure out-and-back bump. ``duration = 0`` (the default) or ``offset = 0`` switches it off.
    Whether perception loses the person is the camera's business: the PyBullet camera sees
    only its field of view; in the model world switch ``noise.model_fov`` on.
    """

    time: float = Field(0.0, ge=0, description="[s] start of the excursion")
    offset: float = Field(0.0, ge=-20.0, le=20.0, description="[m] lateral, + to the left")
    duration: float = Field(0.0, ge=0, description="[s] out, (stay) and back; 0 = off")
    ramp: float = Field(1.0, gt=0, description="[s] each of the two raised-cosine ramps")

    @property
    def enabled(self) -> bool:
        return self.duration > 0 and self.offset != 0

    @model_validator(mode="after")
    def _ramps_fit(self) -> SidestepConfig:
        if self.duration > 0 and 2.0 * self.ramp > self.duration * (1 + _WHOLE):
            raise ValueError(
                f"two ramps of {self.ramp} s do not fit in duration {self.duration} s "
                "(need ramp <= duration/2)"
            )
        return self


class CrossingConfig(_Section):
    """Occluders crossing the line of sight: every ``period`` [s] (0 = off, the default) a
    tall box walks across the line from the camera to the human, at its midpoint,
    perpendicular to it, at ``speed`` [m/s], from the camera's right to its left.

    The box is placed afresh every physics step relative to the current camera and human
    positions, so it always crosses whatever the robot does: its centre is at the midpoint of
    the camera–human segment, moved by s(t) = speed·(t − t_k) along the segment's left normal,
    t_k = ``first`` + k·``period`` (k = 0, 1, …) being the instant it is centred on the line.
    It is on stage while |s| ≤ ``width``/2 + 1 m and parked out of sight otherwise, so
    crossings must not overlap: period ≥ (width + 2 m)/speed. A point target is occluded
    exactly while |t − t_k| ≤ width/(2·speed).

    ``width`` [m] is the box's extent along its motion, ``height`` [m] its height (standing on
    the floor); its thickness along the line of sight is 0.3 m. It is visual only (the robot
    cannot hit it). The PyBullet world renders it (stereo perception loses the person behind it
    as it would); analytic perception (ideal, noisy) is blanked over the same interval by
    perception.scene.CrossingOcclusion — the same schedule, so both worlds blank comparable
    frames. The camera is the axle midpoint in the model world and the stereo pair's midpoint
    (``camera.mount_forward`` ahead of the axle) in the PyBullet world.
    """

    period: float = Field(0.0, ge=0, description="[s] between crossings; 0 = off")
    first: float = Field(5.0, ge=0, description="[s] the first crossing's centre time")
    width: float = Field(0.5, gt=0, le=5.0, description="[m] along the motion")
    speed: float = Field(1.0, gt=0, le=20.0, description="[m/s]")
    height: float = Field(2.2, gt=0, le=5.0, description="[m]")

    @property
    def enabled(self) -> bool:
        return self.period > 0

    @model_validator(mode="after")
    def _no_overlap(self) -> CrossingConfig:
        from stereotrack.perception.scene import CROSSING_MARGIN

        need = (self.width + 2.0 * CROSSING_MARGIN) / self.speed
        if self.period > 0 and self.period < need * (1 - _WHOLE):
            raise ValueError(
                f"period {self.period} s is shorter than one crossing ((width + "
                f"{2 * CROSSING_MARGIN:g} m)/speed = {need:.3g} s): crossings would overlap"
            )
        return self

    def schedule(self):
        """The perception.scene.CrossingSchedule these settings describe."""
        from stereotrack.perception.scene import CrossingSchedule

        return CrossingSchedule(self.period, self.first, self.width, self.speed)


class SceneConfig(_Section):
    """What the world contains besides the robot: the human, clutter, scene faults, and the
    contact friction of the wheels (μ against the floor) and of the passive caster (≈ 0: a
    ball caster that slides freely).

    Scene faults (all off by default; scalar keys, so ``run --set`` and sweep grids vary them):
    ``sidestep`` (the human darts out of view and back, both worlds), ``crossing`` (occluders
    crossing the line of sight, both worlds), and ``clutter``: that many boxes of the person's
    hue and texture, sized like a torso (0.35–0.55 m wide, 0.2–0.3 m deep, 0.6–0.8 m tall) at a
    torso's height (bottom 0.8 m above the floor, a 1.7 m person's hips), turned at random,
    placed uniformly over the area of the ring ``clutter_ring`` = [inner, outer] [m] around the
    robot's start, from a generator spawned off the run's (``seed``; see
    sim.pybullet_world.clutter_boxes). Clutter is visual only (the robot cannot hit it) and,
    like ``human`` and ``obstacles``, exists only in the PyBullet world: the model world has no
    images for it to appear in and ignores it, so one scenario runs in both worlds.
    """

    human: HumanConfig = HumanConfig()
    obstacles: list[ObstacleConfig] = []
    wheel_friction: float = Field(1.0, gt=0, le=5.0)
    caster_friction: float = Field(0.0, ge=0, le=5.0)
    sidestep: SidestepConfig = SidestepConfig()
    crossing: CrossingConfig = CrossingConfig()
    clutter: int = Field(0, ge=0, le=200, description="boxes of the person's hue; 0 = off")
    clutter_ring: Annotated[tuple[float, float], Field(strict=False)] = (6.0, 10.0)

    @field_validator("clutter_ring")
    @classmethod
    def _ring(cls, ring: tuple[float, float]) -> tuple[float, float]:
        inner, outer = ring
        if not (0 <= inner <= outer and outer > 0):
            raise ValueError(f"expected [inner, outer] with 0 <= inner <= outer and outer > 0, "
                             f"got [{inner}, {outer}]")  # fmt: skip
        return ring


class ScenarioConfig(_Section):
    """A whole run: what world, which perception, how long, which seed, and every parameter."""

    name: str = "scenario"
    description: str = ""
    world: Literal["model", "pybullet"] = "model"
    perception: Literal["ideal", "noisy", "stereo"] = "ideal"
    duration: float = Field(60.0, gt=0, le=1e6, description="[s]")
    seed: int = Field(0, ge=0)
    robot: RobotConfig = RobotConfig()
    start: StartConfig = StartConfig()
    rates: RatesConfig = RatesConfig()
    controller: ControllerConfig = ControllerConfig()
    target: TargetConfig = CircleTarget()
    camera: CameraConfig = CameraConfig()
    noise: NoiseConfig = NoiseConfig()
    stereo: StereoConfig = StereoConfig()
    filter: FilterConfig = FilterConfig()
    scene: SceneConfig = SceneConfig()

    def to_toml(self) -> str:
        """The fully resolved configuration as TOML (unset optional values are left out)."""
        return tomli_w.dumps(self.model_dump(mode="json", exclude_none=True))


def _format_loc(loc: tuple) -> str:
    parts = [str(p) for p in loc]
    if len(parts) > 1 and parts[0] == "target" and parts[1] in _TARGET_TAGS:
        del parts[1]
    return ".".join(parts) or "(top level)"


def validate(raw: dict[str, Any], source: str) -> ScenarioConfig:
    """Validate a raw mapping (from TOML) into a ScenarioConfig; errors name ``source``."""
    try:
        return ScenarioConfig.model_validate(raw)
    except pydantic.ValidationError as exc:
        errors = exc.errors()
        first = errors[0]
        msg = first["msg"]
        loc = _format_loc(first["loc"])
        if first["type"] == "extra_forbidden":
            msg = "unknown key"
        elif first["type"] == "union_tag_not_found":
            loc, msg = f"{loc}.path", f"missing; one of {', '.join(sorted(_TARGET_TAGS))}"
        elif "input" in first and first["type"].endswith("_type"):
            msg = f"{msg}, got {first['input']!r}"
        more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
        raise ConfigError(f"{source}: {loc}: {msg}{more}") from None


def parse_override(item: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` (dotted key, TOML value; a bare word is a string) → (key parts, value)."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.d_d=1.0")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    parts = key.split(".")
    if any(not p for p in parts):
        raise ConfigError(f"--set {item!r}: malformed key {key!r}")
    return parts, value


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return a copy of ``raw`` with ``--set`` items applied (nested dicts created as needed)."""
    out = _deep_copy(raw)
    for item in overrides:
        parts, value = parse_override(item)
        node = out
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {item!r}: {p!r} is a value, not a section")
            node = child
        node[parts[-1]] = value
    return out


def _deep_copy(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (``data/scenarios/*.toml``), sorted."""
    return sorted(p.name[:-5] for p in SCENARIO_DIR.iterdir() if p.name.endswith(".toml"))


def scenario_path(name_or_path: str) -> Path:
    """A shipped scenario name or a path to a TOML file → the file's path."""
    if name_or_path in scenario_names():
        return Path(str(SCENARIO_DIR / f"{name_or_path}.toml"))
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"{name_or_path}: no such scenario file")
        return path
    raise ConfigError(
        f"{name_or_path}: not a shipped scenario (try: {', '.join(scenario_names())}) "
        "nor a .toml file"
    )


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; a syntax or encoding problem is a one-line ConfigError naming it."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> ScenarioConfig:
    """Load a shipped scenario or a TOML file, apply ``--set`` overrides, validate.

    Relative ``.fis`` paths are resolved against the scenario file's folder, so the resolved
    configuration works from any working directory.
    """
    path = scenario_path(name_or_path)
    raw = apply_overrides(read_toml(path), overrides or [])
    controller = raw.get("controller")
    if isinstance(controller, dict):
        for key in ("distance_fis", "angle_fis"):
            value = controller.get(key)
            if isinstance(value, str) and not Path(value).is_absolute():
                candidate = path.parent / value
                if candidate.is_file():
                    controller[key] = str(candidate.resolve())
    return validate(raw, str(path))


def scenario_description(name: str) -> str:
    """The one-line description of a shipped scenario (its ``description`` key)."""
    return str(read_toml(scenario_path(name)).get("description", ""))
