"""People on scripted paths: the target (id 0) and any number of distractors.

Everyone walks their own path (any path of :mod:`.targets`: an object with ``position(t)``
and ``heading(t)``); there is no crowd simulation, so people walk through each other's paths
as scripted. One rule couples them to the robot: a person who *yields* never walks into it.
If their next position would bring their body within ``clearance`` of the robot's footprint
(and closer to it than they are now), they wait: their own path clock stops until the step is
free. So a person's state is (path clock, walked distance, moving, facing), advanced per
physics step given the robot's pose, by :class:`PersonMotion` — plain Python, no simulator, so
the model world can move its point people with the same class.

The target does not yield (:func:`person_motions`): a person being followed does not wait for
the follower, keeping the distance is the follower's job, and a robot that runs into the target
is a failure the metrics must see. It also keeps the target on its scripted path whatever the
robot does, so the same scenario compares across worlds and runs.

Facing: the body turns towards the path's walking direction at most ``turn_rate`` [rad/s],
so a polyline's corner is a turn, not a snap; on a smooth path it follows the heading exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from pydantic import Field, StrictBool, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.sim.params import PARAMS
from stereotrack.sim.worlds.clothing import ClothingParams
from stereotrack.sim.worlds.protocol import TargetPath

# the robot's footprint about its base frame (REP-103): chassis ±0.18 m long, wheels to ±0.22 m
ROBOT_FOOTPRINT = (0.18, 0.18, 0.22)  # m: ahead, behind, to each side
MOVING_SPEED = 0.05  # m/s: slower than this is standing
ROBOT_STILL = 0.02  # m/s: a robot slower than this has stopped
STILL_MARGIN = 0.1  # m: kept from a stopped robot's footprint (its corners swing 0.07 m out
# beyond its sides when it turns on the spot)


@params_dataclass(frozen=True, config=PARAMS)
class PersonParams:
    """One person (``scene.human`` for the target's body, ``[[scene.people]]`` for the
    distractors, each with its own path): body, clothing, collisions, yielding.

    Unset ``height``/``build`` are drawn (1.55–1.90 m; 0.9–1.15) from the run's generator, as
    are unset clothing fields. ``same_clothes_as`` dresses this person in the clothing of
    person k (colours, pattern and print; the folds are their own): a look-alike."""

    height: StrictFloat | None = Field(None, ge=1.0, le=2.2, description="[m] standing height")
    build: StrictFloat | None = Field(
        None, ge=0.8, le=1.3, description="[-] girth relative to the default body"
    )
    collide: StrictBool = Field(True, description="[-] the robot can hit them (else visual only)")
    clothing: ClothingParams = Field(ClothingParams(), description="[-] what they wear")
    same_clothes_as: StrictInt | None = Field(
        None, ge=0, description="[-] wear person k's clothing (a look-alike)"
    )
    radius: StrictFloat = Field(
        0.22, gt=0.05, le=0.6, description="[m] body radius (collision cylinder, yielding)"
    )
    clearance: StrictFloat = Field(
        0.15, ge=0.0, le=3.0, description="[m] a yielding person keeps this gap to the robot"
    )
    turn_rate: StrictFloat = Field(
        4.0, gt=0.0, le=50.0, description="[rad/s] fastest turn of the body towards its path"
    )


@dataclass(frozen=True)
class Person:
    """A person to put in a world: their path (``position(t)``, ``heading(t)``) and
    parameters. Person 0 is the target."""

    path: TargetPath
    params: PersonParams = field(default_factory=PersonParams)


class PersonState(NamedTuple):
    """Where a person is: id, position (x, y) [m], facing yaw [rad], moving."""

    id: int
    x: float
    y: float
    yaw: float
    moving: bool


def footprint_distance(
    x: float,
    y: float,
    robot_pose: tuple[float, float, float],
    footprint: tuple[float, float, float] = ROBOT_FOOTPRINT,
) -> float:
    """Distance [m] from (x, y) to the robot's footprint rectangle (0 inside it)."""
    rx, ry, th = robot_pose
    dx, dy = x - rx, y - ry
    c, s = math.cos(th), math.sin(th)
    fx, fy = c * dx + s * dy, -s * dx + c * dy
    ahead, behind, side = footprint
    ex = fx - ahead if fx > ahead else (-behind - fx if fx < -behind else 0.0)
    ey = abs(fy) - side if abs(fy) > side else 0.0
    return math.hypot(ex, ey)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PersonMotion:
    """One person's motion along their path (see the module): advance with :meth:`update`.

    Args:
        path: the person's path. yields: wait for the robot (distractors) or not (the
            target). radius, clearance [m]: the body's radius and the gap kept to the robot's
            footprint. turn_rate [rad/s]: fastest turn. footprint: the robot's (ahead,
            behind, side) extents [m] about its base frame.
    """

    def __init__(
        self,
        path: TargetPath,
        *,
        yields: bool,
        radius: float,
        clearance: float,
        turn_rate: float,
        footprint: tuple[float, float, float] = ROBOT_FOOTPRINT,
    ) -> None:
        self.path, self.yields = path, yields
        self.radius, self.keep = radius, radius + clearance
        self._last_pose: tuple[float, float, float] | None = None
        self.turn_rate, self.footprint = turn_rate, footprint
        self.time = 0.0
        self.delay = 0.0  # time spent waiting for the robot [s]
        self.x, self.y = path.position(0.0)
        self.yaw = path.heading(0.0)
        self.walked = 0.0
        self.moving = False
        self.waiting = False

    @property
    def clock(self) -> float:
        """The path's own time [s]: the world's time less the time spent waiting."""
        return self.time - self.delay

    def update(self, t: float, robot_pose: tuple[float, float, float] | None = None) -> None:
        """Advance to world time ``t`` [s] (≥ the last one), the robot at ``robot_pose``
        (x, y, θ) — needed only by a person who yields.

        A yielding person waits while their next step would come within ``radius +
        clearance`` of the robot's footprint, closer than they are, and the robot is moving;
        in front of a robot that has stopped (for them) they walk on as long as the step keeps
        ``STILL_MARGIN`` from it (clear of its corners if it turns on the spot), so that the
        two never wait for each other."""
        dt = t - self.time
        self.time = t
        nx, ny = self.path.position(t - self.delay)
        self.waiting = False
        if self.yields and robot_pose is not None:
            last, self._last_pose = self._last_pose, robot_pose
            moving = (
                last is not None
                and dt > 0
                and (
                    math.hypot(robot_pose[0] - last[0], robot_pose[1] - last[1]) > ROBOT_STILL * dt
                )
            )
            ahead = footprint_distance(nx, ny, robot_pose, self.footprint)
            near = self.keep if moving else self.radius + STILL_MARGIN
            if ahead < near and ahead < footprint_distance(
                self.x, self.y, robot_pose, self.footprint
            ):
                self.delay += dt
                self.waiting, self.moving = True, False
                return
        step = math.hypot(nx - self.x, ny - self.y)
        self.walked += step
        self.moving = dt > 0 and step > MOVING_SPEED * dt
        self.x, self.y = nx, ny
        turn = _wrap(self.path.heading(t - self.delay) - self.yaw)
        limit = self.turn_rate * dt
        self.yaw = _wrap(self.yaw + max(-limit, min(limit, turn)))

    def state(self, pid: int) -> PersonState:
        return PersonState(pid, self.x, self.y, self.yaw, self.moving)


def person_motions(people: Sequence[Person]) -> list[PersonMotion]:
    """One :class:`PersonMotion` per person; person 0 (the target) does not yield."""
    return [
        PersonMotion(
            person.path,
            yields=i > 0,
            radius=person.params.radius,
            clearance=person.params.clearance,
            turn_rate=person.params.turn_rate,
        )
        for i, person in enumerate(people)
    ]
