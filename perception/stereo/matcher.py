"""Dense disparity from a rectified stereo pair, and region-level sub-pixel refinement.

Conventions: images are rectified, row-aligned, uint8; a point at column ``x`` of the left image
appears at column ``x - d`` of the right one, ``d >= 0`` its disparity **in pixels**. Disparity
maps are float32 H×W with ``NaN`` where there is no (trustworthy) match.

:class:`DisparityMatcher` wraps OpenCV's ``StereoBM``/``StereoSGBM`` with three additions:

* **Full field of view.** OpenCV gives no disparity in the leftmost ``min_disparity +
  num_disparities`` columns (their candidate range runs off the right image). Both images are
  padded on the left with that many *replicated* border columns before matching and the result
  is cropped, so every column can get a disparity. A disparity whose match ``x - d`` lands in
  the padding (more than ½ px left of the right image's first pixel centre) is not a match and
  is set to NaN: a target at the left border at range Z needs its match f·B/Z px further left,
  which for near targets does not exist. Replication was chosen over black by measurement
  (``tests/test_stereo.py``): both give the same accurate values where the match exists, but
  black padding makes an artificial edge at column 0 that SGBM matches — wrong values on up to
  25 % of the no-match pixels against ≤ 1.4 % with replication (before the geometric check,
  which removes them). StereoBM also leaves a ``block_size // 2`` border invalid on the other
  three sides; for BM those are padded the same way. On Motorcycle the padding adds ~4.6 points
  of density (the left 64 columns, 57 % dense, with fewer bad pixels than the interior).
* **Speckle filtering after cropping** (``cv2.filterSpeckles`` on the visible image only, with
  ``speckle_range`` in pixels for both kinds), so padding columns never join a speckle.
* **ROI matching.** ``compute(..., roi=box)`` matches only a band around the box and returns
  NaN elsewhere. BM is local, and with its default margins its ROI result equals the full-frame
  result bit for bit (only a speckle component crossing the band edge could differ). SGBM
  aggregates matching costs along 1-D paths through the whole image, so a band cannot
  reproduce it exactly; with the default margins ≥ 99 % of ROI pixels agree within 1/16 px
  (measured ≥ 99.8 % on Motorcycle at 320×240, mostly bit-identical).

The matcher object is created once per :class:`DisparityMatcher`; like OpenCV's, it is not
thread-safe (use one per thread).
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictInt, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS

__all__ = [
    "REFINE_FAILED_SIGMA",
    "DisparityMatcher",
    "MatcherConfig",
    "refine_disparity",
    "to_gray",
]

MatcherKind = Literal["bm", "sgbm"]
"""The matchers: OpenCV's StereoBM (block matching) and StereoSGBM (semi-global)."""
SgbmMode = Literal["sgbm", "hh", "3way"]
"""StereoSGBM's path sets."""

_DISP_SCALE = 16  # OpenCV's fixed-point disparity scale (1/16 px)
_SGBM_MODES = {
    "sgbm": cv2.StereoSGBM_MODE_SGBM,
    "hh": cv2.StereoSGBM_MODE_HH,
    "3way": cv2.StereoSGBM_MODE_SGBM_3WAY,
}
# refine_disparity: returned sigma [px] when the Gauss–Newton refinement fails, and the fewest
# usable pixels it accepts.
REFINE_FAILED_SIGMA = 1.0
_MIN_PIXELS = 20


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True, config=PARAMS)
class MatcherConfig:
    """Parameters of :class:`DisparityMatcher` (OpenCV StereoBM / StereoSGBM).

    Attributes:
        kind: ``"bm"`` (block matching, fast, sparser) or ``"sgbm"`` (semi-global).
        num_disparities: size of the disparity search range [px], a positive multiple of 16.
        min_disparity: smallest disparity searched [px]; the range is
            ``[min_disparity, min_disparity + num_disparities)``.
        block_size: matching window side [px], odd (BM: 5…255).
        p1, p2: SGBM smoothness penalties for a ±1 px / larger disparity change between
            neighbours; ``None`` → 8·channels·block² and 32·channels·block² (channels of the
            images passed to ``compute``).
        uniqueness: margin [%] by which the best cost must beat the second best.
        speckle_window: largest speckle [pixels] removed (0 disables speckle filtering).
        speckle_range: largest disparity step [px] inside one connected component.
        texture_threshold: BM only, minimum window texture (sum of |prefiltered| values).
        pre_filter_cap: clip value of the prefiltered (x-Sobel) image, 1…63 (SGBM uses at
            least 15).
        lr_check: largest left–right consistency difference [px] (OpenCV's disp12MaxDiff);
            -1 disables the check for BM. OpenCV's SGBM always checks, with a tolerance of at
            least 1 px (it clamps values < 1 to 1).
        mode: SGBM path set: ``"sgbm"`` (5 directions, one pass), ``"hh"`` (8 directions, full
            two-pass) or ``"3way"`` (OpenCV's fast 3-way variant). Ignored by BM.
        roi_margin: margin [px] of the band matched around a ROI (the band always extends
            ``num_disparities`` further left, for the candidates). ``None``: BM 16 px, plus
            ``num_disparities`` columns either side when ``lr_check >= 0`` (bit-exact); SGBM
            32 px ("sgbm" mode: block_size//2 + 1 below the box), "3way" 48 px left and right
            over the full image height.
    """

    kind: MatcherKind = "sgbm"
    num_disparities: StrictInt = Field(64, ge=16, le=1024, multiple_of=16, description="[px]")
    min_disparity: StrictInt = Field(0, ge=-256, le=256, description="[px]")
    block_size: StrictInt = Field(5, ge=1, le=255, description="[px] odd")
    p1: StrictInt | None = Field(None, ge=0, description="[-] SGBM penalty, ±1 px change")
    p2: StrictInt | None = Field(None, ge=0, description="[-] SGBM penalty, larger change")
    uniqueness: StrictInt = Field(10, ge=0, le=100, description="[%]")
    speckle_window: StrictInt = Field(100, ge=0, description="[pixels]")
    speckle_range: StrictInt = Field(2, ge=0, description="[px]")
    texture_threshold: StrictInt = Field(10, ge=0, description="[-] BM only")
    pre_filter_cap: StrictInt = Field(31, ge=1, le=63, description="[-]")
    lr_check: StrictInt = Field(1, ge=-1, description="[px] -1 = off (BM)")
    mode: SgbmMode = "sgbm"
    roi_margin: StrictInt | None = Field(None, ge=0, description="[px] None = automatic")

    @model_validator(mode="after")
    def _consistent(self) -> MatcherConfig:
        if self.block_size % 2 == 0:
            raise ValueError(f"block_size: must be odd, got {self.block_size}")
        if self.kind == "bm" and self.block_size < 5:
            raise ValueError(f"block_size: must be 5…255 for kind 'bm', got {self.block_size}")
        if self.p1 is not None and self.p2 is not None and self.p2 <= self.p1:
            raise ValueError(f"p2: must be greater than p1 ({self.p1}), got {self.p2}")
        return self

    @property
    def max_disparity(self) -> int:
        """One past the largest disparity searched [px]."""
        return self.min_disparity + self.num_disparities


def matcher_for(
    kind: MatcherKind = "sgbm", ndisp: int | None = None, num_disparities: int | None = None
) -> MatcherConfig:
    """A matcher for a recorded pair: ``num_disparities`` if given, else a calibration's
    ``ndisp`` (its disparity range, e.g. Middlebury's), else the default range; rounded up to
    the next multiple of 16 (OpenCV's matchers need one), so the whole range is searched."""
    n = num_disparities or ndisp
    if n is None:
        return MatcherConfig(kind=kind)
    return MatcherConfig(kind=kind, num_disparities=int(-(-int(n) // 16) * 16))


def to_gray(image: np.ndarray) -> np.ndarray:
    """An RGB (H×W×3) or RGBA (H×W×4) uint8 image as uint8 H×W grey (BT.601 luma).

    A uint8 H×W image is returned unchanged. Channel order is RGB, as from PyBullet,
    scikit-image and matplotlib (not OpenCV's BGR).
    """
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"image: expected uint8, got {a.dtype}")
    if a.ndim == 2:
        return a
    if a.ndim == 3 and a.shape[2] == 3:
        return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    if a.ndim == 3 and a.shape[2] == 4:
        return cv2.cvtColor(a, cv2.COLOR_RGBA2GRAY)
    if a.ndim == 3 and a.shape[2] == 1:
        return np.ascontiguousarray(a[:, :, 0])
    raise ValueError(f"image: expected H×W, H×W×3 or H×W×4, got shape {a.shape}")


def _band(img: np.ndarray, x_start: int, x_end: int, y_start: int, y_end: int) -> np.ndarray:
    """``img[y_start:y_end, x_start:x_end]`` with out-of-image parts filled by edge replication."""
    h, w = img.shape[:2]
    xs, xe = max(x_start, 0), min(x_end, w)
    ys, ye = max(y_start, 0), min(y_end, h)
    inner = img[ys:ye, xs:xe]
    pads = (ys - y_start, y_end - ye, xs - x_start, x_end - xe)
    if not any(pads):
        return np.ascontiguousarray(inner)
    return cv2.copyMakeBorder(inner, *pads, cv2.BORDER_REPLICATE)


class DisparityMatcher:
    """Dense disparity [px] of a rectified pair over the full field of view (see module doc).

    BM runs with OpenCV's x-Sobel prefilter (on Motorcycle, block 9: bad-2.0 4.7 % against
    6.0 % with the default normalised-response prefilter, at 85 % density either way).
    """

    def __init__(self, cfg: MatcherConfig) -> None:
        if not isinstance(cfg, MatcherConfig):
            raise TypeError(f"cfg: expected a MatcherConfig, got {type(cfg).__name__}")
        self.cfg = cfg
        c = cfg
        # OpenCV's own speckle filter is off: speckles are removed after cropping the padding.
        if c.kind == "bm":
            m = cv2.StereoBM_create(c.num_disparities, c.block_size)
            m.setMinDisparity(c.min_disparity)
            m.setTextureThreshold(c.texture_threshold)
            m.setPreFilterCap(c.pre_filter_cap)
            m.setPreFilterType(cv2.StereoBM_PREFILTER_XSOBEL)
            self._side = c.block_size // 2 + 1  # BM's invalid border (+1 for the x-Sobel)
        else:
            m = cv2.StereoSGBM_create(
                minDisparity=c.min_disparity,
                numDisparities=c.num_disparities,
                blockSize=c.block_size,
                preFilterCap=c.pre_filter_cap,
                mode=_SGBM_MODES[c.mode],
            )
            self._side = 0
        m.setUniquenessRatio(c.uniqueness)
        m.setDisp12MaxDiff(c.lr_check)
        m.setSpeckleWindowSize(0)
        self._matcher = m
        self._channels = 0  # channel count the SGBM penalties are currently set for
        self._roi_margins = self._margins(c)

    @staticmethod
    def _margins(c: MatcherConfig) -> tuple[int, int, int | None, int | None]:
        """ROI band margins (left, right, top, bottom) [px]; ``None`` = to the image edge.

        BM is local: 16 px (window, prefilter) plus, with the left-right check on,
        ``num_disparities`` columns either side make it bit-exact (only a speckle component
        that crosses the band edge could still differ). SGBM margins were measured on
        Motorcycle (320×240, 80×150 boxes) for ≥ 99 % agreement within 1/16 px; its "sgbm"
        mode aggregates nothing from below a pixel, so its bottom margin is the window
        half-height. OpenCV's 3-way mode depends on the rows below and on the image height,
        so it is always matched over the full height.
        """
        half = c.block_size // 2 + 1
        if c.kind == "bm":
            m = 16 if c.roi_margin is None else c.roi_margin
            # the left-right check compares with the right image's best match, which competes
            # with left pixels up to num_disparities columns to either side
            mx = m + (c.num_disparities if c.lr_check >= 0 else 0)
            return (mx, mx, m, m)
        if c.mode == "3way":
            m = 48 if c.roi_margin is None else c.roi_margin
            return (m, m, None, None)
        m = 32 if c.roi_margin is None else c.roi_margin
        return (m, m, m, min(m, half) if c.mode == "sgbm" else m)

    def _set_channels(self, channels: int) -> None:
        if self.cfg.kind == "bm" or channels == self._channels:
            return
        b2 = self.cfg.block_size**2
        p1 = self.cfg.p1 if self.cfg.p1 is not None else 8 * channels * b2
        p2 = self.cfg.p2 if self.cfg.p2 is not None else 32 * channels * b2
        self._matcher.setP1(p1)
        self._matcher.setP2(max(p2, p1 + 1))
        self._channels = channels

    def _check(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        left, right = np.asarray(left), np.asarray(right)
        for name, a in (("left", left), ("right", right)):
            if a.dtype != np.uint8:
                raise ValueError(f"{name}: expected a uint8 image, got {a.dtype}")
            if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3)):
                raise ValueError(f"{name}: expected H×W (or H×W×3 RGB), got shape {a.shape}")
        if left.shape != right.shape:
            raise ValueError(f"right: shape {right.shape} differs from left {left.shape}")
        if left.ndim == 3 and (left.shape[2] == 1 or self.cfg.kind == "bm"):
            left, right = to_gray(left), to_gray(right)
        return left, right

    def compute(
        self,
        left_gray: np.ndarray,
        right_gray: np.ndarray,
        roi: tuple[int, int, int, int] | None = None,
        disparities: tuple[int, int] | None = None,
    ) -> np.ndarray:
        """Disparity [px] of a rectified pair, float32 H×W, NaN = invalid.

        Args:
            left_gray, right_gray: rectified uint8 H×W images (H×W×3 RGB also accepted: SGBM then
                matches in colour, BM converts to grey).
            roi: ``(x0, y0, x1, y1)`` inclusive pixel box of the left image; only a band around it
                is matched and everything outside the box is NaN. The box is clipped to the
                image; an empty box gives an all-NaN map.
            disparities: ``(min_disparity, num_disparities)`` to search in this call instead of
                the configured range (``num_disparities`` a positive multiple of 16). The cost of
                a match is proportional to the number of disparities, so a narrow band around a
                predicted disparity is cheap. A pixel whose true disparity lies outside the band
                gets the band's nearest candidate or no match: callers that search a band
                should distrust values at its edges (see ``StereoPipeline``).
        """
        left, right = self._check(left_gray, right_gray)
        self._set_channels(1 if left.ndim == 2 else 3)
        c = self.cfg
        if disparities is not None and tuple(disparities) != (c.min_disparity, c.num_disparities):
            d_min, n_disp = (int(v) for v in disparities)
            if n_disp <= 0 or n_disp % 16:
                raise ValueError(f"disparities: num_disparities must be a positive multiple of "
                                 f"16, got {n_disp}")  # fmt: skip
            m = self._matcher
            m.setMinDisparity(d_min)
            m.setNumDisparities(n_disp)
            try:
                return self._compute(left, right, roi, d_min, n_disp)
            finally:
                m.setMinDisparity(c.min_disparity)
                m.setNumDisparities(c.num_disparities)
        return self._compute(left, right, roi, c.min_disparity, c.num_disparities)

    def _compute(
        self,
        left: np.ndarray,
        right: np.ndarray,
        roi: tuple[int, int, int, int] | None,
        d_min: int,
        n_disp: int,
    ) -> np.ndarray:
        """:meth:`compute` with the matcher set to search ``[d_min, d_min + n_disp)``."""
        h, w = left.shape[:2]
        c, side = self.cfg, self._side
        out = np.full((h, w), np.nan, np.float32)
        # columns of padding on the left / right so that every column has its full search range
        lpad = max(d_min + n_disp, 0) + side
        rpad = max(-d_min, 0) + side
        if roi is None:
            box = (0, 0, w - 1, h - 1)
            # the band matched (the padded image), in original-image coordinates
            bx0, by0, bx1, by1 = -lpad, -side, w + rpad, h + side
        else:
            if len(roi) != 4 or not all(_is_int(v) for v in roi):
                raise ValueError(f"roi: expected four integers (x0, y0, x1, y1), got {roi!r}")
            x0, y0 = max(int(roi[0]), 0), max(int(roi[1]), 0)
            x1, y1 = min(int(roi[2]), w - 1), min(int(roi[3]), h - 1)
            if x1 < x0 or y1 < y0:
                return out
            box = (x0, y0, x1, y1)
            ml, mr, mt, mb = self._roi_margins
            bx0 = max(x0 - ml, 0) - lpad
            bx1 = min(x1 + 1 + mr, w) + rpad
            by0 = (max(y0 - mt, 0) if mt is not None else 0) - side
            by1 = (min(y1 + 1 + mb, h) if mb is not None else h) + side
        lb = _band(left, bx0, bx1, by0, by1)
        rb = _band(right, bx0, bx1, by0, by1)
        raw = self._matcher.compute(lb, rb)
        # the part of the band inside the image (the padding cropped off)
        vx0, vx1, vy0, vy1 = bx0 + lpad, bx1 - rpad, by0 + side, by1 - side
        disp = raw[side : side + vy1 - vy0, lpad : lpad + vx1 - vx0].copy()
        invalid = (d_min - 1) * _DISP_SCALE
        # geometric check: the match x - d must lie in the right image, not in its padding
        # (d > x + 1/2, or d < x - (w - 1) - 1/2 when negative disparities are searched)
        cols = np.arange(vx0, vx1, dtype=np.int32) * _DISP_SCALE
        disp[disp > cols + _DISP_SCALE // 2] = invalid
        if d_min < 0:
            disp[disp < cols - ((w - 1) * _DISP_SCALE + _DISP_SCALE // 2)] = invalid
        if c.speckle_window > 0:
            cv2.filterSpeckles(disp, invalid, c.speckle_window, c.speckle_range * _DISP_SCALE)
        d = disp.astype(np.float32)
        d *= 1.0 / _DISP_SCALE
        d[disp < d_min * _DISP_SCALE] = np.nan
        if roi is None:
            return d
        bx, by, ex, ey = box
        out[by : ey + 1, bx : ex + 1] = d[by - vy0 : ey + 1 - vy0, bx - vx0 : ex + 1 - vx0]
        return out


def _smooth(img: np.ndarray, sigma: float) -> np.ndarray:
    a = img.astype(np.float32)
    if sigma > 0:
        a = cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return a


def _ndimage():
    """scipy.ndimage, imported on first use: it costs ~0.3 s, which a CLI command that never
    refines should not pay. :class:`.pipeline.StereoPipeline` imports it when it is built, so
    that a control loop's first frame does not stall on it."""
    from scipy import ndimage  # scipy is a dependency

    return ndimage


def _bspline_coeffs(a: np.ndarray) -> np.ndarray:
    """Cubic B-spline coefficients of each row of ``a`` (interpolating prefilter along x)."""
    return _ndimage().spline_filter1d(a.astype(np.float64), 3, axis=1, mode="mirror")


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D float64 array, bit for bit (NaN if it holds one), without its
    generic-axis overhead (~20 µs, which the Gauss–Newton loop below pays twice a step)."""
    n = a.size
    half = n // 2
    kth = [half - 1, half, n - 1] if n % 2 == 0 else [half, n - 1]
    part = np.partition(a, kth)
    if math.isnan(part[-1]):
        return math.nan
    if n % 2:
        return float(part[half])
    return float((part[half - 1] + part[half]) / 2.0)


def _sample_x(
    flat: np.ndarray, row_start: np.ndarray, cols: np.ndarray, spline: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Value and x-derivative of an image at integer rows and real ``cols``.

    ``flat`` is the image raveled (C order) and ``row_start`` the flat index of each sample's
    row start (row × image width): one flat gather per neighbour is cheaper than 2-D fancy
    indexing. ``spline``: the image holds cubic B-spline coefficients
    (:func:`_bspline_coeffs`) and the interpolant is the cubic spline; otherwise linear
    interpolation, whose derivative is the (piecewise constant) slope between the two
    neighbours.
    """
    i0 = np.floor(cols).astype(np.intp)
    t = cols - i0
    idx = row_start + i0
    if not spline:
        p1, p2 = flat.take(idx), flat.take(idx + 1)
        return p1 + t * (p2 - p1), p2 - p1
    t2 = t * t
    t3 = t2 * t
    u = 1.0 - t
    w0, w3 = u * u * u / 6.0, t3 / 6.0
    w1 = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0
    w2 = 1.0 - w0 - w1 - w3
    g0, g3 = -0.5 * u * u, 0.5 * t2
    g1 = 1.5 * t2 - 2.0 * t
    g2 = -g0 - g1 - g3
    p0, p1, p2, p3 = flat.take(idx - 1), flat.take(idx), flat.take(idx + 1), flat.take(idx + 2)
    value = w0 * p0 + w1 * p1 + w2 * p2 + w3 * p3
    slope = g0 * p0 + g1 * p1 + g2 * p2 + g3 * p3
    return value, slope


def refine_disparity(
    left_gray: np.ndarray,
    right_gray: np.ndarray,
    mask: np.ndarray,
    d0: float,
    *,
    iterations: int = 10,
    smooth_sigma: float = 1.0,
    min_gradient: float = 2.0,
    interpolation: Literal["spline", "linear"] = "spline",
    photometric: bool = True,
    robust: bool = True,
    max_pixels: int | None = None,
    tolerance: float = 1e-4,
    scale_iterations: int | None = None,
    bounds: tuple[int, int, int, int] | None = None,
    standard_error: bool = True,
) -> tuple[float, float]:
    """One sub-pixel disparity [px] for a whole region, and its standard error [px].

    OpenCV's disparities are quantised to 1/16 px and SGBM's are pixel-locked (biased towards
    particular fractions by up to ~0.3 px), so a median over a target inherits that error. This
    estimates ONE horizontal shift ``d`` for all pixels of ``mask`` by Gauss–Newton on

        Σ_mask ρ( I_L(x, y) − (a·I_R(x − d, y) + b) )

    starting from ``d0`` (e.g. the median of the matcher's disparities over the mask). Both images
    are converted to float and smoothed with a Gaussian of ``smooth_sigma`` px; ``I_R`` is sampled
    off-grid along x.

    Args:
        left_gray, right_gray: rectified H×W images (uint8 or float), grey levels.
        mask: bool H×W, the region in the left image (an integer mask counts non-zero).
        d0: starting disparity [px]; the result must stay within 1 px of it.
        iterations: largest number of Gauss–Newton steps (converged: step < 1e-4 px).
        smooth_sigma: Gaussian pre-smoothing [px] of both images (0 = none).
        min_gradient: pixels with |∂I_L/∂x| below this [grey levels/px] carry no horizontal
            information and are left out.
        interpolation: ``"spline"`` (default): cubic B-spline along x. ``"linear"``: linear
            interpolation; its phase error biases ``d`` periodically in the fractional part
            of the disparity (±0.009 px on Motorcycle's spectrum at ``smooth_sigma`` = 1,
            ±0.012 px on the test texture), which the B-spline cuts by about 10×.
        photometric: also fit a gain ``a`` and offset ``b`` between the cameras.
        robust: Huber loss (k = 1.345·σ̂, σ̂ from the MAD of the residuals) instead of squares,
            so that a few background pixels inside the mask do not drag ``d``.
        max_pixels: with more usable pixels than this, fit only those on a regular grid of
            stride k = ⌈√(n / max_pixels)⌉ (rows and columns ≡ 0 mod k, counted from the
            region's corner): the cost drops by k² while ``sigma_d`` rises by less than k,
            since neighbours within the pre-smoothing are correlated anyway (the standard error
            is computed for the pixels actually used). None: all pixels.
        tolerance: converged when a Gauss–Newton step in ``d`` is smaller than this [px].
        scale_iterations: re-estimate the Huber scale σ̂ only in the first this many steps,
            then keep it (None: every step). Re-estimating it every step changes the weights
            every step, and on a near, slanted target the iteration then creeps instead of
            converging (measured: with 10 steps ~55 % of close-range fits "fail" this way, and
            converge with 30).
        bounds: ``(x0, y0, x1, y1)``, an inclusive pixel box that holds every pixel of
            ``mask`` (e.g. the detection's box): only that part of the mask is searched. A
            speed hint; pixels of ``mask`` outside it are ignored.
        standard_error: False skips the sandwich covariance (~0.2 ms) and returns NaN as
            ``sigma_d`` for a converged fit — for callers that use ``d`` alone.

    Returns:
        ``(d, sigma_d)`` [px]. ``sigma_d`` is the Gauss–Newton (sandwich) standard error from
        the residuals, with the spatial correlation that the Gaussian pre-smoothing puts into
        the residuals (exp(−Δ²/4σ²)) accounted for; it covers noise, not model error (a region
        that is not one fronto-parallel disparity, mask errors). On failure — fewer than 20
        usable pixels, a singular system, no convergence within ``iterations``, a step more than
        1 px away from ``d0``, a non-finite ``d0`` — the result is ``(d0,``
        :data:`REFINE_FAILED_SIGMA` ``)``: ``d0`` unchanged with a sigma of 1 px.
    """
    L = np.asarray(left_gray)
    R = np.asarray(right_gray)
    M = np.asarray(mask)
    if L.ndim != 2 or R.shape != L.shape:
        raise ValueError(
            f"right_gray: expected the shape of left_gray {L.shape} (H×W), got {R.shape}"
        )
    if M.shape != L.shape or not (M.dtype == np.bool_ or np.issubdtype(M.dtype, np.integer)):
        raise ValueError(f"mask: expected a bool array of shape {L.shape}, got {M.dtype} {M.shape}")
    if interpolation not in ("spline", "linear"):
        raise ValueError(f"interpolation: expected 'spline' or 'linear', got {interpolation!r}")
    if not (_is_int(iterations) and iterations >= 1):
        raise ValueError(f"iterations: expected an integer >= 1, got {iterations!r}")
    if not smooth_sigma >= 0:
        raise ValueError(f"smooth_sigma: expected >= 0 px, got {smooth_sigma!r}")
    d0 = float(d0)
    fail = (d0, REFINE_FAILED_SIGMA)
    if not math.isfinite(d0):
        return fail
    w = L.shape[1]
    spline = interpolation == "spline"
    if bounds is None:
        ys, xs = np.nonzero(M)
    else:  # the same pixels in the same (row-major) order, from the box alone
        bx0, by0 = max(int(bounds[0]), 0), max(int(bounds[1]), 0)
        ys, xs = np.nonzero(M[by0 : int(bounds[3]) + 1, bx0 : int(bounds[2]) + 1])
        ys, xs = ys + by0, xs + bx0
    # a fixed pixel set: the interpolation support stays inside the right image for |d-d0| <= 1
    lo, hi = (2.0, w - 3.0) if spline else (0.0, w - 2.0)
    inside = (xs - d0 - 1.0 >= lo) & (xs - d0 + 1.0 <= hi)
    ys, xs = ys[inside], xs[inside]
    if ys.size < _MIN_PIXELS:
        return fail
    pad = math.ceil(3.0 * smooth_sigma) + 8
    y_lo, y_hi = int(ys.min()) - pad, int(ys.max()) + pad + 1
    lx_lo, lx_hi = int(xs.min()) - pad, int(xs.max()) + pad + 1
    rx_lo = math.floor(xs.min() - d0) - 1 - pad
    rx_hi = math.ceil(xs.max() - d0) + 2 + pad
    left_s = _smooth(_band(L, lx_lo, lx_hi, y_lo, y_hi), smooth_sigma)
    right_s = _smooth(_band(R, rx_lo, rx_hi, y_lo, y_hi), smooth_sigma)
    right_c = _bspline_coeffs(right_s) if spline else right_s.astype(np.float64)
    rows = ys - y_lo
    lcols = xs - lx_lo
    k = 1
    if max_pixels is not None and ys.size > max_pixels:
        k = math.ceil(math.sqrt(ys.size / max(int(max_pixels), 1)))
        on_grid = (rows % k == 0) & (lcols % k == 0)
        rows, lcols, xs = rows[on_grid], lcols[on_grid], xs[on_grid]
    # |∂I_L/∂x| by central differences, at the candidate pixels only (they lie ``pad`` px
    # inside the band, so never on its edge)
    grad = 0.5 * (left_s[rows, lcols + 1] - left_s[rows, lcols - 1])
    keep = np.abs(grad) >= min_gradient
    rows, lcols = rows[keep], lcols[keep]
    rcols = (xs[keep] - rx_lo).astype(np.float64)
    lv = left_s[rows, lcols].astype(np.float64)
    n = rows.size
    npar = 3 if photometric else 1
    if n < max(_MIN_PIXELS, 4 * npar):
        return fail
    flat_c = right_c.ravel()
    row_start = rows * right_c.shape[1]
    jac = np.empty((n, npar))  # filled column by column: the layout np.stack would give
    if photometric:
        jac[:, 2] = -1.0

    def linearise(d: float, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """Residuals [grey levels] and their Jacobian w.r.t. (d, a, b) (``jac``, overwritten)."""
        rv, rg = _sample_x(flat_c, row_start, rcols - d, spline)
        res = lv - (a * rv + b)
        np.multiply(a, rg, out=jac[:, 0])
        if photometric:
            np.negative(rv, out=jac[:, 1])
        return res, jac

    kept_k: list[float] = []

    def huber_scale(res: np.ndarray, keep: bool = False) -> float:
        """The Huber threshold k = 1.345·σ̂ [grey levels]; ``keep``: the last one."""
        if keep and kept_k:
            return kept_k[-1]
        scale = 1.4826 * _median(np.abs(res - _median(res)))
        k = 1.345 * max(scale, 1e-3)
        kept_k.append(k)
        return k

    d, a, b = d0, 1.0, 0.0
    converged = False
    for it in range(iterations):
        res, jac = linearise(d, a, b)
        if robust:
            # IRLS weights ψ(r)/r of the Huber loss: 1 inside ±k, k/|r| outside (and 1 at r = 0;
            # equal, bit for bit, to clip(r, −k, k)/r)
            hk = huber_scale(res, keep=scale_iterations is not None and it >= scale_iterations)
            with np.errstate(divide="ignore"):
                wts = np.minimum(hk / np.abs(res), 1.0)
        else:
            wts = np.where(res != 0.0, res / np.where(res != 0.0, res, 1.0), 1.0)
        try:
            step = -np.linalg.solve(jac.T @ (jac * wts[:, None]), jac.T @ (wts * res))
        except np.linalg.LinAlgError:
            return fail
        if not np.all(np.isfinite(step)):
            return fail
        d += float(step[0])
        if photometric:
            a += float(step[1])
            b += float(step[2])
        if abs(d - d0) > 1.0:
            return fail
        if abs(step[0]) < tolerance:
            converged = True
            break
    if not converged:
        return fail
    if not standard_error:
        return d, math.nan
    # sandwich covariance A⁻¹·B·A⁻¹ with A = Σ ψ'·J·Jᵀ and B = s²·Σ_ij J_i·J_jᵀ·ρ(Δ_ij), where
    # ρ(Δ) = exp(−|Δ|²/(4σ²)) is the correlation of white noise after Gaussian smoothing σ
    res, jac = linearise(d, a, b)
    if robust:
        hk = huber_scale(res)
        psi, dpsi = np.clip(res, -hk, hk), (np.abs(res) <= hk).astype(np.float64)
    else:
        psi, dpsi = res, np.ones(n)
    A = jac.T @ (jac * dpsi[:, None])
    s2 = float(psi @ psi) / (n - npar)
    # the residuals' correlation, on the grid of the pixels used (stride k)
    grid = (-(-left_s.shape[0] // k), -(-left_s.shape[1] // k))
    planes = np.zeros((npar, *grid), np.float64)
    planes[:, rows // k, lcols // k] = jac.T
    if smooth_sigma > 0:
        sg = math.sqrt(2.0) * smooth_sigma
        reach = math.ceil(4.0 * sg / k)
        u = k * np.arange(-reach, reach + 1, dtype=np.float64)
        k1 = np.exp(-(u**2) / (2.0 * sg * sg))
        filt = np.stack(
            [cv2.sepFilter2D(p, -1, k1, k1, borderType=cv2.BORDER_CONSTANT) for p in planes]
        )
    else:
        filt = planes
    B = s2 * np.einsum("pij,qij->pq", planes, filt)
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return fail
    var = float((Ai @ B @ Ai)[0, 0])
    if not (math.isfinite(var) and var >= 0.0):
        return fail
    return d, math.sqrt(var)
