"""Every person in a rectified stereo pair: position, range, bearing and σ, from geometry.

1. Coarse pass: the full frame matched at 1/``coarse.scale`` resolution over the full
   disparity range → the floor plane and person candidates (:class:`.detect.PeopleDetector`
   with the lenient ``coarse.gates``). With predicted positions from a tracker the coarse pass
   may run only every ``coarse_every`` frames; a prediction that no candidate explains adds
   a candidate of its own (the person's box at the predicted range).
2. Fine pass, per candidate: its box, widened by ``roi_margin``, matched at full resolution
   (coarser for a near person, see ``match_disparity``) in a band of disparities around the
   candidate's own; a value that the full-range coarse values around its pixel refute (a
   band alias of a repetitive texture or of an untextured near body) is dropped
   (``coarse_check``); detection again with the full gates.
3. Range: the torso's points (a band of the height above the floor, 45–75 % by default), the
   median of their horizontal distances — their disparities first corrected to sub-pixel on
   the images themselves (:func:`refine_disparity`) when the torso is nearly one disparity
   (far away, where the matcher's pixel-locking matters). Bearing: the middle of the torso's
   extent in bearing. The controller wants the body's centre on the floor: the torso's
   surface point is pushed a body offset further along the horizontal viewing ray
   (:func:`.detect.body_offset`: larger seen from the side; the view told apart by the
   walking direction of the tracker's prediction nearest the person when they walk at least
   ``walking_speed``, else by the torso's width); a walker's torso leads their centre, and the
   part of that across the ray is taken off (:func:`.detect.walk_lean`).
4. σ: the stereo error model (:class:`~stereotrack.perception.model.StereoErrorModel`):
   σ_range = Z²σ_d/(f·B), σ_bearing = σ_u/f; the covariance adds ``offset_sigma`` along the
   ray for the body offset's spread (orientation, pose, build), and ``cut_sigma`` across it
   for a person the image's side cuts (the part left in view pulls the centre inwards; its
   range, from the torso points in view, is as good as anyone's).
5. Trust: a detection nearer than the disparity range can measure (its torso's disparities
   piled at the range's end, or its box matching beyond the range in the quarter-resolution
   probe; :mod:`stereotrack.perception.validity`) is refused, with its reason, into
   ``last_refused``: what the matcher reports for it is an alias, too far. A range wrong by a
   large factor also fails the detector's gates (the height and width of the triangulated
   points, a size-versus-range test); a jump no person makes is the tracker's gate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.perception.model import StereoErrorModel
from stereotrack.perception.params import PARAMS
from stereotrack.perception.people.detect import (
    Cloud,
    FloorPlane,
    GateParams,
    PeopleDetector,
    PeopleDetectorParams,
    PersonDetection,
    StereoGeometry,
    body_offset,
    cluster_stats,
    det_cut,
    quantiles,
    stats_width,
    walk_lean,
)
from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig, to_gray
from stereotrack.perception.stereo.refine import refine_disparity
from stereotrack.perception.validity import REASON_RANGE_END, RangeChecks

Scale = Literal[1, 2, 4]
"""A matching scale: the images are matched at 1/scale of their resolution."""


def _coarse_gates() -> GateParams:
    """The coarse pass keeps anything that could hold a person: lower, narrower, wider and
    deeper than one, and without the head and fill tests (a head is a few pixels at half
    resolution)."""
    return GateParams(
        min_points=120, min_height=0.9, max_height=2.6, min_upright=0.5, min_width=0.08,
        max_width=2.0, max_depth=2.0, max_head_ratio=100.0, min_fill=0.0, min_shape=0.0,
        min_compact=0.0, max_cut_top=2.6, max_bottom=2.6,
    )  # fmt: skip


@params_dataclass(frozen=True, config=PARAMS)
class CoarseParams:
    """The coarse pass (section ``[people.coarse]``): the full frame at low resolution, for
    recall (the fine pass decides). Its pixel tests are gentler than the fine pass's: at half
    resolution a person side-on at 6 m is four pixels wide, and the two-sided correlation
    and the rim erosion would leave nothing of them."""

    scale: Scale = Field(2, description="[-] matching scale of the full frame")
    gates: GateParams = Field(default_factory=_coarse_gates)
    min_zncc: StrictFloat = Field(
        -1.0, ge=-1, le=1, description="[-] the two-sided correlation test (−1: none)"
    )
    erode: StrictInt = Field(0, ge=0, description="[px] rim erosion, at the coarse scale")
    wall_margin: StrictFloat = Field(
        1.5, gt=0, description="[σ] the detector's wall_margin, for the coarse pass's noise"
    )


@params_dataclass(frozen=True, config=PARAMS)
class PeoplePipelineParams:
    """The people pipeline (section ``[stereo_people]``: perception = "stereo" with the tracker)."""

    # 96 px: a person is matched down to f·B/96 ≈ 0.36 m from the camera (64 px: 0.54 m)
    matcher: MatcherConfig = Field(
        default_factory=lambda: MatcherConfig(roi_margin=16, num_disparities=96)
    )
    detector: PeopleDetectorParams = Field(default_factory=PeopleDetectorParams)
    coarse: CoarseParams = Field(default_factory=CoarseParams)
    coarse_every: StrictInt = Field(
        1, ge=1, description="[frames] with predictions, the coarse pass runs every k-th frame"
    )
    roi_margin: StrictFloat = Field(
        0.3, ge=0, description="[m] the fine pass matches this much beside a candidate"
    )
    band_margin: StrictFloat = Field(
        3.0, ge=0, description="[px] the fine band reaches this far beyond a candidate's"
    )
    coarse_check: StrictFloat = Field(
        3.0, ge=0,
        description="[px] a fine disparity farther than this (plus coarse_check_share of it) "
        "from all but one of the full-range coarse ones around its pixel is a band alias and "
        "dropped (0: off; see coarse_check_valid, coarse_check_support)",
    )  # fmt: skip
    coarse_check_share: StrictFloat = Field(
        0.1, ge=0, description="[-] the part of the disparity added to coarse_check"
    )
    coarse_check_valid: StrictInt = Field(
        5, ge=1, le=9, description="[-] coarse neighbours (of 9) with a value for the check"
    )
    coarse_check_support: StrictInt = Field(
        2, ge=1, le=9, description="[-] agreeing coarse neighbours that keep a fine value"
    )
    match_disparity: StrictFloat = Field(
        16.0, gt=0, description="[px] fine scale: the coarsest keeping the disparity above this"
    )
    max_scale: Scale = Field(1, description="[-] the fine pass's coarsest matching scale")
    refine: StrictBool = Field(True, description="[-] refine the torso's disparity to sub-pixel")
    refine_window: StrictFloat = Field(
        1.0, ge=0, description="[px] refine a torso whose disparities span at most this"
    )
    refine_margin: StrictInt = Field(
        3, ge=0, description="[px] refine on torso pixels at least this far inside the body"
    )
    refine_max_pixels: StrictInt = Field(
        2000, ge=0, description="[-] refine on at most about this many pixels (0: all)"
    )
    min_torso_points: StrictInt = Field(
        30, ge=1, description="[-] fewest torso points for the torso's range (else all points)"
    )
    sigma_d: StrictFloat = Field(0.25, gt=0, description="[px] the error model's disparity noise")
    sigma_u: StrictFloat = Field(0.25, gt=0, description="[px] the error model's column noise")
    cut_sigma: StrictFloat = Field(
        0.25, ge=0,
        description="[m] added σ across the line of sight of a person cut by the image's side "
        "(half a body)",
    )  # fmt: skip
    offset_sigma: StrictFloat = Field(
        0.04, ge=0, description="[m] spread of the body offset, in the covariance along the ray"
    )
    predicted_height: StrictFloat = Field(
        2.2, gt=0, description="[m] a predicted person's box reaches this high"
    )
    predicted_radius: StrictFloat = Field(
        0.6, gt=0, description="[m] a predicted person's box reaches this far around the centre"
    )
    associate: StrictFloat = Field(
        0.6, gt=0, description="[m] a candidate this near a prediction is that person"
    )
    walking_speed: StrictFloat = Field(
        0.3, ge=0, description="[m/s] a predicted person this fast shows the view by walking"
    )
    dedupe: StrictFloat = Field(
        0.3, gt=0, description="[m] two fine detections this near are one person"
    )
    dedupe_overlap: StrictFloat = Field(
        0.3, gt=0, le=1,
        description="[-] two fine detections sharing this share of the smaller one's pixels "
        "are one person (each pixel sees one surface)",
    )  # fmt: skip
    validity: RangeChecks = Field(default_factory=RangeChecks)


@dataclass(frozen=True)
class PersonEstimate:
    """One person: the centre (x, y) [m] on the floor in the footprint frame (REP-103), the
    torso surface point it came from, the refined torso disparity [px], σ of range [m] and
    bearing [rad] from the error model, and the 2×2 covariance [m²] of (x, y) with the body
    offset's spread along the ray. ``detection`` holds the pixels (``mask``, ``torso``,
    ``upper``, ``lower``) for appearance."""

    detection: PersonDetection
    x: float
    y: float
    surface_x: float
    surface_y: float
    disparity: float
    refined: bool
    sigma_range: float
    sigma_bearing: float
    covariance: tuple[tuple[float, float], tuple[float, float]]
    n_torso: int

    @property
    def range(self) -> float:
        return math.hypot(self.x, self.y)

    @property
    def bearing(self) -> float:
        return math.atan2(self.y, self.x)

    @property
    def box(self) -> tuple[int, int, int, int]:
        return self.detection.box


@dataclass
class _Roi:
    """A fine-pass job: the full-resolution box, the disparity band [px] and the position of
    the person it was made for (the candidate's, or the prediction's)."""

    box: tuple[int, int, int, int]
    d_low: float
    d_high: float
    expect: tuple[float, float]


class PeoplePipeline:
    """A rectified stereo pair → every person in it (:class:`PersonEstimate`, nearest first).

    Args:
        K: 3×3 intrinsics of the rectified left camera [px]. baseline: B [m].
        T_robot_cam: 4×4 footprint-from-left-camera transform (z up from the floor).
        params: the parameters. doffs: cx_right − cx_left [px] (Z = f·B/(d + doffs)).
    """

    def __init__(
        self,
        K: np.ndarray,
        baseline: float,
        T_robot_cam: np.ndarray,
        params: PeoplePipelineParams | None = None,
        doffs: float = 0.0,
    ) -> None:
        self.params = p = params or PeoplePipelineParams()
        K, T = np.asarray(K, float), np.asarray(T_robot_cam, float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or not K[0, 0] > 0:
            raise ValueError(f"K: expected a finite 3×3 camera matrix with f > 0, got {K!r}")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_robot_cam: expected a finite 4×4 transform, got shape {T.shape}")
        if not (math.isfinite(baseline) and baseline > 0):
            raise ValueError(f"baseline: expected a positive length [m], got {baseline!r}")
        if not math.isfinite(doffs):
            raise ValueError(f"doffs: expected a finite offset [px], got {doffs!r}")
        self.geometry = StereoGeometry(K, float(baseline), T, float(doffs))
        self.error_model = StereoErrorModel(
            focal_px=self.geometry.f, baseline=self.geometry.baseline,
            sigma_d=p.sigma_d, sigma_u=p.sigma_u,
        )  # fmt: skip
        m = p.matcher
        self.matcher = DisparityMatcher(m)
        s = p.coarse.scale
        lo = math.floor(m.min_disparity / s)
        n = 16 * math.ceil((math.ceil(m.max_disparity / s) - lo) / 16)
        self.coarse_matcher = DisparityMatcher(
            dataclasses.replace(m, min_disparity=lo, num_disparities=n)
        )
        self.detector = PeopleDetector(p.detector)
        self.coarse_detector = PeopleDetector(
            dataclasses.replace(
                p.detector,
                min_zncc=p.coarse.min_zncc,
                erode=p.coarse.erode,
                wall_margin=p.coarse.wall_margin,
            )
        )
        self.floor: FloorPlane | None = None
        self.frame = 0
        self.last_coarse: list[PersonDetection] = []
        self.last_coarse_disparity: np.ndarray | None = None
        self.last_cloud: Cloud | None = None  # the coarse pass's points above the floor
        self.last_rois: list[tuple[int, int, int, int]] = []
        self.last_refused: list[tuple[PersonDetection, str]] = []  # and why (step 5)
        self.coarse_ran = False  # whether the last frame ran the coarse pass
        self._support: np.ndarray | None = None  # coarse_check's 3×3 neighbours

    # ------------------------------------------------------------------ public
    def process(
        self,
        left_rgb: np.ndarray,
        right_rgb: np.ndarray,
        predictions: list[tuple[float, ...]] | None = None,
    ) -> list[PersonEstimate]:
        """One rectified pair (H×W×3 uint8 RGB, or grey) → the people in it, nearest first.

        ``predictions``: footprint-frame (x, y) [m] where a tracker expects people, or
        (x, y, vx, vy) with their ground velocity [m/s] in the same axes; each is looked for
        even if the coarse pass misses it, with them the coarse pass runs only every
        ``coarse_every`` frames, and a velocity tells from which side a walking person is
        seen (:func:`.detect.body_offset`)."""
        p = self.params
        for pred in predictions or ():
            if len(pred) not in (2, 4) or not all(math.isfinite(float(c)) for c in pred):
                raise ValueError(
                    f"predictions: expected finite (x, y) or (x, y, vx, vy), got {pred!r}"
                )
        left, right = to_gray(left_rgb), to_gray(right_rgb)
        if left.shape != right.shape:
            raise ValueError(f"right_rgb: shape {right.shape} differs from left {left.shape}")
        shape = left.shape
        run_coarse = not predictions or self.frame % p.coarse_every == 0 or self.floor is None
        self.frame += 1
        self.coarse_ran = run_coarse
        rois: list[_Roi] = []
        self._support = None  # coarse_check's neighbours of this frame, made when needed
        if run_coarse:
            self.last_coarse = self._coarse(left, right)
            rois = [self._roi_of(det, shape) for det in self.last_coarse]
        for pred in predictions or ():
            if any(
                math.hypot(r.expect[0] - pred[0], r.expect[1] - pred[1]) <= p.associate
                for r in rois
            ):
                continue
            roi = self._roi_at(pred[:2], shape)
            if roi is not None:
                rois.append(roi)
        rois = _merge(rois)
        self.last_rois = [r.box for r in rois]
        found: list[PersonDetection] = []
        for roi in rois:
            found.extend(self._fine(left, right, roi, shape))
        found = self._dedupe(self._trusted(left, right, found))
        walking = [pr for pr in predictions or () if len(pr) == 4]
        estimates = [self._estimate(left, right, det, self._walking(det, walking)) for det in found]
        estimates.sort(key=lambda e: e.range)
        return estimates

    def estimate_mask(
        self,
        left_rgb: np.ndarray,
        right_rgb: np.ndarray,
        mask: np.ndarray,
        height: float | None = None,
    ) -> PersonEstimate | None:
        """The range and bearing of a person given their pixels (e.g. the simulator's
        ground-truth mask): the mask's box matched at full resolution over the full range,
        the torso band of ``height`` (None: the mask's own top above the floor), then as for
        a detection. None when the mask has too few matched pixels."""
        left, right = to_gray(left_rgb), to_gray(right_rgb)
        ys, xs = np.nonzero(mask)
        if xs.size == 0:
            return None
        box = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
        disp = self.matcher.compute(left, right, roi=box)
        ok = mask & np.isfinite(disp) & (disp > 0)
        rows, cols = np.nonzero(ok)
        if rows.size < self.params.min_torso_points:
            return None
        d = disp[rows, cols].astype(np.float64)
        xyz = self.geometry.points(cols.astype(float), rows.astype(float), d)
        floor = self.floor or FloorPlane()
        h = floor.height(xyz)
        cloud = Cloud(xyz[:, 0], xyz[:, 1], h, d, cols.astype(float), rows.astype(float),
                      rows, cols)  # fmt: skip
        dp = self.params.detector
        stats = cluster_stats(cloud, self.geometry.origin, dp, (0, 0, mask.shape[1] - 1,
                                                              mask.shape[0] - 1))  # fmt: skip
        top = height if height is not None else stats.top
        lo, hi = dp.torso
        torso = (h >= lo * top) & (h <= hi * top)
        det = PersonDetection(
            mask=ok, box=box, torso=ok, upper=ok, lower=ok, x=math.nan, y=math.nan,
            height=top, disparity=math.nan, sigma_xy=(math.nan, math.nan), stats=stats,
            points=cloud, torso_points=torso, scale=1,
        )  # fmt: skip
        return self._estimate(left, right, det)

    # ------------------------------------------------------------------ the passes
    def _coarse(self, left: np.ndarray, right: np.ndarray) -> list[PersonDetection]:
        s = self.params.coarse.scale
        ls, rs = _downscale(left, s), _downscale(right, s)
        disp = self.coarse_matcher.compute(ls, rs)
        self.last_coarse_disparity = disp
        det = self.coarse_detector
        cloud, self.floor = det.candidates(disp, ls, rs, self.geometry, scale=s)
        self.last_cloud = cloud
        return det.detect(cloud, self.geometry, left.shape, scale=s, gates=self.params.coarse.gates)

    def _roi_of(self, det: PersonDetection, shape: tuple[int, int]) -> _Roi:
        """The fine-pass job of a coarse candidate: the image of a box from the floor to
        ``predicted_height`` and ``roi_margin`` beside the candidate's columns (and at least
        half a person's largest width around its centre), at its range; its disparity range
        widened by ``band_margin``."""
        p, g = self.params, self.geometry
        st = det.stats
        rng = max(st.range, 0.3)
        margin_px = p.roi_margin * g.f / rng
        half_px = (0.5 * p.detector.gates.max_width + p.roi_margin) * g.f / rng
        x0, _, x1, _ = det.box
        cu = 0.5 * (x0 + x1)
        top, bottom = self._rows_at(det.x, det.y, st.range)
        box = (
            max(0, int(min(x0 - margin_px, cu - half_px))),
            max(0, int(top)),
            min(shape[1] - 1, math.ceil(max(x1 + margin_px, cu + half_px))),
            min(shape[0] - 1, math.ceil(bottom)),
        )
        return _Roi(box, st.d_low - p.band_margin, st.d_high + p.band_margin, (det.x, det.y))

    def _rows_at(self, x: float, y: float, rng: float) -> tuple[float, float]:
        """The image rows (top, bottom) of the floor and of ``predicted_height`` at footprint
        (x, y), a little nearer and farther (``predicted_radius``) so both are covered."""
        p, g = self.params, self.geometry
        o = g.origin
        dx, dy = x - o[0], y - o[1]
        norm = max(math.hypot(dx, dy), 1e-6)
        rows = []
        for k in (-1.0, 1.0):
            r = max(norm + k * p.predicted_radius, 0.3)
            px, py = o[0] + dx / norm * r, o[1] + dy / norm * r
            for z in (-0.05, p.predicted_height):
                cam = np.linalg.solve(g.T_robot_cam, np.array([px, py, z, 1.0]))[:3]
                if cam[2] > 0.05:
                    rows.append(g.K[1, 1] * cam[1] / cam[2] + g.K[1, 2])
        return (min(rows), max(rows)) if rows else (0.0, math.inf)

    def _roi_at(self, pred: tuple[float, float], shape: tuple[int, int]) -> _Roi | None:
        """The fine-pass job of a predicted position: the projection of a box
        ±``predicted_radius`` around it, from the floor to ``predicted_height``."""
        p, g = self.params, self.geometry
        r = p.predicted_radius
        corners = np.array(
            [[pred[0] + dx, pred[1] + dy, z] for dx in (-r, r) for dy in (-r, r)
             for z in (0.0, p.predicted_height)]
        )  # fmt: skip
        T_cam_robot = np.linalg.inv(g.T_robot_cam)
        cam = corners @ T_cam_robot[:3, :3].T + T_cam_robot[:3, 3]
        if np.any(cam[:, 2] <= 0.1):
            return None
        u = g.K[0, 0] * cam[:, 0] / cam[:, 2] + g.K[0, 2]
        v = g.K[1, 1] * cam[:, 1] / cam[:, 2] + g.K[1, 2]
        x0, x1 = max(0, int(u.min())), min(shape[1] - 1, math.ceil(u.max()))
        y0, y1 = max(0, int(v.min())), min(shape[0] - 1, math.ceil(v.max()))
        if x1 <= x0 or y1 <= y0:
            return None
        d = g.fb / cam[:, 2] - g.doffs
        return _Roi((x0, y0, x1, y1), float(d.min()) - p.band_margin,
                    float(d.max()) + p.band_margin, (float(pred[0]), float(pred[1])))  # fmt: skip

    def _fine(
        self, left: np.ndarray, right: np.ndarray, roi: _Roi, shape: tuple[int, int]
    ) -> list[PersonDetection]:
        """Match the job's box in its band and detect there: the people found."""
        p, m = self.params, self.params.matcher
        d_mid = 0.5 * (roi.d_low + roi.d_high)
        s = 1
        while 2 * s <= p.max_scale and d_mid / (2 * s) >= p.match_disparity:
            s *= 2
        lo = max(math.floor(roi.d_low / s), math.floor(m.min_disparity / s))
        hi = min(math.ceil(roi.d_high / s) + 1, math.ceil(m.max_disparity / s))
        if hi <= lo:
            return []
        n = 16 * math.ceil((hi - lo) / 16)
        h, w = shape
        x0, y0, x1, y1 = roi.box
        ls, rs = _downscale(left, s), _downscale(right, s)
        box_s = (x0 // s, y0 // s, min(x1 // s, w // s - 1), min(y1 // s, h // s - 1))
        disp = self.matcher.compute(ls, rs, roi=box_s, disparities=(lo, n))
        # a value at the band's ends may be a clamped cost minimum of something outside it
        with np.errstate(invalid="ignore"):
            if lo * s > m.min_disparity:
                disp[disp < lo + 1] = np.nan
            if lo + n < math.ceil(m.max_disparity / s):
                disp[disp > lo + n - 2] = np.nan
        if p.coarse_check > 0 and self.coarse_ran and self.last_coarse_disparity is not None:
            disp = self._coarse_consistent(disp, s, box_s)
        cloud, _ = self.detector.candidates(
            disp, ls, rs, self.geometry, scale=s, box=box_s, floor=self.floor
        )
        bx0, by0, bx1, by1 = box_s
        region = (bx0 * s, by0 * s, bx1 * s + s - 1, by1 * s + s - 1)
        return self.detector.detect(cloud, self.geometry, shape, scale=s, region=region)

    def _coarse_consistent(
        self, disp: np.ndarray, s: int, box: tuple[int, int, int, int]
    ) -> np.ndarray:
        """``disp`` (matched at scale ``s`` in a band, in ``box`` at that scale) without the
        values that the full-range coarse map refutes (see ``coarse_check``): of the 3×3
        coarse pixels around a value's pixel, at least ``coarse_check_valid`` have a value,
        and fewer than ``coarse_check_support`` of those lie within the tolerance of it. A band
        holds only some disparities: where the true one lies outside it, a repetitive texture
        (wood grain, brick, a bookshelf) or an untextured near body finds its best match at a
        wrong one inside, and those aliases group into a person-sized cloud at the person's
        range. The coarse pass searched every disparity, so where it measured the
        neighbourhood and nowhere agrees with the value, it knows better; where it has few
        values nothing is dropped, and one or two agreeing neighbours keep a silhouette,
        where the coarse map blurs near and far."""
        p, cs = self.params, self.params.coarse.scale
        if self._support is None:
            c = self.last_coarse_disparity * cs  # full-resolution pixels
            pad = np.pad(c, 1, constant_values=np.nan)
            h, w = c.shape
            self._support = np.stack(
                [pad[dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3)]
            )  # the 3×3 neighbours of each coarse pixel, (9, H, W)
        nb = self._support
        x0, y0, x1, y1 = box
        rows = np.minimum(np.arange(y0, y1 + 1) * s // cs, nb.shape[1] - 1)
        cols = np.minimum(np.arange(x0, x1 + 1) * s // cs, nb.shape[2] - 1)
        near = nb[:, rows[:, None], cols[None, :]]  # (9, h, w) of the box
        out = disp.copy()
        d = out[y0 : y1 + 1, x0 : x1 + 1] * s  # a copy
        tol = p.coarse_check + p.coarse_check_share * d
        with np.errstate(invalid="ignore"):
            valid = np.count_nonzero(np.isfinite(near), axis=0)
            agree = np.count_nonzero(np.abs(near - d) <= tol, axis=0)
        alias = np.isfinite(d) & (valid >= p.coarse_check_valid) & (agree < p.coarse_check_support)
        out[y0 : y1 + 1, x0 : x1 + 1][alias] = np.nan
        return out

    def _trusted(
        self, left: np.ndarray, right: np.ndarray, found: list[PersonDetection]
    ) -> list[PersonDetection]:
        """The detections whose range stereo can have measured (step 5 of the module doc);
        the others go to ``last_refused`` with the reason."""
        v, m = self.params.validity, self.params.matcher
        self.last_refused = []
        keep = []
        for det in found:
            torso = det.torso_points
            d = det.points.d[torso] if np.count_nonzero(torso) else det.points.d
            probe, n_target = self._probe(left, right, det)
            if v.nearer_than_range(d, probe, n_target, m.max_disparity):
                self.last_refused.append((det, REASON_RANGE_END))
            else:
                keep.append(det)
        return keep

    def _probe(
        self, left: np.ndarray, right: np.ndarray, det: PersonDetection
    ) -> tuple[np.ndarray | None, int]:
        """The probe (:meth:`RangeChecks.beyond`) over the detection's box: its finite
        disparities [px] at the detection's pixels (None: no probe), and how many pixels."""
        v, m = self.params.validity, self.params.matcher
        s = v.probe_scale
        if s == 0:
            return None, int(np.count_nonzero(det.mask))
        h, w = left.shape
        x0, y0, x1, y1 = det.box
        box_s = (x0 // s, y0 // s, min(x1 // s, w // s - 1), min(y1 // s, h // s - 1))
        disp = self.matcher.compute(
            _downscale(left, s), _downscale(right, s), roi=box_s,
            disparities=v.probe_disparities(m.max_disparity),
        )  # fmt: skip
        mask = det.mask[: h // s * s : s, : w // s * s : s]
        d = disp[mask] * s
        return d[np.isfinite(d)], int(np.count_nonzero(mask))

    def _dedupe(self, found: list[PersonDetection]) -> list[PersonDetection]:
        """One detection per person: of two within ``dedupe`` metres, or sharing at least
        ``dedupe_overlap`` of the smaller one's pixels, the one with more points. Overlapping
        jobs find the same person, and a job whose disparity band holds only part of a near
        person (a leg, matched in another band) finds that part as a person of its own, at
        another range; two people never share a pixel (each pixel sees one surface)."""
        keep: list[PersonDetection] = []
        p = self.params
        for det in sorted(found, key=lambda d: -d.n_points * d.scale**2):
            if all(
                math.hypot(det.x - k.x, det.y - k.y) > p.dedupe
                and _shared(det, k) < p.dedupe_overlap
                for k in keep
            ):
                keep.append(det)
        return keep

    # ------------------------------------------------------------------ range and bearing
    def _walking(
        self, det: PersonDetection, predictions: list[tuple[float, ...]]
    ) -> tuple[float, float] | None:
        """The ground velocity of the prediction nearest ``det`` within ``associate``, if it
        walks at least ``walking_speed`` (else None: the view is told by the width)."""
        best, velocity = self.params.associate, None
        for x, y, vx, vy in predictions:
            d = math.hypot(x - det.x, y - det.y)
            if d <= best:
                best = d
                velocity = (vx, vy) if math.hypot(vx, vy) >= self.params.walking_speed else None
        return velocity

    def _estimate(
        self,
        left: np.ndarray,
        right: np.ndarray,
        det: PersonDetection,
        velocity: tuple[float, float] | None = None,
    ) -> PersonEstimate:
        """Range from the torso's refined disparities, bearing from the torso's points, the
        centre pushed back along the ray (see the module doc); ``velocity`` the person's
        walking velocity, if known."""
        p, g = self.params, self.geometry
        pts = det.points
        torso = det.torso_points
        if np.count_nonzero(torso) < p.min_torso_points:
            torso = np.ones(len(pts), bool)
        t = pts.take(np.flatnonzero(torso))
        d = t.d
        refined = False
        if p.refine:
            d, refined = self._refine(left, right, t, det)
        xyz = g.points(t.u, t.v, d)
        o = g.origin
        dist = np.hypot(xyz[:, 0] - o[0], xyz[:, 1] - o[1])
        phi = np.arctan2(xyz[:, 1] - o[1], xyz[:, 0] - o[0])
        rng_s = quantiles(dist, (0.5,))[0]
        d_med = quantiles(d, (0.5,))[0]
        z = g.fb / (d_med + g.doffs)
        bearing = self._bearing(det, phi, z)
        c, s_ = math.cos(bearing), math.sin(bearing)  # the line of sight
        sx, sy = o[0] + rng_s * c, o[1] + rng_s * s_
        lean = 0.0
        if velocity is not None:  # the angle α between the walk and the line of sight
            speed = math.hypot(*velocity)
            walking_cos = (velocity[0] * c + velocity[1] * s_) / speed
            walking_sin = (velocity[1] * c - velocity[0] * s_) / speed
            off = body_offset(p.detector, math.nan, walking_cos)
            lean = walk_lean(p.detector, walking_cos, walking_sin)
        else:
            width = math.nan if det_cut(det.stats) else stats_width(pts, torso, o)
            off = body_offset(p.detector, width)
        ex, ey = sx + off * c + lean * s_, sy + off * s_ - lean * c
        sig_r = float(self.error_model.depth_sigma(rng_s))
        sig_b = p.sigma_u / g.f
        rng = math.hypot(ex - o[0], ey - o[1])
        var_along = sig_r**2 + p.offset_sigma**2
        var_across = (rng * sig_b) ** 2
        if det_cut(det.stats):  # what the border leaves pulls the centre into the image
            var_across += p.cut_sigma**2
        cov = (
            (c * c * var_along + s_ * s_ * var_across, c * s_ * (var_along - var_across)),
            (c * s_ * (var_along - var_across), s_ * s_ * var_along + c * c * var_across),
        )
        return PersonEstimate(det, ex, ey, sx, sy, d_med, refined, sig_r, sig_b, cov,
                              len(t))  # fmt: skip

    def _refine(
        self, left: np.ndarray, right: np.ndarray, t, det: PersonDetection
    ) -> tuple[np.ndarray, bool]:
        """The torso points ``t``' disparities [px], corrected to sub-pixel, and whether they
        were.

        The matcher's disparities are pixel-locked (biased towards whole pixels by up to
        ~0.15 px), which is a large part of the range error far away and a negligible one
        near by. :func:`refine_disparity` fits one shift to the torso's pixels at least
        ``refine_margin`` pixels inside the body's silhouette (nearer, the smoothed window
        sees the background, which pulls the shift toward the background's), and the points
        move by its difference to their median — when the torso is nearly one disparity (its
        10th–90th percentile within ``refine_window``). A near torso spans pixels of
        disparity (slanted to the pitched camera, arms nearer or farther than the chest); one
        shift over it is a gradient-weighted mean that is not the median, and its matched
        values are kept."""
        p = self.params
        d = t.d.astype(np.float64).copy()
        lo, hi = quantiles(d, (0.1, 0.9))
        if hi - lo > p.refine_window:
            return d, False
        h, w = left.shape
        scale = det.scale
        mask = np.zeros((h, w), bool)
        rows = (t.v - 0.5 * (scale - 1)).astype(np.intp)
        cols = (t.u - 0.5 * (scale - 1)).astype(np.intp)
        for dr in range(scale):
            for dc in range(scale):
                mask[np.minimum(rows + dr, h - 1), np.minimum(cols + dc, w - 1)] = True
        if p.refine_margin > 0:
            x0, y0, x1, y1 = det.box
            m = p.refine_margin
            sub = (slice(max(y0 - m, 0), y1 + m + 1), slice(max(x0 - m, 0), x1 + m + 1))
            body = det.mask[sub].astype(np.uint8)
            body = cv2.morphologyEx(body, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
            inner = cv2.erode(body, np.ones((2 * m + 1, 2 * m + 1), np.uint8)).astype(bool)
            keep = np.zeros((h, w), bool)
            keep[sub] = inner
            mask &= keep
        ys, xs = np.nonzero(mask)
        if xs.size < p.min_torso_points:
            return d, False
        d0 = quantiles(d, (0.5,))[0]
        box = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
        d_ref, sigma = refine_disparity(
            left, right, mask, d0, max_pixels=p.refine_max_pixels or None, tolerance=1e-3,
            bounds=box, standard_error=False,
        )  # fmt: skip
        if not math.isnan(sigma):  # a failure returns d0 and a sigma of 1 px
            return d, False
        return d + (d_ref - d0), True

    def _bearing(self, det: PersonDetection, phi: np.ndarray, z: float) -> float:
        """The torso's bearing [rad]: the middle of its points' extent in bearing (2nd to 98th
        percentile; not their median, which leans toward whatever is nearer — an arm swung
        forward covers more pixels than the one swung back). When the person is cut by the
        left or right image border: from the uncut edge, half the visible width in plus half
        what may be hidden (up to ``width_front``), so the error is at most a quarter of what
        is hidden."""
        st = det.stats
        lo, hi = quantiles(phi, (0.02, 0.98))
        if st.cut_left == st.cut_right:
            return 0.5 * (lo + hi)
        visible = z * (hi - lo)
        hidden = max(0.0, self.params.detector.width_front - visible)
        half = math.atan((0.5 * visible + 0.25 * hidden) / z)
        # image left is bearing positive (REP-103: y to the left)
        return hi - half if st.cut_right else lo + half


def _downscale(img: np.ndarray, s: int) -> np.ndarray:
    """``img`` at 1/s resolution (area averaging; the last ``H mod s`` rows and ``W mod s``
    columns dropped), or itself for s = 1."""
    if s == 1:
        return img
    h, w = img.shape[:2]
    return cv2.resize(img[: h // s * s, : w // s * s], (w // s, h // s),
                      interpolation=cv2.INTER_AREA)  # fmt: skip


def _shared(a: PersonDetection, b: PersonDetection) -> float:
    """The share of the smaller detection's pixels that the other one claims too."""
    ax0, ay0, ax1, ay1 = a.box
    bx0, by0, bx1, by1 = b.box
    x0, y0, x1, y1 = max(ax0, bx0), max(ay0, by0), min(ax1, bx1), min(ay1, by1)
    if x0 > x1 or y0 > y1:
        return 0.0
    both = np.count_nonzero(a.mask[y0 : y1 + 1, x0 : x1 + 1] & b.mask[y0 : y1 + 1, x0 : x1 + 1])
    smaller = min(np.count_nonzero(a.mask), np.count_nonzero(b.mask))
    return both / smaller if smaller else 0.0


def _area(box: tuple[int, int, int, int]) -> int:
    return max(0, box[2] - box[0] + 1) * max(0, box[3] - box[1] + 1)


def _merge(rois: list[_Roi], min_overlap: float = 0.5) -> list[_Roi]:
    """Jobs whose bands overlap and whose boxes overlap by at least ``min_overlap`` of the
    smaller box, merged into one (the union of both): the same person found twice by the
    coarse pass, or found and predicted, is matched once (and distant jobs are not merged into
    one large box, which costs more than both)."""
    out: list[_Roi] = []
    for roi in sorted(rois, key=lambda r: r.box[0]):
        for k, other in enumerate(out):
            a, b = roi.box, other.box
            inter = _area((max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])))
            if (
                inter >= min_overlap * min(_area(a), _area(b))
                and roi.d_low <= other.d_high and other.d_low <= roi.d_high
            ):  # fmt: skip
                out[k] = _Roi(
                    (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])),
                    min(roi.d_low, other.d_low),
                    max(roi.d_high, other.d_high),
                    other.expect,
                )
                break
        else:
            out.append(roi)
    return out
