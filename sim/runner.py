"""The scenario runner: sense → perceive → decide → actuate, at the configured rates.

:func:`run` sequences the parts that :func:`stereotrack.sim.build.build` made from a
configuration. A model-world run that the compiled kernel covers
(:func:`stereotrack.sim.engine.lanes.unsupported_reason`) runs there as one lane — the same code
path as a sweep's batch of many; every other run (the PyBullet world, stereo perception, the
Kalman filter, jitter, observers) goes through the Python loop below, which calls the same
compiled laws (the follower, the PD law, the odometry, the running metrics) with one lane. The
result is a :class:`~stereotrack.sim.results.RunResult`; with an output folder the run writes
config.toml, a streamed trajectory.csv and summary.json there. The summary comes from running
metrics: the loop keeps no trajectory unless asked to.
"""

from __future__ import annotations

import math
import time
from collections.abc import Generator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stereotrack.control.follower import SEARCH, TRACK
from stereotrack.control.observation import Observation
from stereotrack.sim import metrics
from stereotrack.sim.build import ControllerError, Parts, with_people
from stereotrack.sim.engine import lanes as engine
from stereotrack.sim.engine.csv import write_rows
from stereotrack.sim.engine.laws import robot_frame, tracking_errors  # the kernel's
from stereotrack.sim.engine.single import RunningMetrics
from stereotrack.sim.errors import DivergedError
from stereotrack.sim.people_log import PeopleLog
from stereotrack.sim.results import COLUMNS, MODE_CODES, RunResult
from stereotrack.sim.stop import sigint_flag

__all__ = ["ControllerError", "Observation", "RunResult", "loop", "run"]

assert len(COLUMNS) == 24  # the row tuple in run() below is written in this order

_FLUSH_ROWS = 1024


def run(
    parts: Parts,
    out_dir: Path | None = None,
    *,
    progress: bool = False,
    observers: tuple = (),
    keep_trajectory: bool = False,
) -> RunResult:
    """Run the parts of a scenario; with ``out_dir`` write config.toml, trajectory.csv
    (streamed) and summary.json there (plots are :mod:`~stereotrack.sim.output.plots`' job);
    ``keep_trajectory`` also keeps the rows in ``RunResult.data``.

    Per control step: read the robot's pose and encoder rates; at the perception rate, perceive
    the human (robot frame) and let the follower turn it into v_ref, ω_ref (eq. 15–18; without
    a valid estimate: hold, then search); then the PD law (eq. 19–20) gives the torques, held
    over the physics substeps. NaN never reaches a torque.
    Ctrl-C stops the loop cleanly: what ran is kept and the summary says ``interrupted``.

    ``observers`` (e.g. :class:`~stereotrack.sim.output.recording.FrameRecorder`) are called
    at every perception update with (t, true target in the robot frame, estimate) and closed
    at the end; they watch, they do not steer.
    """
    if not observers and engine.unsupported_reason(parts.config) is None:
        result = _run_kernel(parts, out_dir, progress, keep_trajectory)
        if result is not None:
            return result
    return _run_loop(parts, out_dir, progress, observers, keep_trajectory)


def _run_kernel(parts: Parts, out_dir: Path | None, progress: bool, keep: bool) -> RunResult | None:
    """The run as one lane of the compiled model world; None if it went non-finite (the
    Python loop then raises the reference's error)."""
    cfg, follower = parts.config, parts.follower
    bar = _progress_bar(parts.settings.n_steps, progress)
    try:
        with sigint_flag() as stop:
            (result,), _ = engine.run(
                [cfg], follower.distance, follower.angle, [out_dir], keep_data=keep,
                stop=lambda: bool(stop), progress=None if bar is None else bar.update,
            )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    if result is None:
        return None
    parts.world.close()
    if out_dir is not None:
        result.trajectory = out_dir / "trajectory.csv"
    return result


def _run_loop(
    parts: Parts, out_dir: Path | None, progress: bool, observers: tuple, keep: bool
) -> RunResult:
    """The Python loop driven by the run's own controller: the paper's follower, or the user's
    class of ``controller.kind``."""
    steps = loop(parts, out_dir, progress=progress, observers=observers, keep_trajectory=keep)
    c = parts.config.controller
    if parts.controller is None:
        decide = _paper_decision(parts.follower)
    else:
        decide = _user_decision(parts.controller, c.kind, c.d_d, c.phi_d)
    try:
        obs = next(steps)
        while True:
            obs = steps.send(decide(obs))
    except StopIteration as done:
        return done.value
    finally:
        steps.close()  # after a failure: the rows so far on disk, the world closed


def _paper_decision(follower):
    """The paper's follower as the loop's controller: (v_ref, ω_ref, e_d, e_φ, mode code).
    The reference follower (with the tracker) takes the safety stop's clearance and the
    tracker's velocity; the compiled one (no tracker) has neither."""
    with_safety = hasattr(follower, "safety")

    def decide(obs: Observation) -> tuple:
        if with_safety:
            follower.update(obs.t, obs.x, obs.y, obs.valid, obs.odom, obs.clearance,
                            obs.target_velocity)  # fmt: skip
        else:
            follower.update(obs.t, obs.x, obs.y, obs.valid, obs.odom)
        return (follower.v_ref, follower.omega_ref, follower.e_d, follower.e_phi,
                MODE_CODES[follower.mode])  # fmt: skip

    return decide


def _user_decision(controller, kind: str, d_d: float, phi_d: float):
    """A user's controller as the loop's controller; e_d and e_φ are those of the estimate
    against the set points d_d, φ_d (NaN when there is none) and the mode is track or search
    by its validity. Whatever it raises or returns that is not two finite numbers stops the
    run with one line naming it."""

    def decide(obs: Observation) -> tuple:
        try:
            out = controller(obs)
        except Exception as exc:
            raise ControllerError(
                f"controller {kind} failed at t={obs.t:.4g} s: {type(exc).__name__}: {exc}"
            ) from exc
        try:
            v_ref, omega_ref = (float(x) for x in out)
        except (TypeError, ValueError):
            raise ControllerError(
                f"controller {kind} returned {out!r} at t={obs.t:.4g} s, not (v_ref, omega_ref)"
            ) from None
        if not (math.isfinite(v_ref) and math.isfinite(omega_ref)):
            raise ControllerError(
                f"controller {kind} returned a non-finite reference ({v_ref}, {omega_ref}) at "
                f"t={obs.t:.4g} s; refusing to produce a torque"
            )
        if obs.valid:
            e_d, e_phi = tracking_errors(obs.x, obs.y, d_d, phi_d)
            return v_ref, omega_ref, e_d, e_phi, MODE_CODES[TRACK]
        return v_ref, omega_ref, math.nan, math.nan, MODE_CODES[SEARCH]

    return decide


def loop(
    parts: Parts,
    out_dir: Path | None = None,
    *,
    progress: bool = False,
    observers: tuple = (),
    keep_trajectory: bool = False,
) -> Generator[Observation, tuple, RunResult]:
    """The run's loop as a generator, for whoever decides: it yields an :class:`Observation`
    at every perception update and takes back ``(v_ref, ω_ref, e_d, e_φ, mode code)`` (the
    last three only go to trajectory.csv); when the run is over it returns the
    :class:`RunResult` (``StopIteration.value``). Closing it early closes the world and the
    files. :func:`run` drives it with the scenario's controller, the Gymnasium environment
    (:mod:`stereotrack.sim.gym_env`) with an agent's actions."""
    cfg, loop_ = parts.config, parts.settings
    world, perceive, pd = parts.world, parts.perception, parts.speed
    faults, kf, odometry = parts.faults, parts.filter, parts.odometry
    dt = 1.0 / loop_.control_rate
    n_steps = loop_.n_steps
    every, substeps = loop_.perception_every, loop_.substeps
    d_d, phi_d = loop_.d_d, loop_.phi_d
    r = loop_.robot.wheel_radius
    k_omega = loop_.robot.wheel_radius / (2.0 * loop_.robot.half_axle)

    stream = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
        stream = open(out_dir / "trajectory.csv", "wb", buffering=0)
    bar = _progress_bar(n_steps, progress)
    bar_every = max(1, round(loop_.control_rate))

    rows: list[tuple] = []
    blocks: list[np.ndarray] = []
    running = RunningMetrics(metrics.CAPTURE_TOLERANCE, cfg.controller.hold_time)
    tracked = hasattr(perceive, "last_people")  # a stage that tracks people
    people = None
    if with_people(cfg):
        people = PeopleLog(out_dir, world, loop_.radii, loop_.hfov, loop_.range_max, tracks=tracked)
    est_x = est_y = e_d = e_phi = math.nan
    v_ref = omega_ref = 0.0
    valid = False
    track_id = -1
    mode = MODE_CODES[SEARCH]
    # bound methods hoisted out of the loop: it runs ~10⁴ times per simulated minute
    robot_pose, wheel_rates, target_position, lateral_slip = (
        world.robot_pose, world.wheel_rates, world.target_position, world.lateral_slip,
    )  # fmt: skip
    apply_torques, step, append = world.apply_torques, world.step, rows.append
    fold_step, fold_frame = running.step, running.frame
    control_rate = loop_.control_rate
    header = True
    finished = False
    t = 0.0
    wall0 = time.perf_counter()
    try:
        with sigint_flag() as stop:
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
                xr, yr = robot_frame(tx, ty, x, y, th)
                if k % every == 0:
                    est_x, est_y, valid = perceive(xr, yr)
                    if faults is not None:
                        est_x, est_y, valid = faults(t, (est_x, est_y, valid))
                    velocity = _target_velocity(perceive.last_people.tracks) if tracked else None
                    if kf is not None:  # a new track starts at the tracker's velocity, if any
                        est_x, est_y, valid = kf.step_in(
                            t, (est_x, est_y) if valid else None, odom, velocity
                        )
                    for observe in observers:
                        observe(t, (xr, yr), (est_x, est_y, valid))
                    if tracked:  # and the safety stop's free distance ahead
                        frame = perceive.last_people
                        track_id = frame.target.track_id if valid else -1
                        people.record_tracks(t, frame.tracks)
                        if kf is not None and valid:  # the filter's model of the walker
                            velocity = kf.velocity_in(odom)
                        obs = Observation(
                            t, bool(valid), est_x, est_y, v, omega, odom, frame.tracks,
                            perceive.clearance, velocity,
                        )  # fmt: skip
                    else:
                        obs = Observation(t, bool(valid), est_x, est_y, v, omega, odom)
                    v_ref, omega_ref, e_d, e_phi, mode = yield obs
                    if people is not None:
                        people.record(t, (x, y, th), (est_x, est_y, valid))
                    fold_frame(t, valid, est_x, est_y, xr, yr)
                tau_r, tau_l = pd(v_ref, omega_ref, v, omega)
                e_d_true, e_phi_true = tracking_errors(xr, yr, d_d, phi_d)
                slip = lateral_slip()
                fold_step(k, e_d_true, e_phi_true, tau_r, tau_l, slip)
                append(
                    (t, x, y, th, v, omega, v_ref, omega_ref, tau_r, tau_l, tx, ty, est_x,
                     est_y, int(valid), e_d, e_phi, xr, yr, e_d_true, e_phi_true, slip, mode,
                     track_id)
                )  # fmt: skip
                apply_torques(tau_r, tau_l)
                step(substeps)
                if bar is not None and (k + 1) % bar_every == 0:
                    bar.update(bar_every)  # every simulated second, with the ETA
                if len(rows) == _FLUSH_ROWS:
                    _flush(rows, stream, blocks if keep_trajectory else None, header)
                    header = False
                    if people is not None:
                        people.flush()
                    rows.clear()
            if rows or (header and stream is not None):
                _flush(rows, stream, blocks if keep_trajectory else None, header)
            if stream is not None:
                stream.close()
            if bar is not None:
                bar.close()
            for observer in observers:
                observer.close()
            collisions = world.collisions()
            identity = None
            if people is not None:
                people.close()
                if tracked:
                    contacts = world.people_collisions()
                    others = sum(n for pid, n in contacts.items() if pid != 0)
                    identity = people.summary(others, world.furniture_collisions())
            world.close()
            interrupted = bool(stop)
            finished = True
    except ValueError as exc:  # a guard against NaN fired: say so if the state blew up
        if _diverged(world):
            raise DivergedError(f"the run diverged at t = {t:.4g} s ({exc})") from None
        raise
    finally:
        if not finished:  # closed early or failed: what ran is on disk, nothing is left open
            if rows and stream is not None:
                _flush(rows, stream, None, header)
            if stream is not None:
                stream.close()
            if people is not None:
                people.close()
            if bar is not None:
                bar.close()
            world.close()
    wall_time = time.perf_counter() - wall0
    summary = metrics.running_summary(
        running.acc,
        control_rate=control_rate,
        seed=loop_.seed,
        world=loop_.world,
        perception_mode=loop_.perception,
        d_d=d_d,
        wall_time=wall_time,
        interrupted=interrupted,
        collisions=collisions,
        renderer=world.renderer,
        identity=identity,
    )
    if out_dir is not None:
        summary.write(out_dir)
    data = None
    if keep_trajectory:
        data = np.concatenate(blocks) if blocks else np.empty((0, len(COLUMNS)))
    trajectory = None if out_dir is None else out_dir / "trajectory.csv"
    return RunResult(cfg, data, summary, trajectory)


_DIVERGED = 1e9
"""A robot coordinate [m, rad] or wheel rate [rad/s] this large means the run blew up."""


def _diverged(world) -> bool:
    """Whether the robot's pose or wheel rates are non-finite or beyond :data:`_DIVERGED`."""
    try:
        state = (*world.robot_pose(), *world.wheel_rates())
    except Exception:  # a world that failed itself: no verdict, the original error stands
        return False
    return not all(math.isfinite(v) and abs(v) < _DIVERGED for v in state)


def _target_velocity(tracks) -> tuple[float, float] | None:
    """The followed person's ground velocity from the tracker's filter (robot frame's axes)."""
    for track in tracks:
        if track.is_target:
            return track.vx, track.vy
    return None


def _flush(rows: list[tuple], stream, blocks: list | None, header: bool) -> None:
    """Write a block of rows (if streaming; the header first) and keep it (if asked)."""
    block = np.array(rows, dtype=float).reshape(len(rows), len(COLUMNS))
    if stream is not None:
        write_rows(stream, block, header)
    if blocks is not None:
        blocks.append(block)


def _progress_bar(n_steps: int, enabled: bool):
    if not enabled:
        return None
    return tqdm(total=n_steps, unit="step", desc="run", leave=False, dynamic_ncols=True)
