"""The stereo perception pipeline for one target: a rectified pair → its position in the robot
frame.

disparity (:mod:`.matcher`, optionally only around the predicted target) → detection
(:mod:`.detect`) → a robust statistic over the target's pixels, refined to sub-pixel → one
triangulated point → the robot frame through the camera's mount pose → validity and σ.

Which point the controller uses: stereo sees the body's *surface* and its *outline*, while
eq. 15's distance (and the metrics' ground truth) is to the person's centre. The pipeline
reports both: ``surface_*`` (what was measured: the direction of the silhouette's centre and
the depth of the range cue) and ``x``/``y``, the estimated centre — that point pushed a body
offset further along the horizontal viewing ray (:class:`PipelineConfig` says which cue and
which offset).

Frames: the camera's optical frame is OpenCV's (X right, Y down, Z forward). ``T_robot_cam``
maps it to the robot's *footprint* frame — REP-103 axes with x, y those of the axle midpoint and
z measured up from the floor (ROS's ``base_footprint``), so heights above the floor are direct.
"""

from __future__ import annotations

import math
from dataclasses import dataclass as plain_dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass

from stereotrack.perception.model import DisparityNoise, StereoErrorModel
from stereotrack.perception.params import PARAMS
from stereotrack.perception.stereo.denoise import denoise_pair
from stereotrack.perception.stereo.detect import Detection, DetectorName, make_detector
from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig, to_gray
from stereotrack.perception.stereo.refine import _ndimage, refine_disparity
from stereotrack.perception.validity import (
    REASON_MOTION,
    REASON_RANGE_END,
    VALIDITY_REASONS,
    MotionGate,
    RangeChecks,
)

REASONS = (
    "", "not detected", "too few pixels", "out of disparity range", "at image border",
    *VALIDITY_REASONS,
)  # fmt: skip
"""Why an estimate is invalid ('' when valid); :mod:`stereotrack.perception.validity` says
when an estimate is refused as one stereo cannot have measured."""

RangeCue = Literal["surface", "silhouette"]
"""Where the range comes from (:attr:`PipelineConfig.range_cue`)."""

MIN_SILHOUETTE_ROWS = 10
"""Fewest rows with both outline edges seen in both images for a silhouette disparity."""


def _row_edges(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, first column, last column) of every row of ``mask`` with a pixel in it."""
    rows = np.flatnonzero(mask.any(axis=1))
    sub = mask[rows]
    first = np.argmax(sub, axis=1)
    last = mask.shape[1] - 1 - np.argmax(sub[:, ::-1], axis=1)
    return rows, first, last


def silhouette_disparity(
    left_mask: np.ndarray, right_mask: np.ndarray, border_margin: int = 2
) -> tuple[float, int]:
    """The disparity [px] of a target's outline, from its masks in a rectified pair, and the
    number of rows it used.

    In every row where both masks have pixels, the outline's left edge and its right edge are
    each matched across the images (first column left − first column right, last − last); the
    result is the mean over rows of the two edges' mean. Rows where an edge lies within
    ``border_margin`` px of the image border (cut off by it) are left out. Edges are whole
    pixels, and the mean over rows averages that quantisation out as the outline's edges
    cross pixel columns. NaN (and the count) with fewer than :data:`MIN_SILHOUETTE_ROWS` rows.
    """
    if left_mask.shape != right_mask.shape or left_mask.ndim != 2:
        raise ValueError(
            f"right_mask: expected the shape of left_mask {left_mask.shape}, got {right_mask.shape}"
        )
    rows_l, first_l, last_l = _row_edges(left_mask)
    rows_r, first_r, last_r = _row_edges(right_mask)
    _, il, ir = np.intersect1d(rows_l, rows_r, assume_unique=True, return_indices=True)
    lo, hi = border_margin, left_mask.shape[1] - 1 - border_margin
    ok = (first_l[il] > lo) & (last_l[il] < hi) & (first_r[ir] > lo) & (last_r[ir] < hi)
    n = int(np.count_nonzero(ok))
    if n < MIN_SILHOUETTE_ROWS:
        return math.nan, n
    d = 0.5 * ((first_l[il] - first_r[ir]) + (last_l[il] - last_r[ir]))
    return float(np.mean(d[ok])), n


@dataclass(frozen=True, config=PARAMS)
class PipelineConfig:
    """Parameters of :class:`StereoPipeline` (section ``[stereo]``); the disparity noise its
    estimates are reported with is the error model's σ_d (:class:`DisparityNoise`).

    ``border_margin``: a detection whose box comes within this many pixels of the left or right
    image border is cut off by it. Its depth is still measured, but its direction comes from
    the edge that is not cut, half a ``body_width`` in (a person close by at the side of the
    view is cut long before they are lost); cut on both sides, or with less than a quarter of
    a body width visible, it is invalid ("at image border").

    ``roi``: match only around the target. With a detector that needs no disparity (``color``,
    ``oracle``) the detection comes first and only its box is matched (with the margins the
    matcher needs); False, or the ``depth`` detector, matches the full frame and range.
    ``band`` searches that many disparities around the predicted target disparity at the
    matching scale s, the largest power of two (≤ ``max_scale``) that keeps the predicted
    disparity ≥ ``match_disparity`` px at 1/s resolution; ``band = 0`` searches the full
    range at full resolution (the reference search). ``band = 0`` with ``refine_window = 0``
    and ``refine_max_pixels = 0`` is the full-range pipeline without the band search.

    ``range_cue`` says where the range comes from. ``"silhouette"``: the disparity of the
    outline's edges (:func:`silhouette_disparity`; the colour detector also runs on the right
    image), pushed ``silhouette_offset`` further; a frame where it cannot be measured, or where
    its depth is more than ``silhouette_tolerance`` from that of the median disparity of the
    target's pixels (the right image's blob is something else, an occluder cuts the outline),
    and every frame with a detector other than ``color``, uses the surface cue.
    ``"surface"``: the refined disparity of the target's pixels (the visible surface), pushed
    ``body_offset`` further. The outline of a rounded body lies at its centre's depth whichever
    way it faces, and image noise does not move it where it biases the surface disparity of a
    coarsely textured body; at long range it is coarser than the refined surface (its edges are
    whole pixels), and on a box torso seen square-on it is the front or back face.

    ``validity``: the checks that refuse a range stereo cannot have measured (a body nearer
    than the disparity range, an outline the wrong size for its range, a jump no person
    makes; :mod:`stereotrack.perception.validity`).
    """

    matcher: MatcherConfig = Field(default_factory=MatcherConfig)
    detector: DetectorName = "color"
    min_pixels: StrictInt = Field(
        150, ge=1, description="[pixels] fewest target pixels with a valid disparity"
    )
    border_margin: StrictInt = Field(2, ge=0, description="[px] see above")
    body_width: StrictFloat = Field(
        0.45, gt=0, le=2.0, description="[m] the target's width (a person's shoulders)"
    )
    body_offset: StrictFloat = Field(
        0.09, ge=0, le=1.0, description="[m] seen surface to the estimated centre"
    )
    roi: StrictBool = True
    band: StrictInt = Field(16, ge=0, le=512, multiple_of=16, description="[px] 0 = full range")
    match_disparity: StrictFloat = Field(16.0, gt=0, description="[px]")
    max_scale: Literal[1, 2, 4, 8] = 4
    refine_window: StrictFloat = Field(
        1.0, ge=0, description="[px] refine on pixels this near the median disparity; 0 = all"
    )
    refine_max_pixels: StrictInt = Field(
        2000, ge=0, description="[pixels] refine on at most about this many (a grid); 0 = all"
    )
    denoise: StrictBool = True
    range_cue: RangeCue = "silhouette"
    silhouette_offset: StrictFloat = Field(
        0.035, ge=0, le=1.0, description="[m] outline depth to the estimated centre"
    )
    silhouette_tolerance: StrictFloat = Field(
        0.4, gt=0, description="[m] largest outline-to-surface depth gap the outline is used at"
    )
    validity: RangeChecks = Field(default_factory=RangeChecks)


def _extent_slices(det: Detection, shape: tuple[int, ...]) -> tuple[slice, slice]:
    """(rows, columns) slices of the box that holds all of ``det.mask`` (the whole image when
    the detector does not say): per-pixel work on the target stays inside it."""
    if det.extent is None:
        return slice(0, shape[0]), slice(0, shape[1])
    x0, y0, x1, y1 = det.extent
    return slice(y0, y1 + 1), slice(x0, x1 + 1)


@plain_dataclass(frozen=True)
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
        noise: the disparity noise the estimates' σ is computed with.
    """

    def __init__(
        self,
        K: np.ndarray,
        baseline: float,
        T_robot_cam: np.ndarray,
        cfg: PipelineConfig | None = None,
        doffs: float = 0.0,
        noise: DisparityNoise | None = None,
    ) -> None:
        self.cfg = cfg or PipelineConfig()
        noise = noise or DisparityNoise()
        self.K = np.asarray(K, dtype=float)
        self.f, self.cx, self.cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        self.baseline, self.doffs = float(baseline), float(doffs)
        self.T = np.asarray(T_robot_cam, dtype=float)
        self.error_model = StereoErrorModel(
            focal_px=self.f, baseline=self.baseline, sigma_d=noise.sigma_d, sigma_u=noise.sigma_u
        )
        self.matcher = DisparityMatcher(self.cfg.matcher)
        self.detector = make_detector(self.cfg.detector)
        _ndimage()  # imported now rather than stalling the first frame's refinement
        m = self.cfg.matcher
        self._d_min, self._d_max = m.min_disparity + 0.5, m.min_disparity + m.num_disparities - 1
        self._d_pred: float | None = None  # the last valid estimate's disparity [px]
        self.motion = MotionGate(self.cfg.validity)
        self._grid: tuple[np.ndarray, np.ndarray] | None = None
        self.last_disparity: np.ndarray | None = None
        self.last_detection: Detection | None = None
        self.last_blur = 0.0  # [px] the pre-smoothing the last frame got (0 = none)
        self.last_range_cue = ""  # the last frame's range cue ('' = none chosen)

    @property
    def predicted_disparity(self) -> float | None:
        """The disparity [px] the next band search is centred on: the last valid estimate's,
        or None (first frame, after a loss or :meth:`reset`), which makes the next frame start
        with the coarse full-range pass. Settable, e.g. from a tracker's prediction."""
        return self._d_pred

    @predicted_disparity.setter
    def predicted_disparity(self, value: float | None) -> None:
        self._d_pred = None if value is None else float(value)

    def reset(self) -> None:
        """Forget the previous detection and disparity (the next frame is matched in full) and
        the range the next one's motion is judged against."""
        self._d_pred = None
        self.motion.reset()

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

    # ----------------------------------------------------------------- matching the target
    def _scale_for(self, d_pred: float) -> int:
        """The matching scale: the largest power of two ≤ ``max_scale`` with
        ``d_pred / s ≥ match_disparity``."""
        s = 1
        while 2 * s <= self.cfg.max_scale and d_pred / (2 * s) >= self.cfg.match_disparity:
            s *= 2
        return s

    def _match_scaled(
        self,
        left: np.ndarray,
        right: np.ndarray,
        box: tuple[int, int, int, int],
        s: int,
        disparities: tuple[int, int],
    ) -> np.ndarray:
        """Disparity [full-resolution px] of ``box``, matched at 1/``s`` resolution searching
        ``disparities`` (``(min, count)`` in 1/s-resolution pixels), as a full-size map: each
        low-resolution value (× s) fills its s×s block; NaN outside the box and in the last
        ``H mod s`` rows / ``W mod s`` columns."""
        if s == 1:
            return self.matcher.compute(left, right, roi=box, disparities=disparities)
        h, w = left.shape
        hs, ws = h // s, w // s
        small = [
            cv2.resize(img[: hs * s, : ws * s], (ws, hs), interpolation=cv2.INTER_AREA)
            for img in (left, right)
        ]
        x0, y0, x1, y1 = box
        box_s = (x0 // s, y0 // s, min(x1 // s, ws - 1), min(y1 // s, hs - 1))
        d_s = self.matcher.compute(*small, roi=box_s, disparities=disparities)
        out = np.full((h, w), np.nan, np.float32)
        up = cv2.resize(d_s, (ws * s, hs * s), interpolation=cv2.INTER_NEAREST)
        np.multiply(up, s, out=out[: hs * s, : ws * s])
        return out

    def _full_range(self, s: int) -> tuple[int, int]:
        """The configured disparity range at scale s, as ``(min, count)``."""
        m = self.cfg.matcher
        lo = math.floor(m.min_disparity / s)
        hi = math.ceil(m.max_disparity / s)
        return lo, 16 * math.ceil((hi - lo) / 16)

    def _match_target(self, left: np.ndarray, right: np.ndarray, det: Detection) -> np.ndarray:
        """The disparity map over the detected box (NaN elsewhere), by the band search.

        1. Prediction: the previous valid estimate's disparity; without one (first frame, after
           a loss) a coarse pass — the full range at the coarsest scale — over the box, whose
           median over the target's pixels is the prediction.
        2. The band: ``band`` disparities centred on the prediction, at the scale the
           prediction calls for (:meth:`_scale_for`). Values within 1 px of the band's ends
           (2 px at the top end, OpenCV's sub-pixel fit stops one short of it) may be the
           clamped cost minimum of a pixel whose true disparity lies outside: they are NaN —
           except at an end of the configured range, which the band never crosses (a target
           nearer than the range is measured by its part inside, as by the full search).
        3. Check: the band is accepted if it leaves ≥ ``min_pixels`` target pixels with a
           trusted disparity and at most a quarter of the target's matched pixels at its
           ends. Otherwise (the target moved in depth faster than the band, a wrong
           prediction) the frame is matched again over the full range at that scale.
        """
        cfg, m = self.cfg, self.cfg.matcher
        if not cfg.roi:
            return self.matcher.compute(left, right)
        if cfg.band == 0:
            return self.matcher.compute(left, right, roi=det.box)
        inner = _extent_slices(det, left.shape)
        target = det.mask[inner]
        d_pred = self._d_pred
        if d_pred is None or not math.isfinite(d_pred):
            s = cfg.max_scale
            coarse = self._match_scaled(left, right, det.box, s, self._full_range(s))
            values = coarse[inner][target & np.isfinite(coarse[inner])]
            if values.size == 0:
                return coarse
            d_pred = float(np.median(values))
        s = self._scale_for(d_pred)
        full_lo, _ = self._full_range(s)
        full_hi = math.ceil(m.max_disparity / s)
        # the band stays inside the configured range: a target beyond it is measured as the
        # full search would (by what of it lies inside), not found out of range
        lo = max(min(math.floor(d_pred / s) - cfg.band // 2, full_hi - cfg.band), full_lo)
        band = self._match_scaled(left, right, det.box, s, (lo, cfg.band))
        in_target = band[inner][target]
        matched = np.count_nonzero(np.isfinite(in_target))
        with np.errstate(invalid="ignore"):
            # an end of the band that is an end of the configured range is a true end
            low_end = lo == full_lo and lo * s == m.min_disparity
            high_end = lo + cfg.band >= full_hi
            edge = np.zeros(band.shape, bool)
            if not low_end:
                edge |= band < (lo + 1) * s
            if not high_end:
                edge |= band > (lo + cfg.band - 2) * s
        n_edge = int(np.count_nonzero(edge[inner][target]))
        if matched - n_edge >= cfg.min_pixels and 4 * n_edge <= matched:
            band[edge] = np.nan
            return band
        return self._match_scaled(left, right, det.box, s, self._full_range(s))

    # ----------------------------------------------------------------- the pipeline
    def process(
        self,
        left_rgb: np.ndarray,
        right_rgb: np.ndarray,
        truth_mask: np.ndarray | None = None,
        t: float | None = None,
    ) -> Estimate:
        """One rectified pair (H×W×3 uint8 RGB) → an estimate. ``truth_mask`` feeds the
        oracle detector (ignored by the others). ``t`` [s]: the pair's time, for the
        plausible-motion test (None: not tested, a frame interval is not assumed)."""
        left = to_gray(left_rgb)
        self.last_blur = 0.0
        self.last_range_cue = ""
        d_silhouette = math.nan
        if self.cfg.denoise:
            left_rgb, right_rgb, self.last_blur = denoise_pair(left_rgb, right_rgb, left)
            if self.last_blur:
                left = to_gray(left_rgb)
        right = to_gray(right_rgb)
        if not self.detector.needs_disparity:
            # detection first, then matching only the target's box
            det = self.detector.detect(left_rgb, None, None, truth_mask)
            self.last_detection = det
            if det is None:
                self.last_disparity = None
                self._d_pred = None
                return Estimate(False, "not detected")
            disparity = self._match_target(left, right, det)
            self.last_disparity = disparity
            if self.cfg.range_cue == "silhouette" and self.detector.name == "color":
                right_det = self.detector.detect(right_rgb, None, None, None)
                if right_det is not None:
                    d_silhouette, _ = silhouette_disparity(
                        det.mask, right_det.mask, self.cfg.border_margin
                    )
        else:
            # the depth detector finds the target in the disparity: the full frame, full range
            disparity = self.matcher.compute(left, right)
            self.last_disparity = disparity
            det = self.detector.detect(left_rgb, disparity, self.points(disparity), truth_mask)
            self.last_detection = det
            if det is None:
                return Estimate(False, "not detected")
        est = self._estimate(left, right, det, disparity, d_silhouette)
        if est.valid:
            if self.motion.check(t, est.range, est.sigma_range):
                self.motion.accept(t, est.range, est.sigma_range)
            else:
                est = Estimate(
                    False, REASON_MOTION, disparity=est.disparity, n_pixels=est.n_pixels,
                    detector=est.detector, box=est.box,
                )  # fmt: skip
        self._d_pred = est.disparity if est.valid else None
        return est

    def _estimate(
        self,
        left: np.ndarray,
        right: np.ndarray,
        det: Detection,
        disparity: np.ndarray,
        d_silhouette: float = math.nan,
    ) -> Estimate:
        """The estimate from a detection and the disparity map over it (and the outline's
        disparity, NaN when not measured: see ``range_cue``)."""
        cfg = self.cfg
        w = left.shape[1]
        x0, x1 = det.box[0], det.box[2]
        # per-pixel work only inside the mask's extent (the same pixels, in the same order)
        inner = _extent_slices(det, left.shape)
        ey0 = inner[0].start
        disp = disparity[inner]
        usable = det.mask[inner] & np.isfinite(disp)
        n = int(np.count_nonzero(usable))
        common = {"n_pixels": n, "detector": det.detector, "box": det.box}
        cut_left, cut_right = x0 < cfg.border_margin, x1 > w - 1 - cfg.border_margin
        if cut_left and cut_right:
            return Estimate(False, "at image border", **common)
        if n < cfg.min_pixels:
            return Estimate(False, "too few pixels", **common)
        values = disp[usable]
        d0 = float(np.median(values))
        if not (self._d_min <= d0 <= self._d_max):
            return Estimate(False, "out of disparity range", disparity=d0, **common)
        probe, n_target = self._probe(left, right, det)
        if cfg.validity.nearer_than_range(values, probe, n_target, cfg.matcher.max_disparity):
            return Estimate(False, REASON_RANGE_END, disparity=d0, **common)
        offset = cfg.body_offset
        fb = self.f * self.baseline
        # in depth, not disparity: how far the outline lies behind the visible surface is a
        # body length, and a noise-biased surface median must not change which frames pass
        if self._d_min <= d_silhouette <= self._d_max and d_silhouette + self.doffs > 0 and (
            abs(fb / (d_silhouette + self.doffs) - fb / (d0 + self.doffs))
            <= cfg.silhouette_tolerance
        ):  # fmt: skip
            d, offset = d_silhouette, cfg.silhouette_offset
            self.last_range_cue = "silhouette"
        else:
            d = self._refine(left, right, inner, disp, usable, d0)
            self.last_range_cue = "surface"
        z = fb / (d + self.doffs)
        y0, y1 = det.box[1], det.box[3]
        refused = cfg.validity.size(x1 - x0 + 1, y1 - y0 + 1, z, self.f, cut_left or cut_right)
        if refused:
            return Estimate(False, refused, disparity=d, **common)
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
        Y = (float(np.median(np.nonzero(usable)[0] + ey0)) - self.cy) / self.f * z
        sx, sy = self.to_robot(X, Y, z)
        cx_, cy_ = self.to_robot(0.0, 0.0, 0.0)  # the camera's own footprint position
        dx, dy = sx - cx_, sy - cy_
        norm = math.hypot(dx, dy)
        ex, ey = sx + offset * dx / norm, sy + offset * dy / norm
        sigma = float(self.error_model.depth_sigma(z))
        return Estimate(True, "", ex, ey, sx, sy, d, sigma, n, det.detector, det.box)

    def _probe(
        self, left: np.ndarray, right: np.ndarray, det: Detection
    ) -> tuple[np.ndarray | None, int]:
        """The probe (:meth:`RangeChecks.beyond`): the detection's box matched at
        1/``probe_scale`` over ``probe_range`` times the configured range. Returns the
        target's finite probe disparities [full-resolution px] (None: no probe) and the
        number of target pixels."""
        v = self.cfg.validity
        inner = _extent_slices(det, left.shape)
        target = det.mask[inner]
        n_target = int(np.count_nonzero(target))
        if v.probe_scale == 0:
            return None, n_target
        m = self.cfg.matcher
        probe = self._match_scaled(
            left, right, det.box, v.probe_scale, v.probe_disparities(m.max_disparity)
        )
        d = probe[inner][target]
        return d[np.isfinite(d)], n_target

    def _refine(
        self,
        left: np.ndarray,
        right: np.ndarray,
        inner: tuple[slice, slice],
        disp: np.ndarray,
        usable: np.ndarray,
        d0: float,
    ) -> float:
        """The surface cue: one sub-pixel disparity [px] for the target's pixels ``usable``
        (of the box ``inner``, whose disparities are ``disp``), from their median ``d0``."""
        cfg = self.cfg
        h, w = left.shape
        ey0, ex0 = inner[0].start, inner[1].start
        ey1, ex1 = inner[0].stop - 1, inner[1].stop - 1
        # sub-pixel refinement of one shift, on the pixels the single-shift model fits: those
        # within refine_window of the median (a near person spans ±6 px of disparity, and a
        # fit over all of it rarely converges)
        near = np.zeros((h, w), bool)
        near[inner] = usable
        if cfg.refine_window > 0:
            near[inner] &= np.abs(disp - d0) <= cfg.refine_window
        # converged at steps < 1e-3 px (250× below sigma_d): with 1e-4 over half of the near
        # fits crept for 10 steps and "failed" (measured on follow_circle frames); the range's
        # σ comes from the error model, so the fit's own standard error is not computed
        d, _ = refine_disparity(
            left, right, near, d0, max_pixels=cfg.refine_max_pixels or None, tolerance=1e-3,
            bounds=(ex0, ey0, ex1, ey1), standard_error=False,
        )  # fmt: skip
        return d
