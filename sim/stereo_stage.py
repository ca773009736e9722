"""``--perception stereo`` in the loop: render the pair, run the perception pipeline."""

from __future__ import annotations

from stereotrack.perception.pipeline import Estimate, PipelineConfig, StereoPipeline


class StereoPerception:
    """A perception stage over a rendering world: each call renders the stereo pair at the
    world's current state and returns the pipeline's estimate (robot frame, the estimated
    centre of the person). The last frame and estimate stay available to recorders.

    The rendered pair is exactly rectified with an ideal pinhole model, so no remapping is
    needed; the rig's mount pose (footprint frame) turns camera points into robot ones.
    """

    name = "stereo"

    def __init__(self, world, cfg: PipelineConfig) -> None:
        self.world = world
        rig = world.rig
        self.pipeline = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0), cfg)
        self.last_frame = None
        self.last_estimate: Estimate | None = None

    def __call__(self, x: float, y: float) -> tuple[float, float, bool]:
        """(x, y): the true target, unused — stereo sees for itself."""
        frame = self.world.render_stereo()
        est = self.pipeline.process(frame.left, frame.right, frame.mask)
        self.last_frame, self.last_estimate = frame, est
        return est.x, est.y, est.valid
