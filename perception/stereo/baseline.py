"""The naive baseline the pipeline is benchmarked against: full-frame, full-range stock OpenCV
StereoSGBM and the median disparity over the detected blob.

What it leaves out, on purpose, compared with :class:`.pipeline.StereoPipeline`: no
full-field-of-view padding, no region of interest or disparity band (every pixel, every
disparity, every frame), no speckle filtering, no sub-pixel refinement, no border handling.
What it shares, so that a comparison on the same frames measures the matching and the statistic
and nothing else: the detector (run on the left image), the triangulation Z = f·B/(d + doffs),
the direction of the silhouette's bisector, the camera mount and the ``body_offset`` from the
seen surface to the estimated centre.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from stereotrack.perception.stereo.matcher import to_gray
from stereotrack.perception.stereo.pipeline import Estimate, PipelineConfig, StereoPipeline

__all__ = ["NaivePipeline", "naive_estimate"]


class NaivePipeline(StereoPipeline):
    """Full-frame stock SGBM + blob median (see the module doc); same constructor and
    :meth:`process` as :class:`.pipeline.StereoPipeline`.

    The matcher is ``cv2.StereoSGBM_create(0, num_disparities, block_size)`` with OpenCV's
    recommended penalties P1 = 8·block², P2 = 32·block² (grey images) and everything else at
    OpenCV's defaults; ``num_disparities`` and ``block_size`` come from ``cfg.matcher``.
    """

    def __init__(self, K, baseline, T_robot_cam, cfg: PipelineConfig | None = None, doffs=0.0):
        cfg = cfg or PipelineConfig()
        if cfg.detector == "depth":
            raise ValueError("NaivePipeline: detector 'depth' needs the pipeline's matcher")
        super().__init__(K, baseline, T_robot_cam, cfg, doffs)
        m = cfg.matcher
        b2 = m.block_size**2
        self.sgbm = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=m.num_disparities, blockSize=m.block_size,
            P1=8 * b2, P2=32 * b2,
        )  # fmt: skip

    def process(self, left_rgb, right_rgb, truth_mask=None) -> Estimate:
        left, right = to_gray(left_rgb), to_gray(right_rgb)
        raw = self.sgbm.compute(left, right)
        disparity = np.where(raw > 0, raw.astype(np.float32) / 16.0, np.nan).astype(np.float32)
        self.last_disparity = disparity
        det = self.detector.detect(left_rgb, None, None, truth_mask)
        self.last_detection = det
        if det is None:
            return Estimate(False, "not detected")
        usable = det.mask & np.isfinite(disparity)
        n = int(np.count_nonzero(usable))
        common = {"n_pixels": n, "detector": det.detector, "box": det.box}
        if n < self.cfg.min_pixels:
            return Estimate(False, "too few pixels", **common)
        d = float(np.median(disparity[usable]))
        z = self.f * self.baseline / (d + self.doffs)
        x0, _, x1, _ = det.box
        direction = 0.5 * (
            math.atan((x0 - 0.5 - self.cx) / self.f) + math.atan((x1 + 0.5 - self.cx) / self.f)
        )
        Y = (float(np.median(np.nonzero(usable)[0])) - self.cy) / self.f * z
        sx, sy = self.to_robot(math.tan(direction) * z, Y, z)
        cx_, cy_ = self.to_robot(0.0, 0.0, 0.0)
        norm = math.hypot(sx - cx_, sy - cy_)
        off = self.cfg.body_offset / norm
        ex, ey = sx + off * (sx - cx_), sy + off * (sy - cy_)
        sigma = float(self.error_model.depth_sigma(z))
        return Estimate(True, "", ex, ey, sx, sy, d, sigma, n, det.detector, det.box)


def naive_estimate(
    left_rgb: np.ndarray,
    right_rgb: np.ndarray,
    K: np.ndarray,
    baseline: float,
    T_robot_cam: np.ndarray,
    cfg: PipelineConfig | None = None,
    truth_mask: np.ndarray | None = None,
) -> Estimate:
    """One rectified pair through the naive baseline (:class:`NaivePipeline`). Builds the
    matcher each call: to time many frames, make one :class:`NaivePipeline` and call its
    ``process``."""
    return NaivePipeline(K, baseline, T_robot_cam, cfg).process(left_rgb, right_rgb, truth_mask)
