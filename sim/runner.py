"""The scenario runner: sense → perceive → decide → actuate, at validated rates.

One short loop (:func:`run`) sequences the parts; each part is a plain object built from the
configuration (:func:`build`): the world (the only owner of the simulator), the perception stage,
the two fuzzy controllers (eq. 17–18) and the PD speed loop (eq. 19–20). The result is a
:class:`RunResult` that knows how to write the run's output folder.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.control.follower import HOLD, SEARCH, TRACK, TargetFollower
from stereotrack.control.fuzzy import FuzzyController, load_fis, shipped_fis_path
from stereotrack.control.pd import SpeedController
from stereotrack.control.robot import Odometry
from stereotrack.perception.kalman import ConstantVelocityKF
from stereotrack.perception.model import IdealPerception, NoisyPerception, StereoErrorModel
from stereotrack.perception.noise import Chain
from stereotrack.perception.scene import CrossingOcclusion, FieldOfView
from stereotrack.sim import metrics
from stereotrack.sim.config import ConfigError, ScenarioConfig
from stereotrack.sim.worlds.model import ModelWorld
from stereotrack.sim.worlds.protocol import World
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath, Sidestep, rectangle_path

COLUMNS = (
    "t", "robot_x", "robot_y", "robot_theta", "v", "omega", "v_ref", "omega_ref",
    "tau_r", "tau_l", "target_x", "target_y", "est_x", "est_y", "est_valid", "e_d", "e_phi",
    "true_x", "true_y", "e_d_true", "e_phi_true", "slip", "mode",
)  # fmt: skip
"""trajectory.csv columns. World frame for robot_* and target_*; est_* in the robot frame
(REP-103), true_x/true_y the ground truth they estimate; e_d/e_phi are what the controllers saw
(eq. 15–16, e_phi positive to the right), *_true the same errors from ground truth (the metrics
use those); slip the axle midpoint's lateral velocity [m/s] (eq. 5 residual, 0 in the model
world); mode what the high-level loop did: 0 track, 1 hold the last estimate, 2 search."""
MODE_CODES = {TRACK: 0, HOLD: 1, SEARCH: 2}

_COL = {name: i for i, name in enumerate(COLUMNS)}
_FLUSH_ROWS = 1024


def make_target(cfg: ScenarioConfig) -> CirclePath | PolylinePath | Sidestep:
    """The human's path from the ``target`` section, with ``scene.sidestep`` if it is on."""
    t = cfg.target
    if t.path == "circle":
        path = CirclePath(t.center, t.radius, t.phase_rate, t.phase0)
    elif t.path == "rectangle":
        path = rectangle_path(t.corner, t.width, t.height, t.speed, t.clockwise)
    else:
        path = PolylinePath(t.waypoints, t.speed, t.pauses, t.loop)
    s = cfg.scene.sidestep
    return Sidestep(path, s.time, s.offset, s.duration, s.ramp) if s.enabled else path


def generators(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The run's generators, children of ``default_rng(seed)`` spawned in a fixed order:
    (perception, noise stages, scene). The scene's was spawned after the first two, so adding
    it left their streams unchanged. The batched engine (:mod:`.batch`) takes its lanes'
    streams from here too."""
    rng = np.random.default_rng(seed)
    perception_rng, noise_rng = rng.spawn(2)
    (scene_rng,) = rng.spawn(1)
    return perception_rng, noise_rng, scene_rng


def load_controller(spec: str, key: str) -> FuzzyController:
    """A shipped fuzzy system name or a .fis path; problems name the config key."""
    path = Path(spec)
    if not path.is_file():
        try:
            path = shipped_fis_path(spec)
        except ValueError as exc:
            raise ConfigError(f"controller.{key}: {exc}") from None
    return load_fis(path)


def make_world(cfg: ScenarioConfig, scene_rng: np.random.Generator | None = None) -> World:
    """The world named by ``cfg.world``; ``scene_rng`` places the clutter (default: the run's
    scene generator, :func:`generators`)."""
    start = (cfg.start.x, cfg.start.y, cfg.start.theta)
    if cfg.world == "model":
        return ModelWorld(cfg.robot.params(), make_target(cfg), start, cfg.rates.physics)
    from stereotrack.sim.worlds.camera import RightCameraError
    from stereotrack.sim.worlds.pybullet import PyBulletWorld, clutter_boxes

    clutter = []
    if cfg.scene.clutter:
        rng = scene_rng if scene_rng is not None else generators(cfg.seed)[2]
        clutter = clutter_boxes(cfg.scene.clutter, cfg.scene.clutter_ring, start[:2], rng)
    return PyBulletWorld(
        cfg.robot.params(),
        make_target(cfg),
        start,
        cfg.rates.physics,
        cfg.scene,
        cfg.camera,
        RightCameraError(**cfg.noise.right_camera_error()),
        clutter,
    )


def scene_faults(cfg: ScenarioConfig, world: World, perception):
    """Analytic perception wrapped in the scene faults that hide the target from it: the
    camera's field of view (``noise.model_fov``) and the crossing occluder
    (``scene.crossing``); perception.scene explains both. Off ⇒ ``perception`` itself."""
    if cfg.noise.model_fov:
        perception = FieldOfView(perception, cfg.camera.hfov)
    if cfg.scene.crossing.enabled:
        perception = CrossingOcclusion(
            perception, cfg.scene.crossing.schedule(), lambda: world.time
        )
    return perception


def make_perception(cfg: ScenarioConfig, rng: np.random.Generator, world: World, image_noise=None):
    """The perception stage named by ``cfg.perception``, with its own generator; image noise
    (a perception.noise.ImageNoise) applies to rendered pairs, i.e. stereo perception. Ideal
    and noisy perception come wrapped in :func:`scene_faults`; stereo sees the scene itself."""
    if image_noise is not None and cfg.perception != "stereo":
        raise ConfigError(
            "noise: image noise (image_sigma, shot_gain, blur_sigma, brightness, contrast, gamma,"
            f" jpeg_quality) needs rendered images: --perception stereo, not {cfg.perception!r}"
        )
    if cfg.perception == "ideal":
        return scene_faults(cfg, world, IdealPerception())
    if cfg.perception == "noisy":
        model = StereoErrorModel(
            cfg.camera.focal_px, cfg.camera.baseline, cfg.noise.sigma_d, cfg.noise.sigma_u
        )
        n = cfg.noise  # the calibration error, seen through the disparity it corrupts
        offset = cfg.camera.focal_px * math.tan(n.calib_yaw) - n.calib_cx_offset
        return scene_faults(cfg, world, NoisyPerception(model, rng, n.calib_baseline_scale, offset))
    if not hasattr(world, "render_stereo"):
        raise ConfigError(
            f"perception: 'stereo' needs a rendering world (--world pybullet), not {cfg.world!r}"
        )
    from stereotrack.sim.stereo_stage import StereoPerception

    return StereoPerception(world, cfg.stereo.pipeline(cfg.noise.sigma_d), image_noise)


@dataclass
class Parts:
    """Everything a run needs, built and validated before anything is written."""

    world: World
    perception: Any
    follower: TargetFollower
    speed: SpeedController
    faults: Chain | None = None  # timing faults on the estimates (latency, drops)


def build(cfg: ScenarioConfig) -> Parts:
    """Build the parts of a run. All randomness comes from one generator seeded by ``cfg.seed``;
    each consumer gets its own child (spawned in a fixed order), so adding a consumer later
    does not change the others' streams."""
    perception_rng, noise_rng, scene_rng = generators(cfg.seed)
    image_noise, fault_stages = cfg.noise.stages().build(noise_rng)
    speed = SpeedController(
        cfg.robot.params(),
        cfg.controller.gains(),
        period=1.0 / cfg.rates.control,
        torque_limit=cfg.controller.torque_limit,
    )
    c = cfg.controller
    follower = TargetFollower(
        load_controller(c.distance_fis, "distance_fis"),
        load_controller(c.angle_fis, "angle_fis"),
        c.d_d,
        c.phi_d,
        c.hold_time,
        c.search_rate,
    )
    world = make_world(cfg, scene_rng)
    try:
        perception = make_perception(cfg, perception_rng, world, image_noise)
    except Exception:
        world.close()
        raise
    return Parts(
        world=world,
        perception=perception,
        follower=follower,
        speed=speed,
        faults=Chain(fault_stages) if fault_stages else None,
    )


class CsvStream:
    """trajectory.csv written in blocks as the run goes: a prefix is always a valid CSV.

    Floats are written with 12 significant digits (sub-nanometre for positions of metres;
    ``repr``'s shortest round-trip form costs three times as much and would dominate a
    model-world run); ``est_valid`` as 0/1. The same run gives the same bytes.
    """

    def __init__(self, path: Path) -> None:
        self._f: TextIO = open(path, "w", newline="\n", encoding="ascii")
        self._f.write(",".join(COLUMNS) + "\n")
        ints = ("est_valid", "mode")
        self._row = ",".join("%d" if c in ints else "%.12g" for c in COLUMNS) + "\n"

    def write(self, rows: list[tuple]) -> None:
        """Rows of floats (and the int ``est_valid``), in COLUMNS order."""
        row = self._row
        self._f.write("".join([row % r for r in rows]))
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclass
class RunResult:
    """A finished (or interrupted) run: its configuration, trajectory and summary."""

    config: ScenarioConfig
    data: np.ndarray
    summary: dict[str, Any]

    def column(self, name: str) -> np.ndarray:
        """One trajectory column by name (see COLUMNS)."""
        return self.data[:, _COL[name]]

    def write_summary(self, out_dir: Path) -> None:
        """summary.json (written last: a complete summary marks a finished run)."""
        text = json.dumps(self.summary, indent=2, sort_keys=True, allow_nan=False) + "\n"
        tmp = out_dir / "summary.json.tmp"
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(out_dir / "summary.json")


def summarize(
    cfg: ScenarioConfig,
    data: np.ndarray,
    perception_rows: np.ndarray | slice,
    *,
    wall_time: float,
    interrupted: bool,
    collisions: int | None,
    renderer: str | None,
) -> dict[str, Any]:
    """summary.json's content (CONTRACT) from the trajectory."""
    col = {name: data[:, i] for name, i in _COL.items()}
    summary: dict[str, Any] = metrics.tracking_metrics(col["t"], col["e_d_true"], col["e_phi_true"])
    seen = data[perception_rows]
    valid = seen[:, _COL["est_valid"]] > 0.5
    summary.update(
        valid_fraction=float(np.mean(valid)) if valid.size else None,
        lost_events=metrics.lost_events(valid),
        torque_rms=metrics.torque_rms(col["tau_r"], col["tau_l"]),
        lateral_slip_max=float(np.max(np.abs(col["slip"]))) if len(data) else None,
        collisions=collisions,
        duration=float(col["t"][-1] + 1.0 / cfg.rates.control) if len(data) else 0.0,
        seed=cfg.seed,
        wall_time=wall_time,
        interrupted=interrupted,
        world=cfg.world,
        perception_mode=cfg.perception,
        renderer=renderer,
        d_d=cfg.controller.d_d,
    )
    if cfg.perception == "ideal":
        summary["perception"] = None
    else:
        ok = seen[valid]
        summary["perception"] = metrics.perception_metrics(
            *(ok[:, _COL[name]] for name in ("est_x", "est_y", "true_x", "true_y"))
        )
    return metrics.finite_or_none(summary)


def run(
    cfg: ScenarioConfig,
    out_dir: Path | None = None,
    *,
    progress: bool = False,
    parts: Parts | None = None,
    observers: tuple = (),
) -> RunResult:
    """Run a scenario; with ``out_dir`` write config.toml, trajectory.csv (streamed) and
    summary.json there (plots are :mod:`.plots`' job).

    Per control step: read the robot's pose and encoder rates; at the perception rate, perceive
    the human (robot frame) and let the :class:`TargetFollower` turn it into v_ref, ω_ref
    (eq. 15–18; without a valid estimate: hold, then search); then the PD law (eq. 19–20) gives
    the torques, held over the physics substeps. NaN never reaches a torque.
    Ctrl-C stops the loop cleanly: what ran is kept and the summary says ``interrupted``.

    ``observers`` (e.g. :class:`.recording.FrameRecorder`) are called at every perception
    update with (t, true target in the robot frame, estimate) and closed at the end; they
    watch, they do not steer.
    """
    parts = parts or build(cfg)
    world, perceive, follower, pd = parts.world, parts.perception, parts.follower, parts.speed
    faults = parts.faults
    rates = cfg.rates
    odometry = Odometry(cfg.robot.params())
    kf = None
    if cfg.filter.enabled:
        f = cfg.filter
        kf = ConstantVelocityKF(f.accel_sigma, f.meas_sigma, f.gate, f.max_coast)
    dt = 1.0 / rates.control
    n_steps = max(1, round(cfg.duration * rates.control))
    every, substeps = rates.perception_every, rates.substeps
    d_d, phi_d = cfg.controller.d_d, cfg.controller.phi_d
    r = cfg.robot.wheel_radius
    k_omega = cfg.robot.wheel_radius / (2.0 * cfg.robot.half_axle)

    stream = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
        stream = CsvStream(out_dir / "trajectory.csv")
    bar = _progress_bar(n_steps, progress)

    rows: list[tuple] = []
    blocks: list[np.ndarray] = []
    est_x = est_y = e_d = e_phi = math.nan
    v_ref = omega_ref = 0.0
    valid = False
    mode = MODE_CODES[follower.mode]
    # bound methods hoisted out of the loop: it runs ~10⁴ times per simulated minute
    robot_pose, wheel_rates, target_position, lateral_slip = (
        world.robot_pose, world.wheel_rates, world.target_position, world.lateral_slip,
    )  # fmt: skip
    apply_torques, step, append = world.apply_torques, world.step, rows.append
    control_rate = rates.control
    wall0 = time.perf_counter()
    with _sigint_flag() as stop:
        for k in range(n_steps):
            if stop:
                break
            t = k / control_rate
            x, y, th = robot_pose()
            phi_r, phi_l = wheel_rates()
            v, omega = r * (phi_r + phi_l) * 0.5, k_omega * (phi_r - phi_l)
            if k:  # dead reckoning over the last period, from the rates at its end
                odometry.update(phi_r, phi_l, dt)
            odom = (odometry.x, odometry.y, odometry.theta)
            tx, ty = target_position()
            xr, yr = to_robot_frame(tx, ty, x, y, th)
            if k % every == 0:
                est_x, est_y, valid = perceive(xr, yr)
                if faults is not None:
                    est_x, est_y, valid = faults(t, (est_x, est_y, valid))
                if kf is not None:
                    est_x, est_y, valid = kf.step_in(t, (est_x, est_y) if valid else None, odom)
                for observe in observers:
                    observe(t, (xr, yr), (est_x, est_y, valid))
                v_ref, omega_ref = follower.update(t, est_x, est_y, valid, odom)
                e_d, e_phi, mode = follower.e_d, follower.e_phi, MODE_CODES[follower.mode]
            tau_r, tau_l = pd(v_ref, omega_ref, v, omega)
            e_d_true, e_phi_true = tracking_errors(xr, yr, d_d, phi_d)
            append(
                (t, x, y, th, v, omega, v_ref, omega_ref, tau_r, tau_l, tx, ty, est_x, est_y,
                 int(valid), e_d, e_phi, xr, yr, e_d_true, e_phi_true, lateral_slip(), mode)
            )  # fmt: skip
            apply_torques(tau_r, tau_l)
            step(substeps)
            if len(rows) == _FLUSH_ROWS:
                blocks.append(_flush(rows, stream))
                rows.clear()
                if bar is not None:
                    bar.update(_FLUSH_ROWS)
        if rows:
            blocks.append(_flush(rows, stream))
        if stream is not None:
            stream.close()
        if bar is not None:
            bar.close()
        for observer in observers:
            observer.close()
        collisions = world.collisions()
        world.close()
        interrupted = bool(stop)
    wall_time = time.perf_counter() - wall0
    data = np.concatenate(blocks) if blocks else np.empty((0, len(COLUMNS)))
    perception_rows = np.arange(0, len(data), every)
    summary = summarize(
        cfg,
        data,
        perception_rows,
        wall_time=wall_time,
        interrupted=interrupted,
        collisions=collisions,
        renderer=world.renderer,
    )
    result = RunResult(cfg, data, summary)
    if out_dir is not None:
        result.write_summary(out_dir)
    return result


def _flush(rows: list[tuple], stream: CsvStream | None) -> np.ndarray:
    """Write a block of rows (if streaming) and return it as an array."""
    if stream is not None:
        stream.write(rows)
    return np.array(rows, dtype=float)


def _progress_bar(n_steps: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", desc="run", leave=False, dynamic_ncols=True)


class _StopFlag:
    """Truthy once Ctrl-C (SIGINT) was received."""

    def __init__(self) -> None:
        self.set = False

    def __bool__(self) -> bool:
        return self.set


@contextlib.contextmanager
def _sigint_flag():
    """Turn Ctrl-C into a flag the loop polls, so it stops between steps with its state and
    output consistent (a KeyboardInterrupt could land mid-write). Outside the main thread the
    default behaviour stays."""
    flag = _StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        flag.set = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
