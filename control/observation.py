"""What a controller sees at each perception update, and the interface of a user's controller.

A controller is any object ``controller(obs) -> (v_ref, omega_ref)`` called at the perception
rate; the PD speed loop (eq. 19–20) turns its references into wheel torques. The run builds a
user's class once as ``Class(config, rng)``: the resolved scenario configuration and a
``numpy.random.Generator`` of its own, spawned from the run's seed (so the same seed gives the
same run). :class:`PaperController` is the paper's controller behind this interface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from stereotrack.control.follower import TargetFollower
from stereotrack.control.fuzzy import load_fis, shipped_fis_path


@dataclass(frozen=True)
class Observation:
    """One perception update.

    Attributes:
        t: time [s] since the start.
        valid: whether perception (or the tracker) has the target this frame.
        x, y: the target's estimate in the robot frame [m] (REP-103: x forward, y left); NaN
            when not valid.
        v, omega: the robot's body velocity [m/s], [rad/s] from the wheel encoders.
        odom: the odometry pose (x [m], y [m], θ [rad]) in the frame where the run started.
        people: the tracker's confirmed tracks this frame (objects with ``id, x, y, vx, vy,
            age, is_target``, robot frame), empty without a tracker.
        clearance: the free distance ahead [m] (∞ when nothing is seen, or without a tracker).
        target_velocity: the followed person's ground velocity (vx, vy) [m/s] in the robot
            frame's axes from the tracker's filter, or None.
    """

    t: float
    valid: bool
    x: float
    y: float
    v: float
    omega: float
    odom: tuple[float, float, float]
    people: tuple = ()
    clearance: float = math.inf
    target_velocity: tuple[float, float] | None = None


class Controller(Protocol):
    """A high-level controller: an observation in, (v_ref [m/s], ω_ref [rad/s]) out."""

    def __call__(self, obs: Observation) -> tuple[float, float]: ...


class PaperController:
    """The paper's controller (eq. 15–18 with hold-then-search and the safety stop) as a
    user's class would be built: ``PaperController(config, rng)``. It loads the scenario's
    ``.fis`` files, so ``controller.kind = "stereotrack.control.observation:PaperController"``
    drives the robot as ``kind = "paper"`` does."""

    def __init__(self, config: Any, rng: Any = None) -> None:
        c = config.controller
        systems = [
            load_fis(spec if Path(spec).is_file() else shipped_fis_path(spec))
            for spec in (c.distance_fis, c.angle_fis)
        ]
        self.follower = TargetFollower(*systems, c, c)

    def __call__(self, obs: Observation) -> tuple[float, float]:
        return self.follower.update(
            obs.t, obs.x, obs.y, obs.valid, obs.odom, obs.clearance, obs.target_velocity
        )
