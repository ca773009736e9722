"""People from stereo geometry alone: no colour, no appearance, no learned weights.

disparity → a point cloud in the robot's footprint frame → the floor plane, estimated from the
cloud (:func:`estimate_floor`; the nominal plane z = 0 when it cannot be) → the points standing
on it → clusters on a plan-view grid, split where people merge with each other or with what
stands behind them (:func:`cluster_plan`) → gates that keep upright, person-sized clusters
(:func:`gate_cluster`) → one :class:`PersonDetection` each.

Which pixels take part (:meth:`PeopleDetector.usable`, :func:`two_sided_zncc`): a valid
disparity; horizontal texture in the pixel's own row (semi-global matching fills a textureless
region — a plain wall, the sky — from its borders, with the disparity of whatever borders it);
not on the near side of a disparity jump within the matcher's window, and correlating between
the images on *both* sides of the pixel at its disparity (where the window straddled a
silhouette, the foreground's disparity spills over the background: "fattening"; the same test
drops the wrong matches of a pixel whose disparity lies outside a searched band). Clusters then
pass a depth-consistency test (no deeper than a person plus the matcher's noise), and a wall
a person stands before is taken off as a plane.

Frames: the footprint frame is REP-103 (x forward, y left) at the axle midpoint, z up from the
floor; ``T_robot_cam`` maps the left camera's optical frame (X right, Y down, Z forward) to it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt, model_validator
from pydantic.dataclasses import dataclass as params_dataclass

from stereotrack.perception.params import PARAMS

FloorSource = Literal["fitted", "offset", "nominal"]
"""How the floor plane was found: a full plane fit (height offset and tilt), the height offset
alone (the floor points too few or too close together to fix the tilt), or the nominal plane."""

RejectReason = Literal[
    "too few points", "too low", "too tall", "not upright", "too narrow", "too wide",
    "too deep", "no head", "too far", "scattered", "uniform", "wall", "beyond the region",
]  # fmt: skip
"""Why a cluster is not a person (:func:`gate_cluster`; ``wall``: the wide plane something
stood in front of, see :func:`split_cluster`)."""


# ---------------------------------------------------------------------------- parameters
@params_dataclass(frozen=True, config=PARAMS)
class FloorParams:
    """Estimating the floor plane from the point cloud (section ``[people.floor]``).

    The candidates are points within ``band`` of the nominal floor; a robust plane fit
    (Tukey-weighted least squares from the nominal plane, deterministic) absorbs a camera
    pitch, roll or height error of a few degrees / centimetres. Too few inliers, inliers on
    fewer than ``min_cells`` plan-view cells (the legs of someone standing where the floor is
    not seen) or with a median residual above ``scale`` (the bottom of a wall), or a result
    beyond ``max_tilt`` / ``max_offset``, fall back to the nominal plane; inliers spread too
    little along x or y to fix the tilt about that axis leave that tilt at zero."""

    fit: StrictBool = Field(True, description="[-] estimate the plane (False: nominal z = 0)")
    band: StrictFloat = Field(0.3, gt=0, description="[m] candidates lie this near z = 0")
    max_range: StrictFloat = Field(8.0, gt=0, description="[m] farthest floor candidate")
    min_points: StrictInt = Field(150, ge=3, description="[-] fewest inliers for a fit")
    scale: StrictFloat = Field(0.04, gt=0, description="[m] residual scale of the Tukey fit")
    min_spread: StrictFloat = Field(
        0.4, gt=0, description="[m] inliers' standard deviation along x (y) to fit the tilt"
    )
    max_tilt: StrictFloat = Field(0.1, gt=0, description="[rad] largest accepted floor tilt")
    max_offset: StrictFloat = Field(0.2, gt=0, description="[m] largest accepted height shift")
    max_points: StrictInt = Field(2000, ge=3, description="[-] candidates used (regular subsample)")
    min_cells: StrictInt = Field(
        40, ge=1, description="[-] distinct 0.1 m floor cells the inliers must cover"
    )


@params_dataclass(frozen=True, config=PARAMS)
class GateParams:
    """What counts as a person (section ``[people.gates]``). Sizes are of the *visible*
    points; a cluster cut by the image border is only held to the bounds it can be measured
    against (a cut top has no height, a cut side no minimum width). The defaults take an
    adult or a teenager standing or walking, arms down or swinging, and refuse a table
    (too low), a chair (too low), a wall (too wide), a doorpost (too narrow) and a cabinet
    (no head: as wide at the top as in the middle)."""

    min_points: StrictInt = Field(
        200, ge=1, description="[-] fewest points, counted at full resolution"
    )
    min_height: StrictFloat = Field(1.2, gt=0, description="[m] shortest person (top visible)")
    max_height: StrictFloat = Field(2.2, gt=0, description="[m] tallest person")
    min_upright: StrictFloat = Field(
        0.7, gt=0, description="[m] least vertical extent of the visible points"
    )
    min_width: StrictFloat = Field(
        0.12, gt=0, description="[m] narrowest person (side on), plus min_width_px pixels"
    )
    min_width_px: StrictFloat = Field(
        4.0, ge=0, description="[px] added to min_width at the range: the matcher's spill"
    )
    max_width: StrictFloat = Field(1.0, gt=0, description="[m] widest person (arms out)")
    max_bottom: StrictFloat = Field(
        0.4, gt=0,
        description="[m] a person the image's top cuts stands on the floor: their lowest "
        "visible points lie this low at most, unless the image's bottom cuts them or something "
        "nearer hides them",
    )  # fmt: skip
    max_cut_top: StrictFloat = Field(
        1.95, gt=0,
        description="[m] cut off by the image top above this height, a person's head would show",
    )  # fmt: skip
    max_depth: StrictFloat = Field(
        0.6, gt=0, description="[m] deepest person along the line of sight (a stride), before noise"
    )
    max_head_ratio: StrictFloat = Field(
        0.85, gt=0, description="[-] narrowest slice near the top over the body's width"
    )
    max_head_ratio_cut: StrictFloat = Field(
        0.75, gt=0, description="[-] max_head_ratio for a cluster cut by the left or right border"
    )
    head_band: StrictFloat = Field(
        0.3, gt=0, lt=0.5, description="[-] top fraction of the height searched for head or neck"
    )
    max_range: StrictFloat = Field(10.0, gt=0, description="[m] farthest detection")
    min_shape: StrictFloat = Field(
        0.0, ge=0, description="[-] least change of width with height (ClusterStats.shape; 0: off)"
    )
    min_compact: StrictFloat = Field(
        0.5, ge=0, le=1, description="[-] least share of the points in one connected piece"
    )
    min_fill: StrictFloat = Field(
        0.3, ge=0, le=1, description="[-] least mean share of a 7×7 window around a point held"
    )

    @model_validator(mode="after")
    def _order(self) -> GateParams:
        if self.max_height <= self.min_height:
            raise ValueError("max_height: must exceed min_height")
        if self.max_width <= self.min_width:
            raise ValueError("max_width: must exceed min_width")
        return self


@params_dataclass(frozen=True, config=PARAMS)
class PeopleDetectorParams:
    """The stereo-geometry person detector (section ``[stereo_people.detector]``).

    The body-offset model (``offset_*``, ``width_*``, see :func:`body_offset`) defaults to the
    simulated walking humanoid's (PyBullet's ``humanoid.urdf`` in clothes), measured with this
    pipeline against its true centre at 1–5 m walking away from, towards and across the view:
    the torso band's median surface lies about 5 cm before the body's axis seen from behind,
    7.5 cm from the front (the chest is deeper than the back) and 14 cm side-on (the near arm
    stands out), and the band is about 0.50 m wide with the arms seen from front or back,
    0.35 m side-on. A real adult is deeper in the chest (about 0.25 m, so ~8–10 cm front and
    back): set these for the people a real camera sees. The tests also measure the raw
    DeepMimic humanoid's from the renderer's depth buffer."""

    floor: FloorParams = Field(default_factory=FloorParams)
    gates: GateParams = Field(default_factory=GateParams)
    cell: StrictFloat = Field(0.1, gt=0, description="[m] plan-view grid cell")
    min_point_height: StrictFloat = Field(
        0.2, ge=0, description="[m] points lower than this above the floor are floor or feet"
    )
    max_point_height: StrictFloat = Field(2.5, gt=0, description="[m] points above are ceiling")
    min_range: StrictFloat = Field(0.3, gt=0, description="[m] nearest point considered")
    min_texture: StrictFloat = Field(
        2.0,
        ge=0,
        description="[grey levels/px] RMS horizontal gradient over the pixel's row (5 px)",
    )
    edge_radius: StrictInt = Field(
        3, ge=0, description="[px] fattening guard: reach of the matcher's window (0: off)"
    )
    edge_jump: StrictFloat = Field(
        1.0, gt=0, description="[px] a disparity jump this large marks a silhouette"
    )
    erode: StrictInt = Field(
        1, ge=0, description="[px] the usable pixels lose this rim (at the matching scale)"
    )
    min_zncc: StrictFloat = Field(
        0.5,
        ge=-1,
        le=1,
        description="[-] least left–right correlation on both sides of a pixel (−1: no test)",
    )
    pixel_sigma_d: StrictFloat = Field(
        0.3, gt=0, description="[px] per-pixel disparity noise, for the noise allowances"
    )
    wall_margin: StrictFloat = Field(
        2.5, gt=0, description="[σ] how far before a wall a group must stand to be looked at"
    )
    split_prominence: StrictFloat = Field(
        0.12, gt=0, description="[m] height dip between two heads that splits a cluster"
    )
    split_bulge: StrictFloat = Field(
        0.05, gt=0, description="[m] depth ridge between two bodies that splits a cluster"
    )
    split_separation: StrictFloat = Field(
        0.3, gt=0, description="[m] closest two people's centres stand"
    )
    claim_fraction: StrictFloat = Field(
        0.55, gt=0, lt=1, description="[-] a head claims the columns at least this fraction as high"
    )
    nominal_height: StrictFloat = Field(
        1.7, gt=0, description="[m] a person's height when the top is cut off by the image"
    )
    torso: tuple[StrictFloat, StrictFloat] = Field(
        (0.45, 0.75), description="[-] torso rows: this band of the height above the floor"
    )
    upper_body: tuple[StrictFloat, StrictFloat] = Field(
        (0.52, 0.82), description="[-] upper-body (shirt) band of the height"
    )
    lower_body: tuple[StrictFloat, StrictFloat] = Field(
        (0.15, 0.48), description="[-] lower-body (trousers) band of the height"
    )
    offset_front: StrictFloat = Field(
        0.075, ge=0, description="[m] torso surface to the body's centre, seen from the front"
    )
    offset_back: StrictFloat = Field(
        0.05, ge=0, description="[m] torso surface to the body's centre, seen from behind"
    )
    offset_side: StrictFloat = Field(
        0.14, ge=0, description="[m] torso surface to the body's centre, seen from the side"
    )
    offset_lean: StrictFloat = Field(
        0.07, ge=0,
        description="[m] a walker's torso band leads their centre on the floor by this much "
        "across the line of sight, times sin α, seen from behind or the side (see walk_lean)",
    )  # fmt: skip
    width_front: StrictFloat = Field(
        0.50, gt=0, description="[m] the torso band's visible width seen from front or back"
    )
    width_side: StrictFloat = Field(
        0.35, gt=0, description="[m] the torso band's visible width seen from the side"
    )

    @model_validator(mode="after")
    def _bands(self) -> PeopleDetectorParams:
        for name in ("torso", "upper_body", "lower_body"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo < hi <= 1.0:
                raise ValueError(f"{name}: expected 0 <= low < high <= 1, got ({lo}, {hi})")
        if self.max_point_height <= self.min_point_height:
            raise ValueError("max_point_height: must exceed min_point_height")
        if self.width_front <= self.width_side:
            raise ValueError("width_front: must exceed width_side")
        return self


# ---------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class StereoGeometry:
    """A rectified pair's geometry: intrinsics ``K`` of the left camera [px], ``baseline``
    [m], ``doffs`` = cx_right − cx_left [px] (Z = f·B/(d + doffs)) and ``T_robot_cam`` (4×4,
    footprint from left optical frame)."""

    K: np.ndarray
    baseline: float
    T_robot_cam: np.ndarray
    doffs: float = 0.0

    @property
    def f(self) -> float:
        return float(self.K[0, 0])

    @property
    def fb(self) -> float:
        """f·B [px·m]: depth Z = fb / (d + doffs)."""
        return self.f * self.baseline

    @property
    def origin(self) -> np.ndarray:
        """The left camera's centre in the footprint frame [m]."""
        return np.asarray(self.T_robot_cam[:3, 3], dtype=float)

    def points(self, u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(N, 3) footprint-frame points [m] of full-resolution pixel coordinates ``u``, ``v``
        (pixel-index convention) with disparities ``d`` [px, > −doffs]."""
        K = self.K
        z = self.fb / (np.asarray(d, np.float64) + self.doffs)
        X = (np.asarray(u, np.float64) - K[0, 2]) / K[0, 0] * z
        Y = (np.asarray(v, np.float64) - K[1, 2]) / K[1, 1] * z
        R, t = self.T_robot_cam[:3, :3], self.T_robot_cam[:3, 3]
        return np.stack([X, Y, z], axis=1) @ R.T + t


# ---------------------------------------------------------------------------- the floor
@dataclass(frozen=True)
class FloorPlane:
    """The floor as z = a·x + b·y + c in the footprint frame; ``source`` says how it was
    found and ``n_inliers`` from how many points (0 for the nominal plane)."""

    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    source: FloorSource = "nominal"
    n_inliers: int = 0

    def height(self, xyz: np.ndarray) -> np.ndarray:
        """Heights [m] of (N, 3) points above the plane (perpendicular distance, signed)."""
        x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        return (z - (self.a * x + self.b * y + self.c)) / math.sqrt(1.0 + self.a**2 + self.b**2)

    @property
    def tilt(self) -> float:
        """The plane's angle to the nominal floor [rad]."""
        return math.atan(math.hypot(self.a, self.b))


NOMINAL_FLOOR = FloorPlane()


def quantiles(a: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """Quantiles ``qs`` (0–1) of a 1-D array, each the order statistic at ⌊q·(n − 1)⌋ (one
    partial sort for all of them; ``np.percentile`` costs ~0.3 ms a call, which the
    per-cluster statistics would pay dozens of times a frame)."""
    n = a.size
    k = [min(n - 1, max(0, int(q * (n - 1)))) for q in qs]
    part = np.partition(a, sorted(set(k)))
    return [float(part[i]) for i in k]


def _tukey_weights(r: np.ndarray, scale: float) -> np.ndarray:
    u = r / (4.685 * scale)
    w = (1.0 - u * u) ** 2
    w[np.abs(u) >= 1.0] = 0.0
    return w


def estimate_floor(xyz: np.ndarray, params: FloorParams) -> FloorPlane:
    """The floor plane from (N, 3) footprint-frame points (any points: candidates are picked
    here). Deterministic: the same points give the same plane."""
    if not params.fit:
        return NOMINAL_FLOOR
    xyz = np.asarray(xyz, np.float64)
    rho = np.hypot(xyz[:, 0], xyz[:, 1])
    cand = xyz[(np.abs(xyz[:, 2]) < params.band) & (rho < params.max_range) & (xyz[:, 0] > 0)]
    if cand.shape[0] < params.min_points:
        return NOMINAL_FLOOR
    if cand.shape[0] > params.max_points:
        cand = cand[:: math.ceil(cand.shape[0] / params.max_points)]
    x, y, z = cand[:, 0], cand[:, 1], cand[:, 2]
    coef = np.array([0.0, 0.0, quantiles(z, (0.5,))[0]])
    use = [False, False, True]
    w = np.ones_like(z)
    for _ in range(2):  # which tilts the inliers can fix (after a first, offset-only pass)
        for _ in range(8):
            w = _tukey_weights(z - (coef[0] * x + coef[1] * y + coef[2]), params.scale)
            if np.count_nonzero(w) < params.min_points:
                return NOMINAL_FLOOR
            cols = [col for col, on in zip((x, y, np.ones_like(x)), use, strict=True) if on]
            A = np.stack(cols, axis=1)
            Aw = A * w[:, None]
            try:
                sol = np.linalg.solve(A.T @ Aw, Aw.T @ z)
            except np.linalg.LinAlgError:
                return NOMINAL_FLOOR
            new = np.zeros(3)
            new[np.flatnonzero(use)] = sol
            done = np.max(np.abs(new - coef)) < 1e-5
            coef = new
            if done:
                break
        inl = w > 0
        use = [
            float(np.std(x[inl])) >= params.min_spread,
            float(np.std(y[inl])) >= params.min_spread,
            True,
        ]
        if not (use[0] or use[1]):
            break
    n_in = int(np.count_nonzero(w > 0))
    inl = w > 0
    res = np.abs(z - (coef[0] * x + coef[1] * y + coef[2]))[inl]
    cells = np.unique(np.floor(x[inl] / 0.1) * 100003 + np.floor(y[inl] / 0.1)).size
    if cells < params.min_cells or float(np.median(res)) > params.scale:
        # not a floor: a few cells (the feet and legs of whoever stands there), or a height
        # spread no plane has (the bottom of a wall)
        return NOMINAL_FLOOR
    plane = FloorPlane(
        float(coef[0]), float(coef[1]), float(coef[2]),
        "fitted" if (coef[0] or coef[1]) else "offset", n_in,
    )  # fmt: skip
    if n_in < params.min_points or plane.tilt > params.max_tilt or abs(plane.c) > params.max_offset:
        return NOMINAL_FLOOR
    return plane


# ---------------------------------------------------------------------------- clustering
@dataclass(frozen=True)
class Cloud:
    """The candidate points of one frame, flat arrays of equal length: footprint-frame
    ``x``, ``y`` [m], ``h`` height above the floor [m], ``d`` disparity [full-resolution px],
    ``u``, ``v`` full-resolution pixel coordinates, ``row``, ``col`` indices into the matched
    (possibly down-scaled) region's disparity map."""

    x: np.ndarray
    y: np.ndarray
    h: np.ndarray
    d: np.ndarray
    u: np.ndarray
    v: np.ndarray
    row: np.ndarray
    col: np.ndarray

    def __len__(self) -> int:
        return int(self.x.size)

    def take(self, idx: np.ndarray) -> Cloud:
        return Cloud(*(a[idx] for a in (self.x, self.y, self.h, self.d, self.u, self.v,
                                        self.row, self.col)))  # fmt: skip


def polar(cloud: Cloud, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(horizontal range [m], bearing [rad]) of each point from ``origin`` (x, y)."""
    dx, dy = cloud.x - origin[0], cloud.y - origin[1]
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def _local_frame(rho: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Lateral coordinates [m] (positive to the left) about the points' median bearing, and
    that bearing and median range."""
    phi0 = quantiles(phi, (0.5,))[0]
    rho0 = quantiles(rho, (0.5,))[0]
    return rho0 * np.sin(phi - phi0), phi0, rho0


def _profile(
    bins: np.ndarray, values: np.ndarray, n_bins: int, q: float, min_count: int = 1
) -> np.ndarray:
    """Per-bin ``q``-quantile of ``values`` (NaN for a bin with fewer than ``min_count``)."""
    order = np.lexsort((values, bins))
    b, v = bins[order], values[order]
    out = np.full(n_bins, np.nan)
    starts = np.searchsorted(b, np.arange(n_bins), "left")
    stops = np.searchsorted(b, np.arange(n_bins), "right")
    for k in np.flatnonzero(stops - starts >= min_count):
        n = stops[k] - starts[k]
        out[k] = v[starts[k] + min(n - 1, int(q * n))]
    return out


def _split_depth(d: np.ndarray, min_points: int, sigma_d: float) -> float | None:
    """A disparity [px] at which the points split into two depth layers (a person and the
    wall or furniture behind), or None: the deepest valley of the smoothed disparity
    histogram (bins of half the per-pixel noise), when each side holds ``min_points`` and the
    valley is below 0.6 of the smaller of the two modes' peaks."""
    lo, hi = float(np.min(d)), float(np.max(d))
    width = max(0.5 * sigma_d, 1e-3)
    n_bins = math.ceil((hi - lo) / width) + 1
    if n_bins < 5:
        return None
    counts = np.bincount(((d - lo) / width).astype(np.int64), minlength=n_bins)
    hist = np.convolve(counts.astype(float), np.array([1.0, 2.0, 1.0]) / 4.0, mode="same")
    best, best_score = None, 0.0
    cum = np.cumsum(counts)
    for k in range(1, n_bins - 1):
        left_n, right_n = cum[k], cum[-1] - cum[k]
        if left_n < min_points or right_n < min_points:
            continue
        peak = min(hist[:k].max(), hist[k + 1 :].max())
        if hist[k] < 0.6 * peak and peak - hist[k] > best_score:
            best, best_score = lo + (k + 0.5) * width, peak - hist[k]
    return best


def _off_a_plane(
    cloud: Cloud, lat: np.ndarray, sigma_d: float, min_points: int, min_extent: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """(indices of the points off the cluster's dominant plane, every point's disparity
    residual to the plane [px]), when it has one wider than
    ``min_extent`` metres across the line of sight (a wall, a cupboard front: wider than
    anyone, for a person seen side on is nearly a plane too) and at least ``min_points``
    points are off it: their indices, or None.

    A plane's disparity is affine in the pixel coordinates, d = a·u + b·v + c, so the plane is
    fitted there (Tukey-weighted least squares with a scale of 2·``sigma_d``, started from the
    far half of the points, which a wall behind someone dominates). Its inliers are the points
    within a scale (two standard deviations) of it; what stands before it, even a few
    tenths of a metre before it, is off it."""
    n = len(cloud)
    A = np.stack([cloud.u, cloud.v, np.ones(n)], axis=1)
    d = cloud.d
    scale = 2.0 * sigma_d
    w = (d <= quantiles(d, (0.5,))[0]).astype(np.float64)
    coef = np.zeros(3)
    for _ in range(12):
        Aw = A * w[:, None]
        try:
            coef = np.linalg.solve(A.T @ Aw + 1e-9 * np.eye(3), Aw.T @ d)
        except np.linalg.LinAlgError:
            return None
        w = _tukey_weights(d - A @ coef, scale)
    res = d - A @ coef
    inliers = np.abs(res) <= scale
    if np.count_nonzero(inliers) < 0.4 * n:
        return None
    lo, hi = quantiles(lat[inliers], (0.02, 0.98))
    if hi - lo < min_extent:
        return None
    off = np.flatnonzero(~inliers)
    return (off, res) if off.size >= min_points else None


def _heads(
    top: np.ndarray, params: PeopleDetectorParams, bin_w: float
) -> tuple[list[int], list[tuple[int, int]]]:
    """The heads of a top-height profile across the line of sight (NaN: too few points in the
    bin) — their bins — and the bin ranges (first, last, inclusive) they claim.

    A head is a bump: a local maximum between ``gates.min_height`` and ``gates.max_height``
    that the profile falls ``split_prominence`` below within half a person's largest width on
    either side (to the shoulders, or to nothing beyond the cluster's end). A wall's or a
    cabinet's top is flat and has none. Two heads closer than ``split_separation``, or with a
    dip between them shallower than ``split_prominence``, are one. Each claims the bins around
    it at least ``claim_fraction`` as high."""
    g = params.gates
    n = top.size
    ok = np.isfinite(top)
    if not ok.any():
        return [], []
    idx = np.arange(n)
    filled = np.interp(idx, idx[ok], top[ok])
    reach = max(1, round(0.5 * params.split_separation / bin_w))
    side = max(1, round(0.5 * g.max_width / bin_w))
    padded = np.pad(filled, max(reach, side), constant_values=0.0)
    off = max(reach, side)
    peaks: list[int] = []
    for k in range(n):
        v = filled[k]
        if not (g.min_height <= v <= g.max_height):
            continue
        if v < padded[off + k - reach : off + k + reach + 1].max():
            continue
        left = padded[off + k - side : off + k].min()
        right = padded[off + k + 1 : off + k + side + 1].min()
        if v - left < params.split_prominence or v - right < params.split_prominence:
            continue
        if peaks and (k - peaks[-1]) * bin_w < params.split_separation:
            if v > filled[peaks[-1]]:
                peaks[-1] = k
            continue
        peaks.append(k)
    # merge neighbours without a deep enough dip between them
    merged: list[int] = []
    for k in peaks:
        if merged:
            j = merged[-1]
            dip = float(filled[j : k + 1].min())
            if min(filled[j], filled[k]) - dip < params.split_prominence:
                if filled[k] > filled[j]:
                    merged[-1] = k
                continue
        merged.append(k)
    ranges = []
    for i, k in enumerate(merged):
        level = params.claim_fraction * filled[k]
        lo = k
        stop_lo = merged[i - 1] if i else -1
        while lo - 1 > stop_lo and filled[lo - 1] >= level:
            lo -= 1
        hi = k
        stop_hi = merged[i + 1] if i + 1 < len(merged) else n
        while hi + 1 < stop_hi and filled[hi + 1] >= level:
            hi += 1
        ranges.append((lo, hi))
    # neighbours' claims meet at the lowest bin between their heads
    for i in range(len(ranges) - 1):
        (a0, a1), (b0, b1) = ranges[i], ranges[i + 1]
        if a1 >= b0 - 1:
            j, k = merged[i], merged[i + 1]
            cut = j + int(np.argmin(filled[j : k + 1]))
            ranges[i] = (a0, max(a0, cut - 1) if cut > j else j)
            ranges[i + 1] = (max(cut, ranges[i][1] + 1), b1)
    return merged, ranges


def _bulges(near: np.ndarray, bulge: float, sep_bins: int) -> list[int]:
    """Bins where a nearest-range profile splits between two bodies: ridges (local maxima:
    farther) at least ``bulge`` behind the nearest point on either side, each side at least
    half ``sep_bins`` wide."""
    ok = np.isfinite(near)
    if ok.sum() < 3:
        return []
    idx = np.arange(near.size)
    filled = np.interp(idx, idx[ok], near[ok])
    cuts: list[int] = []
    start, half = 0, max(1, sep_bins // 2)
    for k in range(1, filled.size - 1):
        if filled[k] < filled[k - 1] or filled[k] < filled[k + 1]:
            continue
        left, right = filled[start:k], filled[k + 1 :]
        if left.size < half or right.size < half:
            continue
        if filled[k] - left.min() >= bulge and filled[k] - right.min() >= bulge:
            cuts.append(k)
            start = k + 1
    return cuts


@dataclass(frozen=True)
class ClusterStats:
    """What the gates look at, of one cluster's visible points (metres, radians)."""

    n_points: int
    range: float  # median horizontal range from the camera
    bearing: float  # median bearing from the camera, positive to the left
    width: float  # across the line of sight (2nd–98th percentile, plus a pixel)
    depth: float  # along it (5th–95th percentile)
    top: float  # 99.5th percentile of the height above the floor
    bottom: float  # 2nd percentile
    head_ratio: float  # narrowest slice near the top over the body's width (NaN: unknown)
    fill: float  # the mean share of a 7×7 window around each point that holds points
    compact: float  # the share of the points in the largest connected piece of the pixels
    shape: float  # how much the width changes with height (see _width_spread; NaN: unknown)
    d_low: float  # 2nd percentile of the disparity [full-resolution px]
    d_high: float  # 98th percentile
    cut_top: bool
    cut_bottom: bool
    cut_left: bool
    cut_right: bool


def _head_ratio(lat: np.ndarray, h: np.ndarray, top: float, g: GateParams, px: float) -> float:
    """The narrowest horizontal slice of the top ``head_band`` of the height (the head or the
    neck) over the width of the body's band from half to four fifths of the height: a person
    narrows at the head from every side (the neck is narrower than both head and chest), a
    cabinet or a pillar does not. NaN when either part has too few points."""
    body = (h >= 0.5 * top) & (h <= 0.8 * top)
    if np.count_nonzero(body) < 10:
        return math.nan
    b2, b98 = quantiles(lat[body], (0.02, 0.98))
    slice_h = 0.04 * top
    narrowest = math.inf
    lo = top * (1.0 - g.head_band)
    while lo < top - 0.5 * slice_h:
        sel = (h >= lo) & (h < lo + slice_h)
        if np.count_nonzero(sel) >= 12:
            s5, s95 = quantiles(lat[sel], (0.05, 0.95))
            narrowest = min(narrowest, s95 - s5 + px)
        lo += slice_h
    if not math.isfinite(narrowest):
        return math.nan
    return narrowest / (b98 - b2 + px)


def _fill_ratio(row: np.ndarray, col: np.ndarray, k: int = 7) -> tuple[float, float]:
    """(fill, compactness) of a cluster's pixels. fill: the mean share of a k×k window
    around each point that holds points of the cluster — near 1 inside a solid body, small
    for matches scattered over a barely textured or repetitive surface (a wall's pattern,
    where only a few windows correlate). compactness: the share of the points in the largest
    connected piece of the pixels grown by k // 2 — a body's parts touch, a scatter's do
    not."""
    r0, c0 = int(row.min()), int(col.min())
    h, w = int(row.max()) - r0 + 1, int(col.max()) - c0 + 1
    m = np.zeros((h + k, w + k), np.float32)
    rr, cc = row - r0 + k // 2, col - c0 + k // 2
    m[rr, cc] = 1.0
    density = cv2.blur(m, (k, k), borderType=cv2.BORDER_CONSTANT)
    fill = float(np.mean(density[rr, cc]))
    grown = (density > 0).astype(np.uint8)
    n, labels = cv2.connectedComponents(grown, connectivity=8)
    counts = np.bincount(labels[rr, cc], minlength=n)
    return fill, float(counts.max() / row.size)


def _width_spread(lat: np.ndarray, h: np.ndarray, top: float, px: float) -> float:
    """How much the upper body's width changes with height: (90th − 10th percentile) over
    the median of the widths (5th–95th percentile across) of its slices, each 5 % of the
    height, from 45 % of the height to the top (slices with fewer than 12 points left out).
    A person narrows at the neck and widens at the shoulders from every side; a post, a
    cabinet or a piece of wall is as wide all the way up (the lower part is left out: a table
    or a chair beside a post would widen it). NaN with fewer than five slices."""
    step = 0.05 * top
    if step <= 0:
        return math.nan
    base = 0.45 * top
    k = np.floor((h - base) / step).astype(np.int64)
    ok = (k >= 0) & (k < 12)
    order = np.argsort(k[ok], kind="stable")
    kk, ll = k[ok][order], lat[ok][order]
    bounds = np.flatnonzero(np.diff(kk)) + 1
    widths = []
    for part in np.split(ll, bounds):
        if part.size >= 12:
            a, b = quantiles(part, (0.05, 0.95))
            widths.append(b - a + px)
    if len(widths) < 5:
        return math.nan
    w10, w50, w90 = quantiles(np.asarray(widths), (0.1, 0.5, 0.9))
    return (w90 - w10) / w50


def cluster_stats(
    cloud: Cloud,
    origin: np.ndarray,
    params: PeopleDetectorParams,
    bounds: tuple[int, int, int, int],
    scale: int = 1,
) -> ClusterStats:
    """The gates' view of a cluster. ``bounds`` (x0, y0, x1, y1): the inclusive full-resolution
    pixel box that was matched; a cluster within a few pixels of its edge is cut there."""
    rho, phi = polar(cloud, origin)
    lat, phi0, rho0 = _local_frame(rho, phi)
    px = rho0 / 290.0  # a pixel's width at that range, roughly (only a margin)
    l2, l98 = quantiles(lat, (0.02, 0.98))
    w = l98 - l2 + px
    r5, r95 = quantiles(rho, (0.05, 0.95))
    depth = r95 - r5
    bottom, top = quantiles(cloud.h, (0.02, 0.995))
    d_low, d_high = quantiles(cloud.d, (0.02, 0.98))
    fill, compact = _fill_ratio(cloud.row, cloud.col)
    margin = 2 * scale + 1
    x0, y0, x1, y1 = bounds
    cut_top = bool(cloud.v.min() <= y0 + margin)
    cut_bottom = bool(cloud.v.max() >= y1 - margin)
    # the left border of what was matched is the right image's: a pixel u of the left image
    # with disparity d is seen at u − d in the right one
    cut_left = bool(min(cloud.u.min(), (cloud.u - cloud.d).min()) <= x0 + margin)
    cut_right = bool(cloud.u.max() >= x1 - margin)
    head_ratio = spread = math.nan
    if not cut_top and top > 0:
        head_ratio = _head_ratio(lat, cloud.h, top, params.gates, px)
        spread = _width_spread(lat, cloud.h, top, px)
    return ClusterStats(
        len(cloud), rho0, phi0, w, depth, top, bottom, head_ratio, fill, compact, spread,
        d_low, d_high,
        cut_top, cut_bottom, cut_left, cut_right,
    )  # fmt: skip


def depth_allowance(params: PeopleDetectorParams, rng: float, fb: float, scale: int) -> float:
    """[m] the spread the matcher's per-pixel noise adds to a cluster's 5th–95th percentile
    depth at range ``rng`` (±1.65 σ_Z, with σ_Z = Z²·σ_d/(f·B), σ_d at the matching scale)."""
    return 2.0 * 1.65 * rng * rng * params.pixel_sigma_d * scale / fb


def gate_cluster(
    stats: ClusterStats,
    params: PeopleDetectorParams,
    geometry: StereoGeometry,
    scale: int = 1,
    gates: GateParams | None = None,
) -> RejectReason | None:
    """None if the cluster may be a person, else why not (see :class:`GateParams`; ``gates``
    overrides ``params.gates``)."""
    g = gates or params.gates
    if stats.n_points * scale * scale < g.min_points:
        return "too few points"
    if stats.range > g.max_range:
        return "too far"
    if not stats.cut_top:
        if stats.top < g.min_height:
            return "too low"
        if stats.top > g.max_height:
            return "too tall"
    elif stats.top > g.max_cut_top:  # the top row sees this high: a wall, a door, a shelf
        return "too tall"
    if not (stats.cut_top or stats.cut_bottom) and stats.top - stats.bottom < g.min_upright:
        return "not upright"
    if stats.width > g.max_width:
        return "too wide"
    narrowest = g.min_width + g.min_width_px * stats.range / geometry.f
    if stats.width < narrowest and not (stats.cut_left or stats.cut_right):
        return "too narrow"
    if stats.depth > g.max_depth + depth_allowance(params, stats.range, geometry.fb, scale):
        return "too deep"
    # cut by a side border, less of the body is seen: a stricter head test
    max_head = g.max_head_ratio_cut if (stats.cut_left or stats.cut_right) else g.max_head_ratio
    if not stats.cut_top and math.isfinite(stats.head_ratio) and stats.head_ratio > max_head:
        return "no head"
    # near, a body that overflows the image may fall apart into pieces (untextured cloth), but
    # its pieces are dense: a wall's stray matches beside a near person are not
    overflows = stats.cut_top and (stats.cut_left or stats.cut_right)
    if stats.fill < g.min_fill or (not overflows and stats.compact < g.min_compact):
        return "scattered"
    if math.isfinite(stats.shape) and stats.shape < g.min_shape:
        return "uniform"
    return None


def _grid_components(cloud: Cloud, cell: float) -> np.ndarray:
    """Labels (0, 1, …) of the 8-connected components of the occupied plan-view cells, per
    point."""
    ix = np.floor(cloud.x / cell).astype(np.int64)
    iy = np.floor(cloud.y / cell).astype(np.int64)
    ix -= ix.min()
    iy -= iy.min()
    grid = np.zeros((int(ix.max()) + 1, int(iy.max()) + 1), np.uint8)
    grid[ix, iy] = 1
    _, labels = cv2.connectedComponents(grid, connectivity=8)
    return labels[ix, iy].astype(np.int64) - 1


def split_cluster(
    cloud: Cloud,
    origin: np.ndarray,
    params: PeopleDetectorParams,
    min_points: int,
    sigma_d: float,
    depth: int = 0,
) -> list[tuple[np.ndarray, bool]]:
    """One cluster split into the people (and the rest) it holds: (indices into ``cloud``,
    whether the part is a wide plane — a wall — that is no one).

    In turn, until nothing splits: (1) depth layers — what stands before a wide plane (a
    person before a wall), else the deepest valley of the disparity histogram (a person
    behind a table), for a cluster too wide, deep or tall for one person; (2) heads, from
    the top-height profile across the line of sight (people side by side); (3) bodies, from
    the nearest-range profile across it (people side by side whose heads are cut off by the
    image)."""
    n = len(cloud)
    whole = [(np.arange(n), False)]
    if depth > 4 or n < 2 * min_points:
        return whole
    rho, phi = polar(cloud, origin)
    lat, _, _ = _local_frame(rho, phi)
    l2, l98 = quantiles(lat, (0.02, 0.98))
    r5, r95 = quantiles(rho, (0.05, 0.95))
    stats_w, stats_dep = l98 - l2, r95 - r5
    top = quantiles(cloud.h, (0.995,))[0]

    def recurse(parts: list[np.ndarray]) -> list[tuple[np.ndarray, bool]]:
        out = []
        for part in parts:
            sub = split_cluster(cloud.take(part), origin, params, min_points, sigma_d, depth + 1)
            out.extend((part[s], wall) for s, wall in sub)
        return out

    g = params.gates
    too_wide = stats_w > g.max_width
    # (1) depth layers: when the cluster is too wide, deep or tall for one person (a person
    # merged with the wall behind, or with the table in front); the smaller layer may be a
    # small part of the cluster (a wall mostly hidden behind the person)
    cut = None
    if too_wide or stats_dep > g.max_depth or top > g.max_height:
        found = _off_a_plane(cloud, lat, sigma_d, min_points, 1.5 * g.max_width)
        if found is not None:
            # the plane is a wall, not searched for people. What is off it is clustered on the
            # grid again and split, where it stands before the plane (its median wall_margin
            # standard deviations nearer): the plane's own stray matches fall apart into
            # small groups, or lie barely off it, and go with the wall
            off, res = found
            labels = _grid_components(cloud.take(off), params.cell)
            order = np.argsort(labels, kind="stable")
            groups = np.split(off[order], np.flatnonzero(np.diff(labels[order])) + 1)
            before = [
                q for q in groups
                if q.size >= min_points
                and quantiles(res[q], (0.5,))[0] >= params.wall_margin * sigma_d
            ]  # fmt: skip
            taken = np.concatenate(before) if before else np.zeros(0, np.intp)
            wall = np.setdiff1d(np.arange(n), taken)
            return [*recurse(before), (wall, True)]
        cut = _split_depth(cloud.d, max(min_points // 4, n // 20), sigma_d)
    if cut is not None:
        near = np.flatnonzero(cloud.d >= cut)
        far = np.flatnonzero(cloud.d < cut)
        return recurse([near, far])
    if not too_wide and stats_w < 2.0 * params.split_separation:
        return whole
    # (2) heads across the line of sight: two or more, or one in a cluster too wide for it
    bin_w = 0.05
    b = np.floor((lat - lat.min()) / bin_w).astype(np.int64)
    n_bins = int(b.max()) + 1
    profile = _profile(b, cloud.h, n_bins, 0.95, min_count=3)
    heads, ranges = _heads(profile, params, bin_w)
    if len(heads) >= 2 or (len(heads) == 1 and too_wide):
        # each bin goes to the head that claims it; an unclaimed bin (an arm or a leg held
        # out, furniture alongside) to the nearest head within half a person's largest width
        owner = np.full(n_bins, -1)
        for i, (lo, hi) in enumerate(ranges):
            owner[lo : hi + 1] = i
        reach = 0.5 * g.max_width / bin_w
        peaks = np.asarray(heads)
        for k in np.flatnonzero((owner < 0) & np.isfinite(profile)):
            j = int(np.argmin(np.abs(peaks - k)))
            if abs(peaks[j] - k) <= reach:
                owner[k] = j
        point_owner = owner[b]
        parts = [np.flatnonzero(point_owner == i) for i in range(len(heads))]
        rest = np.flatnonzero(point_owner < 0)
        if rest.size:
            # the rest splits into its connected runs of bins
            rb = b[rest]
            order = np.argsort(rb, kind="stable")
            runs = np.split(order, np.flatnonzero(np.diff(rb[order]) > 1) + 1)
            parts.extend(rest[r] for r in runs if r.size)
        parts = [q for q in parts if q.size]
        if len(parts) >= 2:
            return recurse(parts)
    # (3) bodies: the nearest-range profile's ridges between two bulges
    if too_wide or stats_w >= 2.0 * params.split_separation:
        near = _profile(b, rho, n_bins, 0.1)
        cuts = _bulges(near, params.split_bulge, round(params.split_separation / bin_w))
        if cuts:
            edges = [0, *cuts, n_bins]
            parts = [np.flatnonzero((b >= e0) & (b < e1)) for e0, e1 in itertools.pairwise(edges)]
            parts = [q for q in parts if q.size]
            if len(parts) >= 2:
                return recurse(parts)
    return whole


def cluster_plan(
    cloud: Cloud,
    origin: np.ndarray,
    params: PeopleDetectorParams,
    min_points: int,
    sigma_d: float,
) -> list[tuple[np.ndarray, bool]]:
    """(indices into ``cloud``, is a wall) per cluster: the occupied cells of a plan-view
    grid (``cell`` metres) joined 8-connected, each component then split by
    :func:`split_cluster`. Clusters with fewer than ``min_points`` points are dropped."""
    if len(cloud) == 0:
        return []
    labels = _grid_components(cloud, params.cell)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)
    out = []
    for grp in groups:
        if grp.size < min_points:
            continue
        for sub, wall in split_cluster(cloud.take(grp), origin, params, min_points, sigma_d):
            if sub.size >= min_points:
                out.append((grp[sub], wall))
    return out


# ---------------------------------------------------------------------------- detections
def stats_width(cloud: Cloud, sel: np.ndarray, origin: np.ndarray) -> float:
    """[m] the visible width (2nd–98th percentile across the line of sight) of ``sel``."""
    if np.count_nonzero(sel) < 5:
        return math.nan
    rho, phi = polar(cloud.take(np.flatnonzero(sel)), origin)
    lat, _, _ = _local_frame(rho, phi)
    lo, hi = quantiles(lat, (0.02, 0.98))
    return hi - lo


def det_cut(stats: ClusterStats) -> bool:
    """Whether a cluster is cut by the left or right border of what was matched."""
    return stats.cut_left or stats.cut_right


def body_offset(
    params: PeopleDetectorParams, width: float, walking_cos: float | None = None
) -> float:
    """[m] from the median of the torso's visible surface to the body's vertical axis, along
    the line of sight, for a torso band ``width`` metres wide.

    An articulated body is wider across the shoulders (with the arms) than it is deep, so the
    surface a camera sees lies nearer the centre seen from the front or back than from the
    side (where the near arm stands out). People walk facing forward, so a person's walking
    direction tells the view best: ``walking_cos`` is the cosine of the angle α between it and
    the line of sight (1: walking straight away, the back seen; −1: towards the camera), and
    the offset is the radius at α of an ellipse with the semi-axes ``offset_back`` (or
    ``offset_front``) along the walk and ``offset_side`` across it,
    1/√(cos²α/a² + sin²α/b²): a torso's horizontal section is about elliptic, and a blend of
    the two offsets linear in cos²α overstates it at every view in between. Without
    it (None: standing, or not yet tracked) the visible width tells the views apart: the
    offset is interpolated linearly between (``width_side``, ``offset_side``) and
    (``width_front``, the mean of ``offset_front`` and ``offset_back``), held at the ends.
    Unknown width too (NaN: the person is cut by the image border, mostly someone near, and a
    person followed is seen from behind): ``offset_back``."""
    p = params
    if walking_cos is not None:
        c2 = min(1.0, walking_cos * walking_cos)
        along = p.offset_back if walking_cos >= 0.0 else p.offset_front
        if along <= 0.0 or p.offset_side <= 0.0:  # a degenerate ellipse: the blend
            return along * c2 + p.offset_side * (1.0 - c2)
        return 1.0 / math.sqrt(c2 / (along * along) + (1.0 - c2) / (p.offset_side**2))
    if not math.isfinite(width):
        return p.offset_back
    t = (width - p.width_side) / (p.width_front - p.width_side)
    t = min(1.0, max(0.0, t))
    return p.offset_side + t * (0.5 * (p.offset_front + p.offset_back) - p.offset_side)


def walk_lean(params: PeopleDetectorParams, walking_cos: float, walking_sin: float) -> float:
    """[m] how far the torso band's centre lies beside the body's centre on the floor, across
    the line of sight (positive: to the left of the ray), for a person walking at the angle α
    to it (``walking_cos``, ``walking_sin`` = cos α, sin α; sin α > 0 heading to the left).

    A walker leans into the walk and swings the arms ahead of the hips: the torso band's
    visible middle leads the floor centre, by ``offset_lean``·sin α across the ray seen from
    behind or the side (cos α ≥ 0; the part along the ray is in :func:`body_offset`).
    Seen from the front the chest and the arms before it balance that out (cos α ≤ −0.5:
    nothing), and in between the lean fades linearly in cos α, so that a person turning
    through side-on does not jump. The default is the simulated walking humanoid's, fitted to
    its detected centres against its true one at 1–2.5 m with α from −1.35 to 1.35 rad; a
    real walker leans too (a few degrees at walking pace): set it for the people a real
    camera sees."""
    fade = min(1.0, max(0.0, 1.0 + 2.0 * walking_cos))
    return params.offset_lean * walking_sin * fade


@dataclass(frozen=True)
class PersonDetection:
    """One person found in the left image.

    Attributes:
        mask: H×W bool, the body's pixels with a trusted disparity (full resolution).
        box: (x0, y0, x1, y1) inclusive pixel box of ``mask``.
        torso, upper, lower: H×W bool, the pixels of ``mask`` in the torso, upper-body and
            lower-body height bands (:class:`PeopleDetectorParams`).
        x, y: [m] footprint-frame position of the body's centre on the floor, from the torso
            points' median pushed :func:`body_offset` along the ray (the pipeline refines it).
        height: [m] the top of the visible points above the floor (a lower bound when
            ``cut_top``).
        disparity: [px] the median full-resolution disparity of the torso (of all points when
            the torso is not seen).
        sigma_xy: [m] 1-σ of the position along and across the line of sight (the stereo
            error model at the matcher's per-pixel noise and the number of torso points).
        stats: the cluster as the gates saw it.
        points: the cluster's points; ``torso_points`` a boolean over them (the torso band).
        scale: the matching scale the points come from (a point is scale×scale pixels).
    """

    mask: np.ndarray
    box: tuple[int, int, int, int]
    torso: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    x: float
    y: float
    height: float
    disparity: float
    sigma_xy: tuple[float, float]
    stats: ClusterStats
    points: Cloud
    torso_points: np.ndarray
    scale: int = 1

    @property
    def range(self) -> float:
        return math.hypot(self.x, self.y)

    @property
    def bearing(self) -> float:
        return math.atan2(self.y, self.x)

    @property
    def n_points(self) -> int:
        return self.stats.n_points

    @property
    def cut(self) -> bool:
        s = self.stats
        return s.cut_left or s.cut_right


@dataclass(frozen=True)
class Rejection:
    """A cluster that did not pass the gates, and why (for diagnostics and tests)."""

    reason: RejectReason
    x: float
    y: float
    stats: ClusterStats


def _beyond(
    part: Cloud,
    region: tuple[int, int, int, int],
    bounds: tuple[int, int, int, int],
    scale: int,
) -> bool:
    """Whether ``part`` reaches an edge of the matched ``region`` that is not an edge of the
    image ``bounds`` (all inclusive full-resolution boxes): its 1st or 99th percentile of
    columns or rows within a few pixels of it (a few stray points do not count)."""
    m = 2 * scale + 1
    rx0, ry0, rx1, ry1 = region
    bx0, by0, bx1, by1 = bounds
    u0, u1 = quantiles(part.u, (0.01, 0.99))
    v0, v1 = quantiles(part.v, (0.01, 0.99))
    return bool(
        (rx0 > bx0 + m and u0 <= rx0 + m)
        or (rx1 < bx1 - m and u1 >= rx1 - m)
        or (ry0 > by0 + m and v0 <= ry0 + m)
        or (ry1 < by1 - m and v1 >= ry1 - m)
    )


def _height_at_row(part: Cloud, row: int) -> float:
    """[m] the height above the floor that image row ``row`` (full resolution) sees at the
    part's depth: the straight line of its points' heights over their rows, extended (a near
    body is nearly at one depth). −inf when the part spans too few rows to tell."""
    if np.ptp(part.v) < 8.0:
        return -math.inf
    slope, at0 = np.polyfit(part.v, part.h, 1)
    return float(at0 + slope * row)


def _hidden_below(cloud: Cloud, part: Cloud, nearer_than: float, share: float = 0.25) -> bool:
    """Whether something nearer than disparity ``nearer_than`` [px] stands below ``part`` in
    the image (a table before a person's legs): in at least ``share`` of the part's columns,
    a point of ``cloud`` below the part's lowest point in that column, with a larger
    disparity."""
    c0 = int(part.col.min())
    lowest = np.full(int(part.col.max()) - c0 + 1, -1, np.int64)
    np.maximum.at(lowest, part.col.astype(np.int64) - c0, part.row.astype(np.int64))
    k = cloud.col.astype(np.int64) - c0
    inside = (k >= 0) & (k < lowest.size)
    k = k[inside]
    hides = (cloud.row[inside] > lowest[k]) & (cloud.d[inside] > nearer_than) & (lowest[k] >= 0)
    n_cols = np.count_nonzero(lowest >= 0)
    return bool(np.unique(k[hides]).size >= share * n_cols)


def _masks_at(shape: tuple[int, int], cloud: Cloud, sel: np.ndarray, scale: int) -> np.ndarray:
    """A full-resolution H×W mask of the points ``sel`` of ``cloud`` (each a ``scale``×``scale``
    block of the full image when matched down-scaled)."""
    mask = np.zeros(shape, bool)
    r = cloud.row[sel] * scale
    c = cloud.col[sel] * scale
    for dr in range(scale):
        for dc in range(scale):
            rr, cc = r + dr, c + dc
            ok = (rr < shape[0]) & (cc < shape[1])
            mask[rr[ok], cc[ok]] = True
    return mask


def two_sided_zncc(
    left: np.ndarray,
    right: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    d: np.ndarray,
    reach: tuple[int, int] = (1, 3),
) -> np.ndarray:
    """For each pixel (row, col) with disparity d, the smaller of two zero-mean normalised
    cross-correlations (−1…1; 0 where a window is flat) between the left image and the right
    image shifted by d: over the window's left half and over its right half (±reach[0] rows ×
    reach[1] + 1 columns each, the pixel's column in both). The right image is sampled with
    linear interpolation along the row.

    A pixel of a surface correlates on both sides at its disparity. A background pixel that
    the matcher gave a silhouette's disparity ("fattening": its window straddled the
    silhouette) correlates only on the silhouette's side; the other side is background shifted
    by the wrong amount, or textureless — a wrong match that no disparity jump reveals when
    the background has no valid disparity of its own. The same test drops a pixel whose true
    disparity lies outside a searched band. On the horizontal gradients, not the grey levels:
    a horizontal edge in the window (the horizon) correlates at any disparity and would hide a
    mismatch in the rows beside it."""
    h, w = left.shape
    L = cv2.Sobel(left, cv2.CV_32F, 1, 0, ksize=1).ravel()
    R = cv2.Sobel(right, cv2.CV_32F, 1, 0, ksize=1).ravel()
    ry, rx = reach
    n = rows.size
    # the fractional shift is the same for every column of a pixel's window
    xs = cols.astype(np.float32) - d.astype(np.float32)
    base = np.floor(xs).astype(np.intp)
    t = (xs - base).astype(np.float32)
    s = 1.0 - t
    sums = np.zeros((2, 5, n), np.float32)  # per half: Σa, Σb, Σaa, Σbb, Σab
    count = [0, 0]
    for dy in range(-ry, ry + 1):
        row0 = np.clip(rows + dy, 0, h - 1) * w
        for dx in range(-rx, rx + 1):
            a = L.take(row0 + np.clip(cols + dx, 0, w - 1))
            i0 = row0 + np.clip(base + dx, 0, w - 2)
            b = R.take(i0) * s + R.take(i0 + 1) * t
            ab, aa, bb = a * b, a * a, b * b
            for half, on in enumerate((dx <= 0, dx >= 0)):
                if on:
                    st = sums[half]
                    st[0] += a
                    st[1] += b
                    st[2] += aa
                    st[3] += bb
                    st[4] += ab
                    count[half] += 1
    out = []
    for st, m in zip(sums, count, strict=True):
        sa, sb, saa, sbb, sab = st
        cov = sab - sa * sb / m
        va = saa - sa * sa / m
        vb = sbb - sb * sb / m
        den = np.sqrt(np.maximum(va, 0.0) * np.maximum(vb, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            out.append(np.where(den > 1e-6, cov / den, 0.0))
    return np.minimum(out[0], out[1])


class PeopleDetector:
    """Person detections from a disparity map (see the module doc).

    :meth:`candidates` turns (a box of) a possibly down-scaled disparity map into the
    :class:`Cloud` of usable points and estimates the floor; :meth:`detect` clusters and
    gates them. ``last_rejected`` holds the clusters the gates refused in the last call.
    """

    def __init__(self, params: PeopleDetectorParams | None = None) -> None:
        self.params = params or PeopleDetectorParams()
        self.last_rejected: list[Rejection] = []

    # ------------------------------------------------------------------ candidate points
    def usable(self, disparity: np.ndarray, gray: np.ndarray | None) -> np.ndarray:
        """Pixels of a disparity map (at the matching scale; ``gray`` the left image at the
        same scale) that may take part: a valid disparity, textured, and not fattened."""
        p = self.params
        ok = np.isfinite(disparity) & (disparity > 0)
        if gray is not None and p.min_texture > 0:
            # horizontal texture in the pixel's own row: a row-wise match has nothing else to
            # go on, and a window reaching into the rows above or below lets a textureless
            # pixel next to a horizontal edge (the sky over the horizon, a wall's top) pass
            # with the disparity the matcher filled it with
            gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
            ok &= cv2.blur(gx * gx, (5, 1)) >= p.min_texture**2
        if p.edge_radius > 0:
            # the near side of a jump: more than edge_jump above the lowest disparity within
            # edge_radius (of the 3×3 median, so that the matcher's own noise is no jump)
            filled = np.where(np.isfinite(disparity), disparity, np.float32(1e6)).astype(np.float32)
            filled = cv2.medianBlur(filled, 3)
            k = 2 * p.edge_radius + 1
            low = cv2.erode(filled, np.ones((k, k), np.uint8))
            with np.errstate(invalid="ignore"):
                ok &= ~(filled - low > p.edge_jump)
        if p.erode > 0:
            # the rim the matcher's window spreads a silhouette's disparity over, where the
            # background beside it gives no jump to find (it is textureless, or was filled in)
            k = 2 * p.erode + 1
            ok = cv2.erode(ok.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
        return ok

    def candidates(
        self,
        disparity: np.ndarray,
        left: np.ndarray | None,
        right: np.ndarray | None,
        geometry: StereoGeometry,
        scale: int = 1,
        box: tuple[int, int, int, int] | None = None,
        floor: FloorPlane | None = None,
    ) -> tuple[Cloud, FloorPlane]:
        """The usable points above the floor, and the floor.

        Args:
            disparity: disparities [px at the matching scale], NaN invalid, of the left image
                at the matching scale; ``left``, ``right`` the grey images at that scale
                (``left`` None: no texture test; either None: no correlation test).
            scale: the matching scale (a pixel of ``disparity`` is scale×scale full pixels).
            box: (x0, y0, x1, y1) inclusive, at the matching scale: only this part was
                matched (None: all of it).
            floor: use this plane; None estimates it from these points.
        """
        p = self.params
        if box is None:
            box = (0, 0, disparity.shape[1] - 1, disparity.shape[0] - 1)
        x0, y0, x1, y1 = box
        gray = None if left is None else left[y0 : y1 + 1, x0 : x1 + 1]
        ok = self.usable(disparity[y0 : y1 + 1, x0 : x1 + 1], gray)
        row, col = np.nonzero(ok)
        row, col = row + y0, col + x0
        ds = disparity[row, col].astype(np.float64)
        d = ds * scale
        u = col * scale + 0.5 * (scale - 1)
        v = row * scale + 0.5 * (scale - 1)
        xyz = geometry.points(u, v, d)
        if floor is None:
            floor = estimate_floor(xyz, p.floor)
        h = floor.height(xyz)
        rho = np.hypot(xyz[:, 0] - geometry.origin[0], xyz[:, 1] - geometry.origin[1])
        keep = (
            (h >= p.min_point_height) & (h <= p.max_point_height)
            & (rho >= p.min_range) & (rho <= p.gates.max_range + 1.0)
        )  # fmt: skip
        if left is not None and right is not None and p.min_zncc > -1.0:  # the costly test last
            idx = np.flatnonzero(keep)
            keep[idx] = two_sided_zncc(left, right, row[idx], col[idx], ds[idx]) >= p.min_zncc
        cloud = Cloud(xyz[keep, 0], xyz[keep, 1], h[keep], d[keep], u[keep], v[keep],
                      row[keep], col[keep])  # fmt: skip
        return cloud, floor

    # ------------------------------------------------------------------ detection
    def detect(
        self,
        cloud: Cloud,
        geometry: StereoGeometry,
        shape: tuple[int, int],
        scale: int = 1,
        gates: GateParams | None = None,
        region: tuple[int, int, int, int] | None = None,
    ) -> list[PersonDetection]:
        """People among ``cloud``'s points, nearest first.

        Args:
            shape: (H, W) of the full-resolution image (the masks' shape); a cluster within a
                few pixels of its border is cut there. scale: as in :meth:`candidates`.
            gates: instead of the parameters' gates.
            region: the full-resolution box (x0, y0, x1, y1) that was matched, when not the
                whole image. A cluster that reaches an edge of it inside the image goes on
                beyond what was matched (a wall, or a person the box was too small for) and
                cannot be judged: it is refused ("beyond the region").
        """
        p = self.params
        bounds = (0, 0, shape[1] - 1, shape[0] - 1)
        g = gates or p.gates
        min_pts = max(1, math.ceil(g.min_points / (scale * scale)))
        origin = geometry.origin
        sigma_d = p.pixel_sigma_d * scale
        people, self.last_rejected = [], []
        for idx, wall in cluster_plan(cloud, origin, p, min_pts, sigma_d):
            part = cloud.take(idx)
            stats = cluster_stats(part, origin, p, bounds, scale)
            reason = "wall" if wall else gate_cluster(stats, p, geometry, scale, gates)
            if reason is None and region is not None and _beyond(part, region, bounds, scale):
                reason = "beyond the region"
            # cut by the image's top (near), a cluster has no height or head to be judged by:
            # what it stands on tells a body from a limb that reaches into the view (by its
            # lowest points: a body cut by the side border too may show a sliver of leg only)
            if (
                reason is None
                and stats.cut_top
                and quantiles(part.h, (0.005,))[0]
                > max(g.max_bottom, _height_at_row(part, bounds[3])) + 0.08
                and not _hidden_below(cloud, part, stats.d_high + 2.0 * sigma_d)
            ):
                reason = "floating"  # an arm swinging out beside a near person
            if reason is not None:
                x_med, y_med = quantiles(part.x, (0.5,))[0], quantiles(part.y, (0.5,))[0]
                self.last_rejected.append(Rejection(reason, x_med, y_med, stats))
                continue
            people.append(self._detection(part, stats, geometry, shape, scale))
        people.sort(key=lambda det: det.range)
        return people

    def _detection(
        self,
        part: Cloud,
        stats: ClusterStats,
        geometry: StereoGeometry,
        shape: tuple[int, int],
        scale: int,
    ) -> PersonDetection:
        p = self.params
        height = stats.top if not stats.cut_top else max(stats.top, p.nominal_height)

        def band(lo_hi: tuple[float, float]) -> np.ndarray:
            return (part.h >= lo_hi[0] * height) & (part.h <= lo_hi[1] * height)

        everything = np.ones(len(part), bool)
        torso = band(p.torso)
        core = torso if np.count_nonzero(torso) >= 10 else everything
        mask = _masks_at(shape, part, everything, scale)
        box = (
            int(part.col.min()) * scale, int(part.row.min()) * scale,
            min(shape[1] - 1, int(part.col.max()) * scale + scale - 1),
            min(shape[0] - 1, int(part.row.max()) * scale + scale - 1),
        )  # fmt: skip
        sx, sy = quantiles(part.x[core], (0.5,))[0], quantiles(part.y[core], (0.5,))[0]
        o = geometry.origin
        dx, dy = sx - o[0], sy - o[1]
        norm = math.hypot(dx, dy)
        off = body_offset(p, math.nan if det_cut(stats) else stats_width(part, core, o))
        x, y = sx + off * dx / norm, sy + off * dy / norm
        n_core = int(np.count_nonzero(core))
        sig_r = norm * norm * p.pixel_sigma_d * scale / geometry.fb / math.sqrt(max(n_core, 1))
        sig_t = norm * p.pixel_sigma_d * scale / geometry.f
        return PersonDetection(
            mask=mask, box=box,
            torso=_masks_at(shape, part, torso, scale),
            upper=_masks_at(shape, part, band(p.upper_body), scale),
            lower=_masks_at(shape, part, band(p.lower_body), scale),
            x=x, y=y, height=stats.top, disparity=quantiles(part.d[core], (0.5,))[0],
            sigma_xy=(sig_r, sig_t), stats=stats, points=part, torso_points=torso, scale=scale,
        )  # fmt: skip
