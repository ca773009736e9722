"""Dense disparity from a rectified stereo pair over the full field of view, and ROI matching.

Conventions: images are rectified, row-aligned, uint8; a point at column ``x`` of the left image
appears at column ``x - d`` of the right one, ``d >= 0`` its disparity **in pixels**. Disparity
maps are float32 H×W with ``NaN`` where there is no (trustworthy) match. (Region-level sub-pixel
refinement is in :mod:`.refine`.)

:class:`DisparityMatcher` wraps OpenCV's ``StereoBM``/``StereoSGBM`` with three additions:

* **Full field of view.** OpenCV gives no disparity in the leftmost ``min_disparity +
  num_disparities`` columns (their candidate range runs off the right image). Both images are
  padded on the left with that many *replicated* border columns before matching and the result
  is cropped, so every column can get a disparity. A disparity whose match ``x - d`` lands in
  the padding (more than ½ px left of the right image's first pixel centre) is not a match and
  is set to NaN: a target at the left border at range Z needs its match f·B/Z px further left,
  which for near targets does not exist. Replication was chosen over black padding because
  black makes an artificial edge at column 0 that SGBM matches, giving wrong values on many
  more of the no-match pixels (before the geometric check, which removes them). StereoBM also
  leaves a ``block_size // 2`` border invalid on the other three sides; for BM those are padded
  the same way.
* **Speckle filtering after cropping** (``cv2.filterSpeckles`` on the visible image only, with
  ``speckle_range`` in pixels for both kinds), so padding columns never join a speckle.
* **ROI matching.** ``compute(..., roi=box)`` matches only a band around the box and returns
  NaN elsewhere. BM is local, and with its default margins its ROI result equals the full-frame
  result bit for bit (only a speckle component crossing the band edge could differ). SGBM
  aggregates matching costs along 1-D paths through the whole image, so a band cannot
  reproduce it exactly; with the default margins the tests check that ≥ 99 % of ROI pixels
  agree with the full frame within 1/16 px.

The matcher object is created once per :class:`DisparityMatcher`; like OpenCV's, it is not
thread-safe (use one per thread).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import Field, StrictInt, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS

__all__ = ["DisparityMatcher", "MatcherConfig", "to_gray"]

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
    n = num_disparities if num_disparities is not None else ndisp
    if n is None:
        return MatcherConfig(kind=kind)
    if not 1 <= int(n) <= 1024:
        raise ValueError(f"num_disparities: must be 1 to 1024 px, got {n}")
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

    BM runs with OpenCV's x-Sobel prefilter: fewer bad pixels than its default
    normalised-response prefilter, at the same density.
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
        that crosses the band edge could still differ). SGBM margins were chosen for ≥ 99 %
        agreement within 1/16 px (the tests check it on Middlebury's Motorcycle); its "sgbm"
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
