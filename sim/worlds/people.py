"""People on scripted paths: the target (id 0) and any number of distractors.

Everyone walks their own path (any path of :mod:`.targets`: an object with ``position(t)``
and ``heading(t)``). Two rules couple them to the robot and to each other. A person who
*yields* never walks into the robot: if their next position would bring their body within
``clearance`` of the robot's footprint (and closer to it than they are now), they wait: their
own path clock stops until the step is free. Nor into another person: people yield in turn
(the target to nobody, distractor k to the target and to distractors 1…k−1), waiting while
their next step would bring the two bodies into contact (``PERSON_GAP`` apart), walking round
someone who stands in the way for ``PATIENCE``, and stepping out of the way of someone who
walks into them — bodies do not pass through each other, so neither do the people a tracker
has to tell apart. So a person's state is (path clock, walked distance, moving, facing),
advanced per physics step given the robot's pose and the others', by :class:`PersonMotion`
(all of them in turn by :func:`advance_people`) — plain Python, no simulator, so the model
world moves its point people with the same code as the PyBullet world its bodies.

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
ROBOT_STILL = 0.2  # m/s: a robot slower than this has stopped, or is stopping, for them: they
# walk on past it (waiting for a robot that brakes for them would hold both for PATIENCE)
STILL_MARGIN = 0.1  # m: kept from a stopped robot's footprint
ROBOT_TURNING = 0.5  # rad/s: a robot turning faster than this sweeps its corners' circle (slower
# steering corrections swing them by less than STILL_MARGIN)
STEP_BACK_SPEED = 0.5  # m/s: how fast a person steps out of a turning robot's way
CONTACT_MARGIN = 0.03  # m: a robot's corner coming this near steps them back (a slow turn)
DODGE_SPEED = 1.0  # m/s: and out of the way of one driving at them (a quick step back and aside)
RETURN_SPEED = 0.3  # m/s: and how fast they drift back onto their path afterwards
PATIENCE = 2.0  # s: waiting this long for a robot that stands in the way, a person walks round it
DETOUR_SPEED = 0.8  # m/s: walking round it
DETOUR_LOOKAHEAD = 15.0  # s: of their path ahead, to where it leaves the robot's way
PERSON_GAP = 0.0  # m: kept between two bodies walking past each other (they may brush)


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
        self._off = (0.0, 0.0)  # [m] where they stepped aside from their path
        self._stuck = 0.0  # [s] waited for a robot that stands still
        self._rejoin: float | None = None  # walking round a robot: the path time to rejoin at
        self._side = 0.0  # and which way round (+1 counter-clockwise; 0 not chosen yet)
        self._around: int | None = None  # walking round: None the robot, k the k-th other
        self._stuck_person = 0.0  # [s] waited for a person who stands still

    @property
    def clock(self) -> float:
        """The path's own time [s]: the world's time less the time spent waiting."""
        return self.time - self.delay

    def update(
        self,
        t: float,
        robot_pose: tuple[float, float, float] | None = None,
        others: Sequence[tuple[float, float, float, bool]] = (),
    ) -> None:
        """Advance to world time ``t`` [s] (≥ the last one), the robot at ``robot_pose``
        (x, y, θ) — needed only by a person who yields — and ``others`` the people they
        yield to, (x, y, radius, moving) each, already at time ``t``.

        A yielding person waits while their next step would come within ``radius +
        clearance`` of the robot's footprint, closer than they are, and the robot is moving;
        in front of a robot that has stopped (for them) they walk on as long as the step keeps
        ``STILL_MARGIN`` from it, and after ``PATIENCE`` of waiting for a robot that does not
        move they walk round it (outside the circle its corners sweep, ``STILL_MARGIN``
        clear), so that the two never wait for each other. A robot
        turning on the spot is kept ``STILL_MARGIN`` from the circle its corners sweep, and
        someone caught inside that circle steps back out (then drifts back onto their
        path); from one turning on the spot more slowly than ``ROBOT_TURNING`` they step back
        when a corner comes within ``CONTACT_MARGIN``. Someone a moving robot drives at
        (nearer than ``STILL_MARGIN``, and nearer than a step ago: it may not see them) steps
        back and aside at ``DODGE_SPEED``, walking on.
        Another person is waited for the same way, ``PERSON_GAP`` clear of their body, and
        walked round (``STILL_MARGIN`` clear, waiting where that would take them into the
        robot's swept circle) after ``PATIENCE`` of waiting for one who stands; someone who
        walks into them they step out of the way of."""
        dt = t - self.time
        self.time = t
        ox, oy = self._off
        off = math.hypot(ox, oy)
        if off > 0.0:  # drift back onto the path
            keep = max(0.0, off - RETURN_SPEED * dt) / off
            ox, oy = ox * keep, oy * keep
        px, py = self.path.position(t - self.delay)
        nx, ny = px + ox, py + oy
        self.waiting = False
        if self._rejoin is not None:  # walking round the robot, or a person
            if self._around is None and robot_pose is not None:
                self._last_pose = robot_pose
                self._detour(t, dt, robot_pose[:2], self._ring())
                return
            if self._around is not None and self._around < len(others):
                x, y, r, _ = others[self._around]
                before = (self.x, self.y, self.yaw, self.walked, self.delay, self._rejoin)
                self._detour(t, dt, (x, y), self.radius + r + STILL_MARGIN)
                if self.yields and robot_pose is not None:  # not into the robot: wait
                    gap = self._swept_gap  # (its corners' circle: it may be turning)
                    now = gap(before[0], before[1], robot_pose)
                    if gap(self.x, self.y, robot_pose) < min(self.radius + STILL_MARGIN, now):
                        self.x, self.y, self.yaw, self.walked, _, self._rejoin = before
                        self.delay = before[4] + dt
                        self.waiting, self.moving = True, False
                return
            self._rejoin = None  # what they went round is gone: on along the path
        dodge = (0.0, 0.0)  # a step out of a moving robot's way, if it drives at them
        if self.yields and robot_pose is not None:
            last, self._last_pose = self._last_pose, robot_pose
            moving = turning = False
            if last is not None and dt > 0:
                dx, dy = robot_pose[0] - last[0], robot_pose[1] - last[1]
                moving = math.hypot(dx, dy) > ROBOT_STILL * dt
                turning = abs(_wrap(robot_pose[2] - last[2])) > ROBOT_TURNING * dt
            inside = 0.0
            if turning:  # out of the circle its corners sweep
                inside = self.radius + STILL_MARGIN - self._swept_gap(self.x, self.y, robot_pose)
            elif not moving:  # a slower turn on the spot: back from a corner coming at them
                inside = (
                    self.radius + CONTACT_MARGIN - self._footprint_gap(self.x, self.y, robot_pose)
                )  # (one driving at them is dodged below)
            if inside > 0.0:
                if not moving:  # a robot turning or edging at them: after PATIENCE, round it
                    self._stuck += dt
                    if self._round_robot(t, dt, robot_pose):
                        return
                self._step_back(min(inside, STEP_BACK_SPEED * dt), robot_pose, dt)
                return
            if moving and not turning and last is not None:  # a robot driving at them,
                now = self._footprint_gap(self.x, self.y, robot_pose)  # which may not see them
                inside = self.radius + STILL_MARGIN - now
                if inside > 0.0 and now < self._footprint_gap(self.x, self.y, last):
                    ux, uy = _out_of_its_way(self.x, self.y, robot_pose)  # walking on
                    d = min(inside, DODGE_SPEED * dt)
                    dodge = (ux * d, uy * d)
                    ox, oy, nx, ny = ox + dodge[0], oy + dodge[1], nx + dodge[0], ny + dodge[1]
            # a robot turning on the spot: the disc its corners sweep; else its footprint
            gap = self._swept_gap if not moving and turning else self._footprint_gap

            ahead = gap(nx, ny, robot_pose)
            near = self.keep if moving else self.radius + STILL_MARGIN
            if ahead < near and ahead < gap(self.x, self.y, robot_pose):
                self._stuck = 0.0 if moving else self._stuck + dt
                if self._round_robot(t, dt, robot_pose):  # a robot that waits for them
                    return
                self.delay += dt
                self.waiting, self.moving = True, False
                self._step_aside(dodge)  # waiting, but out of its way
                return
            self._stuck = 0.0
        if self.yields and others and self._yield_to_people(t, dt, nx, ny, others, robot_pose):
            if self.waiting:  # waiting for someone, but out of the robot's way
                self._step_aside(dodge)
            return
        self._off = (ox, oy)
        step = math.hypot(nx - self.x, ny - self.y)
        self.walked += step
        self.moving = dt > 0 and step > MOVING_SPEED * dt
        self.x, self.y = nx, ny
        turn = _wrap(self.path.heading(t - self.delay) - self.yaw)
        limit = self.turn_rate * dt
        self.yaw = _wrap(self.yaw + max(-limit, min(limit, turn)))

    def state(self, pid: int) -> PersonState:
        return PersonState(pid, self.x, self.y, self.yaw, self.moving)

    def _yield_to_people(
        self,
        t: float,
        dt: float,
        nx: float,
        ny: float,
        others: Sequence[tuple[float, float, float, bool]],
        robot_pose: tuple[float, float, float] | None,
    ) -> bool:
        """Whether this step goes to someone they yield to (the step is then taken here):
        back out of the way of one who comes within ``PERSON_GAP`` of them (at once, as one
        steps back from someone walking at them); waiting for one their next step (nx, ny)
        would come that near, and nearer than now; round one who has stood in the way for
        ``PATIENCE``."""
        for k, (x, y, r, moving) in enumerate(others):
            now = math.hypot(self.x - x, self.y - y)
            touch = self.radius + r
            if now < touch + PERSON_GAP - 1e-9:  # they came at them: back out of the way,
                self._stuck_person = 0.0  # or aside if the robot stands behind them
                self._make_way(touch + PERSON_GAP - now, (x, y), robot_pose, dt)
                return True
            ahead = math.hypot(nx - x, ny - y)
            if ahead < touch + PERSON_GAP and ahead < now:
                self._stuck_person = 0.0 if moving else self._stuck_person + dt
                if self._stuck_person >= PATIENCE:
                    ring = touch + STILL_MARGIN
                    self._rejoin = self._rejoin_time((x, y), ring)
                    if self._rejoin is not None:
                        self._around, self._off, self._side = k, (0.0, 0.0), 0.0
                        self._stuck_person = 0.0
                        self._detour(t, dt, (x, y), ring)
                        return True
                self.delay += dt
                self.waiting, self.moving = True, False
                return True
        self._stuck_person = 0.0
        return False

    def _make_way(
        self,
        step: float,
        other: tuple[float, float],
        robot_pose: tuple[float, float, float] | None,
        dt: float,
    ) -> None:
        """Step ``step`` [m] away from someone at ``other``: straight back, else to one side
        or the other, whichever keeps ``STILL_MARGIN`` from the robot (the path waits); if
        none does, they stand their ground."""
        dx, dy = self.x - other[0], self.y - other[1]
        d = math.hypot(dx, dy)
        ux, uy = (dx / d, dy / d) if d > 1e-9 else (math.cos(self.yaw), math.sin(self.yaw))
        for vx, vy in ((ux, uy), (-uy, ux), (uy, -ux)):
            bx, by = self.x + vx * step, self.y + vy * step
            if robot_pose is None or (
                self._footprint_gap(bx, by, robot_pose) >= self.radius + STILL_MARGIN
            ):
                self._shift(vx, vy, step, dt)
                return
        self.delay += dt
        self.waiting, self.moving = True, False

    def _round_robot(self, t: float, dt: float, robot_pose: tuple[float, float, float]) -> bool:
        """After ``PATIENCE`` of waiting for a robot that does not move out of the way, start
        walking round it (this step taken; True), unless the path never leaves its circle."""
        if self._stuck < PATIENCE:
            return False
        ring = self._ring()
        self._rejoin, self._around = self._rejoin_time(robot_pose[:2], ring), None
        if self._rejoin is None:
            return False
        self._off, self._side = (0.0, 0.0), 0.0
        self._detour(t, dt, robot_pose[:2], ring)
        return True

    def _step_aside(self, dodge: tuple[float, float]) -> None:
        """Take a dodge step (x, y) [m] out of a robot's way while the path waits."""
        if dodge != (0.0, 0.0):
            self.x, self.y = self.x + dodge[0], self.y + dodge[1]
            self._off = (self._off[0] + dodge[0], self._off[1] + dodge[1])

    def _rejoin_time(self, centre: tuple[float, float], ring: float) -> float | None:
        """The first path time within ``DETOUR_LOOKAHEAD`` ahead of the clock where the path,
        having gone into the detour circle of radius ``ring`` round ``centre``, is out of it
        again (None if it never is). Not merely the first time it is outside: a person
        waiting at the circle's edge is outside it a step ahead too, and a robot that edges
        forward then puts that point inside the circle, where the detour cannot reach it."""
        ring += 0.05
        clock = self.clock
        entered = False
        for k in range(1, round(DETOUR_LOOKAHEAD / 0.1) + 1):
            x, y = self.path.position(clock + 0.1 * k)
            if math.hypot(x - centre[0], y - centre[1]) < ring:
                entered = True
            elif entered:
                return clock + 0.1 * k
        return None

    def _ring(self) -> float:
        """Radius [m] of the circle round the robot's centre a detour keeps outside: the
        circle its corners sweep, ``radius + STILL_MARGIN`` clear."""
        ahead, behind, side = self.footprint
        return math.hypot(max(ahead, behind), side) + self.radius + STILL_MARGIN

    def _detour(self, t: float, dt: float, centre: Sequence[float], ring: float) -> None:
        """One step (``DETOUR_SPEED``·dt) round the circle of radius ``ring`` about
        ``centre`` (the robot's, or a person's) towards where the path leaves it: straight
        where that keeps out of the circle, else along it; the path clock waits, and jumps to
        the rejoin time on arrival."""
        assert self._rejoin is not None
        tx, ty = self.path.position(self._rejoin)
        cx, cy = float(centre[0]), float(centre[1])
        limit = DETOUR_SPEED * dt
        x0, y0 = self.x, self.y
        a, r = math.atan2(y0 - cy, x0 - cx), math.hypot(x0 - cx, y0 - cy)
        dx, dy = tx - x0, ty - y0
        d = math.hypot(dx, dy)
        if d <= limit:  # arrived: back on the path
            x, y = tx, ty
            self.delay = t - self._rejoin
            self._rejoin, self._stuck = None, 0.0
        elif r < ring - 0.01:  # inside the circle: out first, radially (a robot edging on
            # moves the circle by less than 1 cm a step: along it, not out again each step)
            r = min(ring, r + limit)
            x, y = cx + r * math.cos(a), cy + r * math.sin(a)
            self.delay += dt
        elif math.hypot(x0 + dx * limit / d - cx, y0 + dy * limit / d - cy) >= ring:
            x, y = x0 + dx * limit / d, y0 + dy * limit / d
            self.delay += dt
        else:  # along the circle, the shorter way round (the side kept once chosen)
            turn = _wrap(math.atan2(ty - cy, tx - cx) - a)
            if self._side == 0.0:
                self._side = math.copysign(1.0, turn)
            r = max(r, min(ring, r + limit))  # onto the circle as it goes (no jump)
            a += self._side * min(limit / r, abs(turn) if turn * self._side > 0 else limit / r)
            x, y = cx + r * math.cos(a), cy + r * math.sin(a)
            self.delay += dt
        step = math.hypot(x - x0, y - y0)
        if step > 0.0:
            heading = math.atan2(y - y0, x - x0)
            turn, lim = _wrap(heading - self.yaw), self.turn_rate * dt
            self.yaw = _wrap(self.yaw + max(-lim, min(lim, turn)))
        self.x, self.y = x, y
        self.walked += step
        self.waiting, self.moving = False, dt > 0 and step > MOVING_SPEED * dt

    def _step_back(self, step: float, pose: tuple[float, float, float], dt: float) -> None:
        """Step ``step`` [m] straight away from the robot's centre; the path waits."""
        dx, dy = self.x - pose[0], self.y - pose[1]
        d = math.hypot(dx, dy)
        ux, uy = (dx / d, dy / d) if d > 1e-9 else (-math.sin(pose[2]), math.cos(pose[2]))
        self._shift(ux, uy, step, dt)

    def _shift(self, ux: float, uy: float, step: float, dt: float) -> None:
        """Step ``step`` [m] along the unit vector (ux, uy), off their path (they drift back
        onto it later); the path waits."""
        self.x, self.y = self.x + ux * step, self.y + uy * step
        ox, oy = self._off
        self._off = (ox + ux * step, oy + uy * step)
        self.delay += dt
        self.walked += step
        self.waiting, self.moving = True, dt > 0 and step > MOVING_SPEED * dt

    def _footprint_gap(self, x: float, y: float, pose: tuple[float, float, float]) -> float:
        return footprint_distance(x, y, pose, self.footprint)

    def _swept_gap(self, x: float, y: float, pose: tuple[float, float, float]) -> float:
        ahead, behind, side = self.footprint
        reach = math.hypot(max(ahead, behind), side)
        return max(0.0, math.hypot(x - pose[0], y - pose[1]) - reach)


def _out_of_its_way(x: float, y: float, pose: tuple[float, float, float]) -> tuple[float, float]:
    """The unit vector at (x, y) half away from the robot's centre and half across its
    heading away from its centre line (to its left on the line itself): back and aside."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    k = 1.0 if -s * (x - pose[0]) + c * (y - pose[1]) >= 0.0 else -1.0  # (−s, c): its left
    ux, uy = -s * k, c * k
    rx, ry = x - pose[0], y - pose[1]
    r = math.hypot(rx, ry)
    if r > 1e-9:
        ux, uy = ux + rx / r, uy + ry / r
        norm = math.hypot(ux, uy)
        ux, uy = ux / norm, uy / norm
    return ux, uy


def advance_people(
    motions: Sequence[PersonMotion],
    t: float,
    robot_pose: tuple[float, float, float] | None,
) -> None:
    """Advance everyone to time ``t`` [s] in turn: each person yields to the robot and to the
    people before them (the target first), at their new positions."""
    done: list[tuple[float, float, float, bool]] = []
    for motion in motions:
        motion.update(t, robot_pose, done)
        done.append((motion.x, motion.y, motion.radius, motion.moving))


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
