"""``--perception stereo`` in the loop: render the pair, run the perception pipeline — the
single-target one (:class:`StereoPerception`) or, with the people tracker, the one that finds
and tracks everyone (:class:`StereoPeopleStage`)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import cv2
import numpy as np

from stereotrack.control.follower import SafetyParams
from stereotrack.control.robot import Odometry
from stereotrack.perception.model import DisparityNoise
from stereotrack.perception.noise import ImageNoise
from stereotrack.perception.people.appearance import AppearanceParams
from stereotrack.perception.people.frames import PeopleFrames
from stereotrack.perception.people.pipeline import PeoplePipelineParams, PersonEstimate
from stereotrack.perception.people.track import PeopleFrame, PeopleTracker
from stereotrack.perception.stage import Est
from stereotrack.perception.stereo.pipeline import Estimate, PipelineConfig, StereoPipeline
from stereotrack.sim.people_stage import Seen
from stereotrack.sim.worlds.pybullet import PyBulletWorld

BODY_RADIUS = 0.6
"""[m] depth points this near the followed person's estimated centre are theirs: arm's reach
(a hand swinging back passes ~0.4 m behind the torso's centre) plus the estimate's error; with
0.35 m a swinging hand 0.6 m ahead of the robot read as an obstacle and braked it."""


class StereoPerception:
    """A perception stage over a rendering world: each call renders the stereo pair at the
    world's current state and returns the pipeline's estimate (robot frame, the estimated
    centre of the person). The last frame and estimate stay available to recorders.

    The rendered pair is exactly rectified with an ideal pinhole model, so no remapping is
    needed; the rig's mount pose (footprint frame) turns camera points into robot ones. With
    ``image_noise`` (perception.noise.ImageNoise) the pair is degraded first, and that degraded
    pair is what ``last_pair`` holds (and what --dump-images records).

    Timing (for ``stereotrack bench``): ``perception_seconds`` accumulates the wall time of
    the pipeline alone (``time.perf_counter``); the world's ``render_seconds`` /
    ``render_calls`` hold the rendering side.
    """

    name = "stereo"

    def __init__(
        self,
        world: PyBulletWorld,
        cfg: PipelineConfig,
        image_noise: ImageNoise | None = None,
        noise: DisparityNoise | None = None,
    ) -> None:
        self.world = world
        self.image_noise = image_noise
        rig = world.rig
        self.pipeline = StereoPipeline(
            rig.K, rig.baseline, rig.mount_pose_robot(0.0), cfg, noise=noise
        )
        self.last_pair = None
        self.last_estimate: Estimate | None = None
        self.perception_seconds = 0.0

    def __call__(self, x: float, y: float) -> tuple[float, float, bool]:
        """(x, y): the true target, unused — stereo sees for itself."""
        frame = self.world.render_stereo()
        if self.image_noise is not None:  # recorders see what perception saw
            frame = replace(
                frame,
                **dict(
                    zip(("left", "right"), self.image_noise(frame.left, frame.right), strict=True)
                ),
            )
        t0 = time.perf_counter()
        est = self.pipeline.process(frame.left, frame.right, frame.mask, t=self.world.time)
        self.perception_seconds += time.perf_counter() - t0
        self.last_pair, self.last_estimate = frame, est
        return est.x, est.y, est.valid

    # what recorders draw: the detection box, the matched disparity, why nothing was found
    @property
    def last_box(self):
        return None if self.last_estimate is None else self.last_estimate.box

    @property
    def last_disparity(self):
        return self.pipeline.last_disparity

    @property
    def last_reason(self) -> str:
        return "" if self.last_estimate is None else self.last_estimate.reason


class StereoPeopleStage:
    """Everyone seen in the rendered pair, tracked; the tracker's target goes to the follower.

    Each call renders the pair (degraded by ``image_noise`` if given), finds every person in
    it from stereo geometry alone (:class:`~stereotrack.perception.people.pipeline.
    PeoplePipeline`: no colour prior; the tracks' predictions guide its fine pass), describes
    each one's clothing from the left image (upper and lower body histograms) and hands the
    detections to the tracker. The safety stop's clearance comes from the depth: the coarse
    pass's points above the floor (people, furniture, walls alike) inside the corridor ahead,
    the person followed left out beyond ``safety.stop_distance``; a body needs
    ``CLEARANCE_POINTS`` points to count, so stray matches do not stop the robot.

    Args:
        world: a rendering world (PyBullet). params: the people pipeline's parameters.
        tracker: the multi-person tracker. odometry: the robot's dead reckoning (the
            tracker's ground-fixed frame). safety: the corridor watched ahead.
        appearance: the descriptor's binning. image_noise: applied to the rendered pair.
    """

    name = "stereo"
    CLEARANCE_POINTS = 12

    def __init__(
        self,
        world: PyBulletWorld,
        params: PeoplePipelineParams,
        tracker: PeopleTracker,
        odometry: Odometry,
        safety: SafetyParams,
        appearance: AppearanceParams,
        image_noise: ImageNoise | None = None,
    ) -> None:
        self.world, self.odometry = world, odometry
        self.safety, self.image_noise = safety, image_noise
        rig = world.rig
        self.frames = PeopleFrames(
            rig.K, rig.baseline, rig.mount_pose_robot(0.0), params, tracker, appearance
        )
        self.pipeline = self.frames.pipeline
        self.last_pair = None
        self.last_estimates: list[PersonEstimate] = []
        self.last_people: PeopleFrame | None = None
        self.last_detections: list[Seen] = []
        self.clearance = math.inf
        self.perception_seconds = 0.0

    def __call__(self, x: float, y: float) -> Est:
        """(x, y): the true target, unused — stereo sees for itself."""
        frame = self.world.render_stereo()
        if self.image_noise is not None:  # recorders see what perception saw
            left, right = self.image_noise(frame.left, frame.right)
            frame = replace(frame, left=left, right=right)
        odo = self.odometry
        pose = (odo.x, odo.y, odo.theta)
        t0 = time.perf_counter()
        people = self.frames.step(frame.left, frame.right, self.world.time, pose)
        self.perception_seconds += time.perf_counter() - t0
        found = self.frames.last_estimates
        self.last_pair, self.last_estimates, self.last_people = frame, found, people
        self.last_detections = [Seen(e.x, e.y, e.box) for e in found]
        self.clearance = self._clearance(people)
        return people.target.est()

    def _clearance(self, people: PeopleFrame) -> float:
        """The free distance [m] ahead from the depth (see the class docstring)."""
        cloud = self.pipeline.last_cloud
        if cloud is None or not self.pipeline.coarse_ran or cloud.x.size == 0:
            return self.clearance if cloud is not None else math.inf
        s = self.safety
        ahead = (cloud.x > 0.0) & (np.abs(cloud.y) <= s.corridor)
        tx, ty, tv = people.target.est()
        if tv:  # the person followed keeps their distance by the distance controller
            body = np.hypot(cloud.x - tx, cloud.y - ty) <= BODY_RADIUS
            ahead &= ~body | (cloud.x <= s.stop_distance)
        xs = np.sort(cloud.x[ahead])
        k = self.CLEARANCE_POINTS
        return float(xs[k - 1]) if xs.size >= k else math.inf

    # what recorders draw: the people are marked one by one; the coarse pass's disparity
    last_box = None

    @property
    def last_disparity(self) -> np.ndarray | None:
        """The coarse pass's disparity [px] brought to the full image (nearest neighbour)."""
        d = self.pipeline.last_coarse_disparity
        if d is None or self.last_pair is None:
            return None
        h, w = self.last_pair.left.shape[:2]
        s = self.pipeline.params.coarse.scale
        return cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST) * np.float32(s)

    @property
    def last_reason(self) -> str:
        return "" if self.last_people is None else self.last_people.state
