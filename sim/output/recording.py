"""Recording stages around a run: ``--dump-images`` (a recorded dataset, what ``process`` reads) and
``--video`` (left camera with the overlay | right camera | disparity, H.264). They observe the
loop at every perception update and never change what it does."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stereotrack.perception.calib import StereoCalibration
from stereotrack.perception.dispio import preview_image
from stereotrack.sim.output.frames import FrameDumper, draw_overlay, mask_box, true_disparity
from stereotrack.sim.output.video import VideoWriter, panels


class FrameRecorder:
    """Render the stereo pair at each perception update; write ``frames/`` and/or ``video.mp4``.

    Args:
        out_dir: the run folder. world: a rendering world (PyBullet). fps: the camera rate [Hz].
        dump: write ``frames/`` (left/right PNGs, calib.yaml with the mount pose, timestamps.csv,
            ground_truth.csv, disparity/ and overlay/).
        video: write ``video.mp4``: the left camera with the overlay, the right camera and the
            disparity (colour map and bar), side by side.
        perception: the run's stereo perception stage, if any: its frames are reused (no second
            rendering) and its disparity and detection are drawn; otherwise the frame is
            rendered here and disparity/ holds the true disparity f·B/Z.
        ndisp: the disparity search range written into calib.yaml (what ``process`` searches
            by default): the run's ``stereo.matcher.num_disparities``, so offline processing
            searches what the live pipeline searched; also the top of the disparity colour
            scale.
        frames_dir: where the dataset goes (default ``out_dir/frames``).
    """

    def __init__(
        self,
        out_dir: Path,
        world,
        fps: float,
        *,
        dump: bool,
        video: bool,
        perception=None,
        ndisp: int | None = None,
        frames_dir: Path | None = None,
    ) -> None:
        self.world = world
        self.perception = perception if hasattr(perception, "last_frame") else None
        rig = world.rig
        self.rig = rig
        mount = rig.mount_pose_robot(world.robot.wheel_radius)
        self._inv_mount = np.linalg.inv(mount)
        self._eye_z = mount[2, 3]  # camera height in the robot frame [m]
        self.dumper = None
        self.video = None
        self._top = float(ndisp) if ndisp else None  # [px] the disparity colour scale
        if dump:
            calib = StereoCalibration.ideal(
                rig.K, rig.baseline, (rig.width, rig.height),
                T_robot_cam=rig.mount_pose_robot(0.0), ndisp=ndisp,
            )  # fmt: skip
            self.frames_dir = frames_dir if frames_dir is not None else out_dir / "frames"
            self.dumper = FrameDumper(self.frames_dir, calib, max_disparity=self._top)
        if video:
            bar = preview_image(np.zeros((rig.height, rig.width), np.float32), self._top)
            size = (2 * rig.width + bar.shape[1], rig.height)
            self.video = VideoWriter(out_dir / "video.mp4", fps, size)
        self._index = 0

    def __call__(self, t: float, truth_xy: tuple, est: tuple) -> None:
        """One perception update: ``truth_xy`` the human in the robot frame [m], ``est`` the
        perceived (est_x, est_y, valid)."""
        stage = self.perception
        frame = stage.last_frame if stage is not None else self.world.render_stereo()
        est_x, est_y, valid = est
        estimate_px = None
        text = f"t={t:6.2f}s  no estimate"
        if valid:
            # the estimate is a floor position: draw it at the camera's height
            cam = self._inv_mount @ np.array([est_x, est_y, self._eye_z, 1.0])
            if cam[2] > 0:
                estimate_px = tuple(self.rig.project(cam[None, :3])[0])
            text = f"t={t:6.2f}s  range {np.hypot(est_x, est_y):5.2f} m"
        if stage is not None:  # what stereo perception saw: its detection and disparity
            estimate = stage.last_estimate
            box, disparity = estimate.box, stage.pipeline.last_disparity
            if not valid:
                text += f" ({estimate.reason})"
        else:  # ground truth: the human's mask and the true disparity f·B/Z
            box, disparity = mask_box(frame.mask), true_disparity(frame, self.rig)
        if disparity is None:  # nothing matched this frame (e.g. the target not detected)
            disparity = np.full((self.rig.height, self.rig.width), np.nan, np.float32)
        overlay = draw_overlay(frame, self.rig, box=box, estimate_px=estimate_px, text=text)
        if self.dumper is not None:
            self.dumper.add(frame, self._index, truth_xy, overlay=overlay, disparity=disparity)
        if self.video is not None:
            preview = preview_image(disparity, self._top)
            self.video.write(panels(overlay, frame.right, preview))
        self._index += 1

    def close(self) -> None:
        if self.dumper is not None:
            self.dumper.close()
        if self.video is not None:
            self.video.close()
