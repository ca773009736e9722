"""Following one person among several: a perception stage that detects everyone, tracks them
(:class:`~stereotrack.perception.people.track.PeopleTracker`) and reports the target the
tracker follows, plus what the safety stop needs (the free distance ahead).

:class:`AnalyticPeopleStage` detects people analytically from the world's ground truth (the
model world's points, or the PyBullet world's bodies): every person in the camera's field of
view and range, through the stereo error model, with synthetic appearance
(:class:`~stereotrack.perception.people.analytic.AnalyticPeople`).

A people stage exposes, besides the estimate it returns: ``last_people`` (the tracker's
:class:`~stereotrack.perception.people.track.PeopleFrame`), ``last_detections``
(:class:`Seen`), ``clearance`` (what the safety stop watches) and ``target_visible``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass as std_dataclass

from stereotrack.control.errors import to_robot_frame
from stereotrack.control.follower import SafetyParams
from stereotrack.control.robot import Odometry
from stereotrack.perception.people.analytic import AnalyticPeople
from stereotrack.perception.people.track import PeopleFrame, PeopleTracker
from stereotrack.perception.scene import CrossingSchedule
from stereotrack.perception.stage import Est
from stereotrack.sim.worlds.people import PersonState


@std_dataclass(frozen=True)
class Seen:
    """One person detected this frame, for the overlay: footprint (x, y) [m] in the robot
    frame and, when found in the image, its box ``(x0, y0, x1, y1)`` [px, inclusive]."""

    x: float
    y: float
    box: tuple[int, int, int, int] | None = None


def clearance_ahead(
    people: Sequence[tuple[float, float]],
    radii: Sequence[float],
    safety: SafetyParams,
    followed: int | None = None,
) -> float:
    """The free distance [m] ahead of the axle midpoint to the nearest body (circles of
    ``radii`` at robot-frame centres ``people``) that reaches into the corridor |y| ≤
    ``safety.corridor``; inf if none. Body ``followed`` counts only within
    ``safety.stop_distance`` (see :class:`~stereotrack.control.follower.SafetyParams`)."""
    best = math.inf
    for i, ((x, y), r) in enumerate(zip(people, radii, strict=True)):
        if x > 0.0 and abs(y) <= safety.corridor + r:
            dy = max(0.0, abs(y) - safety.corridor)  # the body's nearest point to the corridor
            d = x - math.sqrt(max(0.0, r * r - dy * dy))
            if i != followed or d <= safety.stop_distance:
                best = min(best, d)
    return best


class AnalyticPeopleStage:
    """Everyone seen analytically, tracked; the tracker's target goes to the follower.

    Args:
        world: a world with ``people_states()``, ``robot_pose()`` and ``time``.
        detector: the analytic detector. tracker: the multi-person tracker.
        odometry: the robot's dead reckoning (the tracker's ground-fixed frame).
        radii: each person's body radius [m], by id (for the clearance).
        safety: the corridor watched ahead.
        crossing: the crossing occluder's schedule (``scene.crossing``), which hides the
            target while it covers the line of sight; None: no crossings.
    """

    name = "people"

    def __init__(
        self,
        world,
        detector: AnalyticPeople,
        tracker: PeopleTracker,
        odometry: Odometry,
        radii: Sequence[float],
        safety: SafetyParams,
        crossing: CrossingSchedule | None = None,
    ) -> None:
        self.world, self.detector, self.tracker = world, detector, tracker
        self.odometry, self.radii, self.safety = odometry, list(radii), safety
        self.crossing = crossing if crossing is not None and crossing.enabled else None
        self.last_people: PeopleFrame | None = None
        self.last_detections: list[Seen] = []
        self.last_states: list[PersonState] = []
        self.target_visible = False
        self.clearance = math.inf

    def __call__(self, x: float, y: float) -> Est:
        """(x, y): the true target, unused — everyone is seen from the world's truth."""
        pose = self.world.robot_pose()
        states = self.world.people_states()
        rel = [to_robot_frame(s.x, s.y, *pose) for s in states]
        detections = self.detector(
            [(s.id, rx, ry) for s, (rx, ry) in zip(states, rel, strict=True)]
        )
        odo = self.odometry
        frame = self.tracker.update(self.world.time, detections, (odo.x, odo.y, odo.theta))
        self.last_people, self.last_states = frame, states
        self.last_detections = [Seen(ob.x, ob.y) for ob in detections]
        self.target_visible = 0 in self.detector.last_visible
        # the person followed is the one the tracker's target estimate sits on (in the
        # world's truth: the range sensor sees bodies, not identities)
        followed = None
        tx, ty, tv = frame.target.est()
        if tv:
            near = [math.hypot(rx - tx, ry - ty) for rx, ry in rel]
            i = min(range(len(near)), key=near.__getitem__)
            followed = i if near[i] < 0.5 else None
        self.clearance = clearance_ahead(rel, self.radii, self.safety, followed)
        return frame.target.est()
