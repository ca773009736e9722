"""Everyone in a sequence of rectified stereo pairs, tracked, and the person followed: the
people pipeline, each detection's appearance and the tracker, one call per frame.

The loop (:class:`stereotrack.sim.stereo_stage.StereoPeopleStage`, with the robot's odometry)
and offline processing of recorded pairs (``stereotrack process --detector people``, with the
camera taken as standing still) run the same code: the tracker's last tracks, moved on at
their velocity and seen from the new pose, are the pipeline's predictions (where to look when
the coarse pass does not run, and from which side a walking person is seen).
"""

from __future__ import annotations

import math

import numpy as np

from stereotrack.perception.people.appearance import AppearanceParams, describe
from stereotrack.perception.people.pipeline import (
    PeoplePipeline,
    PeoplePipelineParams,
    PersonEstimate,
)
from stereotrack.perception.people.track import Observation, PeopleFrame, PeopleTracker

Pose = tuple[float, float, float]
"""(x, y, θ) [m, m, rad] of the robot in a frame fixed to the ground (odometry)."""


class PeopleFrames:
    """The people of each frame (see the module docstring).

    Args:
        K, baseline, T_robot_cam: the rectified left camera's intrinsics [px], the baseline
            [m] and the footprint-from-camera transform (4×4), as for :class:`PeoplePipeline`.
        params: the people pipeline's parameters. tracker: who is tracked and followed.
        appearance: the descriptor of each detection (clothes' colours).
    """

    def __init__(
        self,
        K: np.ndarray,
        baseline: float,
        T_robot_cam: np.ndarray,
        params: PeoplePipelineParams,
        tracker: PeopleTracker,
        appearance: AppearanceParams,
    ) -> None:
        self.pipeline = PeoplePipeline(K, baseline, T_robot_cam, params)
        self.tracker, self.appearance = tracker, appearance
        self.last_estimates: list[PersonEstimate] = []
        self.last_people: PeopleFrame | None = None
        self._pose0: Pose | None = None  # the pose at the last frame

    def step(
        self, left: np.ndarray, right: np.ndarray, t: float, pose: Pose = (0.0, 0.0, 0.0)
    ) -> PeopleFrame:
        """One pair (H×W×3 RGB or grey, rectified) at time t [s], the robot at ``pose``."""
        found = self.pipeline.process(left, right, self._predictions(t, pose))
        observations = []
        for est in found:
            det = est.detection
            look = describe(left, det.upper, det.lower, self.appearance)
            (xx, xy), (_, yy) = est.covariance
            observations.append(Observation(est.x, est.y, (xx, xy, yy), look))
        people = self.tracker.update(t, observations, pose)
        self.last_estimates, self.last_people, self._pose0 = found, people, pose
        return people

    def target_detection(self) -> PersonEstimate | None:
        """The last frame's detection nearest the target's estimate (within 0.5 m), if any."""
        people = self.last_people
        if people is None or not people.target.valid:
            return None
        tx, ty = people.target.x, people.target.y
        best = min(self.last_estimates, key=lambda e: math.hypot(e.x - tx, e.y - ty), default=None)
        if best is None or math.hypot(best.x - tx, best.y - ty) > 0.5:
            return None
        return best

    def _predictions(self, t: float, pose: Pose) -> list[tuple[float, float, float, float]]:
        """Where the tracks should be now and how they walk, in the robot frame: the last
        frame's tracks moved on at their velocity and seen from the robot's new pose,
        (x, y, vx, vy); only those ahead of the robot."""
        last, pose0 = self.last_people, self._pose0
        if last is None or pose0 is None:
            return []
        dt = t - last.t
        x0, y0, th0 = pose0
        c0, s0 = math.cos(th0), math.sin(th0)
        cn, sn = math.cos(pose[2]), math.sin(pose[2])
        c, s = math.cos(th0 - pose[2]), math.sin(th0 - pose[2])  # last frame's axes → these
        out = []
        for tr in last.tracks:
            ax, ay = tr.x + tr.vx * dt, tr.y + tr.vy * dt
            dx, dy = x0 + c0 * ax - s0 * ay - pose[0], y0 + s0 * ax + c0 * ay - pose[1]
            px, py = cn * dx + sn * dy, -sn * dx + cn * dy
            if px > 0.0:
                out.append((px, py, c * tr.vx - s * tr.vy, s * tr.vx + c * tr.vy))
        return out
