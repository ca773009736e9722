"""The stereo perception pipeline: a rectified pair → the human's position in the robot frame.

disparity (:mod:`.stereo`, optionally only around the predicted target) → detection
(:mod:`.detect`) → a robust statistic over the target's pixels, refined to sub-pixel → one
triangulated point → the robot frame through the camera's mount pose → validity and σ.

Which point the controller uses: stereo sees the *near surface* of the body, while eq. 15's
distance (and the metrics' ground truth) is to the person's centre. The pipeline therefore
reports both: ``surface_*`` (what was measured: the direction of the silhouette's centre and
the refined depth of the visible pixels) and ``x``/``y``, the estimated centre — the surface
point pushed ``body_offset`` metres further along the horizontal viewing ray. The default,
0.09 m, is what we measured for the shipped proxy: its torso is 0.25 m deep, but the legs and
the part of a side face in view pull the matched depth back; with 0.15 m the follow runs kept a
+6 cm range bias, with 0.09 m it is −0.2 cm (follow_circle, 60 s). The controller uses the
centre; accuracy is judged surface against surface truth (tests/test_perception_accuracy.py)
and centre against centre truth (summary.json's perception block).

Frames: the camera's optical frame is OpenCV's (X right, Y down, Z forward). ``T_robot_cam``
maps it to the robot's *footprint* frame — REP-103 axes with x, y those of the axle midpoint and
z measured up from the floor (ROS's ``base_footprint``), so heights above the floor are direct.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .detect import Detection, make_detector
from .model import StereoErrorModel
from .stereo import DisparityMatcher, MatcherConfig, refine_disparity, to_gray

REASONS = ("", "not detected", "too few pixels", "out of disparity range", "at image border")
"""Why an estimate is invalid ('' when valid)."""


@dataclass(frozen=True)
class PipelineConfig:
    """Parameters of :class:`StereoPipeline` (the ``[stereo]`` section of a scenario).

    Attributes:
        matcher: disparity matcher settings.
        detector: ``color``, ``depth`` or ``oracle``.
        min_pixels: fewest target pixels with a valid disparity for an estimate.
        border_margin: a detection whose box comes within this many pixels of the left or right
            image border is cut off by it. Its depth is still measured, but its direction comes
            from the edge that is not cut, half a ``body_width`` in (a person close by at the
            side of the view is cut long before they are lost); cut on both sides, or with
            less than a quarter of a body width visible, it is invalid ("at image border").
        body_width: the target's width [m] (the proxy's 0.45 m; a person's shoulders).
        body_offset: metres from the seen surface to the estimated centre (see module doc).
        sigma_d: the disparity noise [px] of the stereo error model σ_Z = Z²σ_d/(f·B).
        roi: match only a band around the previous detection (grown by ``roi_margin`` px).
    """

    matcher: MatcherConfig = field(default_factory=MatcherConfig)
    detector: str = "color"
    min_pixels: int = 150
    border_margin: int = 2
    body_width: float = 0.45
    body_offset: float = 0.09
    sigma_d: float = 0.25
    roi: bool = True
    roi_margin: int = 24


@dataclass(frozen=True)
class Estimate:
    """One frame's result. Positions [m] in the robot frame (REP-103), bearings [rad] positive
    to the left, ``sigma_range`` [m] from the stereo error model; NaN where invalid."""

    valid: bool
    reason: str
    x: float = math.nan
    y: float = math.nan
    surface_x: float = math.nan
    surface_y: float = math.nan
    disparity: float = math.nan
    sigma_range: float = math.nan
    n_pixels: int = 0
    detector: str = ""
    box: tuple[int, int, int, int] | None = None

    @property
    def range(self) -> float:
        return math.hypot(self.x, self.y)

    @property
    def bearing(self) -> float:
        return math.atan2(self.y, self.x)


class StereoPipeline:
    """A rectified stereo pair → :class:`Estimate`.

    Args:
        K: 3×3 intrinsics of the rectified left camera [px]. baseline: B [m].
        T_robot_cam: 4×4 footprint-from-left-camera transform (see the module doc).
        cfg: parameters. doffs: cx_right − cx_left [px] of the rectified pair (Middlebury's
            doffs; 0 for a zero-disparity rectification): Z = f·B/(d + doffs).
    """

    def __init__(
        self,
        K: np.ndarray,
        baseline: float,
        T_robot_cam: np.ndarray,
        cfg: PipelineConfig | None = None,
        doffs: float = 0.0,
    ) -> None:
        self.cfg = cfg or PipelineConfig()
        self.K = np.asarray(K, dtype=float)
        self.f, self.cx, self.cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        self.baseline, self.doffs = float(baseline), float(doffs)
        self.T = np.asarray(T_robot_cam, dtype=float)
        self.error_model = StereoErrorModel(self.f, self.baseline, self.cfg.sigma_d)
        self.matcher = DisparityMatcher(self.cfg.matcher)
        self.detector = make_detector(self.cfg.detector)
        m = self.cfg.matcher
        self._d_min, self._d_max = m.min_disparity + 0.5, m.min_disparity + m.num_disparities - 1
        self._roi: tuple[int, int, int, int] | None = None
        self._grid: tuple[np.ndarray, np.ndarray] | None = None
        self.last_disparity: np.ndarray | None = None
        self.last_detection: Detection | None = None

    def reset(self) -> None:
        """Forget the previous detection (the next frame is matched in full)."""
        self._roi = None

    # ----------------------------------------------------------------- geometry
    def _rays(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        if self._grid is None or self._grid[0].shape != shape:
            v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float32)
            self._grid = ((u - self.cx) / self.f, (v - self.cy) / self.f)
        return self._grid

    def points(self, disparity: np.ndarray) -> np.ndarray:
        """H×W×3 footprint-frame points [m] of every valid disparity (NaN elsewhere)."""
        rx, ry = self._rays(disparity.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(disparity > 0, self.f * self.baseline / (disparity + self.doffs), np.nan)
        cam = np.stack([rx * z, ry * z, z], axis=-1)
        return cam @ self.T[:3, :3].T + self.T[:3, 3]

    def to_robot(self, X: float, Y: float, Z: float) -> tuple[float, float]:
        """A camera-frame point [m] → robot-frame (x, y) [m]."""
        p = self.T[:3, :3] @ np.array([X, Y, Z]) + self.T[:3, 3]
        return float(p[0]), float(p[1])

    # ----------------------------------------------------------------- the pipeline
    def process(
        self,
        left_rgb: np.ndarray,
        right_rgb: np.ndarray,
        truth_mask: np.ndarray | None = None,
    ) -> Estimate:
        """One rectified pair (H×W×3 uint8 RGB) → an estimate. ``truth_mask`` feeds the
        oracle detector (ignored by the others)."""
        cfg = self.cfg
        left, right = to_gray(left_rgb), to_gray(right_rgb)
        h, w = left.shape
        roi = self._roi if cfg.roi and self.detector.name != "depth" else None
        disparity = self.matcher.compute(left, right, roi=roi)
        self.last_disparity = disparity
        points = self.points(disparity) if self.detector.name == "depth" else None
        det = self.detector.detect(left_rgb, disparity, points, truth_mask)
        self.last_detection = det
        if det is None:
            self._roi = None
            return Estimate(False, "not detected")
        x0, y0, x1, y1 = det.box
        m = cfg.roi_margin
        self._roi = (max(0, x0 - m), max(0, y0 - m), min(w - 1, x1 + m), min(h - 1, y1 + m))
        if roi is not None and not (
            roi[0] <= x0 and roi[1] <= y0 and x1 <= roi[2] and y1 <= roi[3]
        ):
            # the target grew out of the matched band: this frame again, in full
            self._roi = None
            return self.process(left_rgb, right_rgb, truth_mask)
        usable = det.mask & np.isfinite(disparity)
        n = int(np.count_nonzero(usable))
        common = {"n_pixels": n, "detector": det.detector, "box": det.box}
        cut_left, cut_right = x0 < cfg.border_margin, x1 > w - 1 - cfg.border_margin
        if cut_left and cut_right:
            return Estimate(False, "at image border", **common)
        if n < cfg.min_pixels:
            return Estimate(False, "too few pixels", **common)
        d0 = float(np.median(disparity[usable]))
        if not (self._d_min <= d0 <= self._d_max):
            return Estimate(False, "out of disparity range", disparity=d0, **common)
        d, _ = refine_disparity(left, right, usable, d0)
        z = self.f * self.baseline / (d + self.doffs)
        # Direction: the bisector of the silhouette's two edge rays (pixel edges x0 − ½ and
        # x1 + ½). For a round body it is exactly the centre's direction; the median column of
        # the visible pixels is pulled toward a side face seen at an angle.
        edge_left = math.atan((x0 - 0.5 - self.cx) / self.f)
        edge_right = math.atan((x1 + 0.5 - self.cx) / self.f)
        if cut_left or cut_right:
            half = math.atan(0.5 * cfg.body_width / z)
            if edge_right - edge_left < 0.5 * half:
                return Estimate(False, "at image border", disparity=d, **common)
            direction = edge_right - half if cut_left else edge_left + half
        else:
            direction = 0.5 * (edge_left + edge_right)
        X = math.tan(direction) * z
        Y = (float(np.median(np.nonzero(usable)[0])) - self.cy) / self.f * z
        sx, sy = self.to_robot(X, Y, z)
        cx_, cy_ = self.to_robot(0.0, 0.0, 0.0)  # the camera's own footprint position
        dx, dy = sx - cx_, sy - cy_
        norm = math.hypot(dx, dy)
        ex, ey = sx + cfg.body_offset * dx / norm, sy + cfg.body_offset * dy / norm
        sigma = float(self.error_model.depth_sigma(z))
        return Estimate(True, "", ex, ey, sx, sy, d, sigma, n, det.detector, det.box)
