"""The scenario runner: sense → perceive → decide → actuate, at the configured rates.

One short loop (:func:`run`) sequences the parts that :func:`stereotrack.sim.build.build` made
from a configuration: the world (the only owner of the simulator), the perception stage, the
two fuzzy controllers (eq. 17–18) and the PD speed loop (eq. 19–20). The result is a
:class:`RunResult`; with an output folder the run writes config.toml, a streamed
trajectory.csv and summary.json there.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.sim import metrics
from stereotrack.sim.build import Parts
from stereotrack.sim.config.schema import ScenarioConfig
from stereotrack.sim.people_log import PeopleLog
from stereotrack.sim.results import COL, COLUMNS, MODE_CODES, CsvStream, RunSummary

assert len(COLUMNS) == 24  # the row tuple in run() below is written in this order

_FLUSH_ROWS = 1024


@dataclass
class RunResult:
    """A finished (or interrupted) run: its configuration, trajectory and summary."""

    config: ScenarioConfig
    data: np.ndarray
    summary: RunSummary

    def column(self, name: str) -> np.ndarray:
        """One trajectory column by name (see :data:`~stereotrack.sim.results.COLUMNS`)."""
        return self.data[:, COL[name]]


def run(
    parts: Parts,
    out_dir: Path | None = None,
    *,
    progress: bool = False,
    observers: tuple = (),
) -> RunResult:
    """Run the parts of a scenario; with ``out_dir`` write config.toml, trajectory.csv
    (streamed) and summary.json there (plots are :mod:`~stereotrack.sim.output.plots`' job).

    Per control step: read the robot's pose and encoder rates; at the perception rate, perceive
    the human (robot frame) and let the :class:`TargetFollower` turn it into v_ref, ω_ref
    (eq. 15–18; without a valid estimate: hold, then search); then the PD law (eq. 19–20) gives
    the torques, held over the physics substeps. NaN never reaches a torque.
    Ctrl-C stops the loop cleanly: what ran is kept and the summary says ``interrupted``.

    ``observers`` (e.g. :class:`~stereotrack.sim.output.recording.FrameRecorder`) are called
    at every perception update with (t, true target in the robot frame, estimate) and closed
    at the end; they watch, they do not steer.
    """
    cfg, loop = parts.config, parts.settings
    world, perceive, follower, pd = parts.world, parts.perception, parts.follower, parts.speed
    faults, kf, odometry = parts.faults, parts.filter, parts.odometry
    dt = 1.0 / loop.control_rate
    n_steps = loop.n_steps
    every, substeps = loop.perception_every, loop.substeps
    d_d, phi_d = loop.d_d, loop.phi_d
    r = loop.robot.wheel_radius
    k_omega = loop.robot.wheel_radius / (2.0 * loop.robot.half_axle)

    stream = None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
        stream = CsvStream(out_dir / "trajectory.csv")
    people = PeopleLog(out_dir, world, loop.radii, loop.hfov, loop.range_max)
    tracked = hasattr(perceive, "last_frame")  # a stage that tracks people
    bar = _progress_bar(n_steps, progress)

    rows: list[tuple] = []
    blocks: list[np.ndarray] = []
    est_x = est_y = e_d = e_phi = math.nan
    v_ref = omega_ref = 0.0
    valid = False
    track_id = -1
    mode = MODE_CODES[follower.mode]
    # bound methods hoisted out of the loop: it runs ~10⁴ times per simulated minute
    robot_pose, wheel_rates, target_position, lateral_slip = (
        world.robot_pose, world.wheel_rates, world.target_position, world.lateral_slip,
    )  # fmt: skip
    apply_torques, step, append = world.apply_torques, world.step, rows.append
    control_rate = loop.control_rate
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
                clearance = math.inf
                if tracked:
                    clearance = perceive.clearance
                    track_id = perceive.last_frame.target.track_id if valid else -1
                people.record(t, (x, y, th), (est_x, est_y, valid))
                v_ref, omega_ref = follower.update(t, est_x, est_y, valid, odom, clearance)
                e_d, e_phi, mode = follower.e_d, follower.e_phi, MODE_CODES[follower.mode]
            tau_r, tau_l = pd(v_ref, omega_ref, v, omega)
            e_d_true, e_phi_true = tracking_errors(xr, yr, d_d, phi_d)
            append(
                (t, x, y, th, v, omega, v_ref, omega_ref, tau_r, tau_l, tx, ty, est_x, est_y,
                 int(valid), e_d, e_phi, xr, yr, e_d_true, e_phi_true, lateral_slip(), mode,
                 track_id)
            )  # fmt: skip
            apply_torques(tau_r, tau_l)
            step(substeps)
            if len(rows) == _FLUSH_ROWS:
                blocks.append(_flush(rows, stream))
                people.flush()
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
        people.close()
        identity = None
        if tracked:
            contacts = world.people_collisions()
            others = sum(n for pid, n in contacts.items() if pid != 0)
            identity = people.summary(others, world.furniture_collisions())
        world.close()
        interrupted = bool(stop)
    wall_time = time.perf_counter() - wall0
    data = np.concatenate(blocks) if blocks else np.empty((0, len(COLUMNS)))
    perception_rows = np.arange(0, len(data), every)
    summary = metrics.summarize(
        data,
        perception_rows,
        control_rate=control_rate,
        seed=loop.seed,
        world=loop.world,
        perception_mode=loop.perception,
        d_d=d_d,
        wall_time=wall_time,
        interrupted=interrupted,
        collisions=collisions,
        renderer=world.renderer,
        identity=identity,
    )
    if out_dir is not None:
        summary.write(out_dir)
    return RunResult(cfg, data, summary)


def _flush(rows: list[tuple], stream: CsvStream | None) -> np.ndarray:
    """Write a block of rows (if streaming) and return it as an array."""
    if stream is not None:
        stream.write(rows)
    return np.array(rows, dtype=float)


def _progress_bar(n_steps: int, enabled: bool):
    if not enabled:
        return None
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
