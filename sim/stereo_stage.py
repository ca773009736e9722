"""``--perception stereo`` in the loop: render the pair, run the perception pipeline."""

from __future__ import annotations

import time
from dataclasses import replace

from stereotrack.perception.model import DisparityNoise
from stereotrack.perception.noise import ImageNoise
from stereotrack.perception.stereo.pipeline import Estimate, PipelineConfig, StereoPipeline
from stereotrack.sim.worlds.pybullet import PyBulletWorld


class StereoPerception:
    """A perception stage over a rendering world: each call renders the stereo pair at the
    world's current state and returns the pipeline's estimate (robot frame, the estimated
    centre of the person). The last frame and estimate stay available to recorders.

    The rendered pair is exactly rectified with an ideal pinhole model, so no remapping is
    needed; the rig's mount pose (footprint frame) turns camera points into robot ones. With
    ``image_noise`` (perception.noise.ImageNoise) the pair is degraded first, and that degraded
    pair is what ``last_frame`` holds (and what --dump-images records).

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
        self.last_frame = None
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
        est = self.pipeline.process(frame.left, frame.right, frame.mask)
        self.perception_seconds += time.perf_counter() - t0
        self.last_frame, self.last_estimate = frame, est
        return est.x, est.y, est.valid
