"""Target detectors behind one interface: which pixels of the left image are the human.

* ``color`` — an HSV blob of the shipped proxy's hue (saturated orange, hue ≈ 15°).
* ``depth`` — the nearest upright cluster standing on the ground plane, from the disparity alone:
  it works for any target, whatever its colour.
* ``oracle`` — the ground-truth segmentation mask; for measuring pure stereo error (outputs say
  ``oracle`` wherever it was used).

A detector returns a :class:`Detection` (a boolean mask over the left image and its bounding
box) or None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol, get_args

import cv2
import numpy as np


@dataclass(frozen=True)
class Detection:
    """Pixels of the target in the left image: ``mask`` (H×W bool), ``box`` = (x0, y0, x1, y1)
    inclusive pixel indices, ``detector`` the name of who found it. ``extent``: the inclusive
    bounding box of ``mask`` when the detector knows it (it can be wider than ``box``, which a
    detector may trim); None: not known. With it, per-pixel work stays inside that box."""

    mask: np.ndarray
    box: tuple[int, int, int, int]
    detector: str
    extent: tuple[int, int, int, int] | None = None

    @property
    def n_pixels(self) -> int:
        return int(np.count_nonzero(self.mask))


def _detection(mask: np.ndarray, name: str, trim: float = 0.0) -> Detection | None:
    """A detection of ``mask``; its box spans the columns between the ``trim`` and
    ``100 − trim`` percentiles (0: the full extent)."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    y0, y1 = int(ys.min()), int(ys.max())
    extent = (int(xs.min()), y0, int(xs.max()), y1)
    if trim:
        x0, x1 = np.percentile(xs, [trim, 100.0 - trim])
        return Detection(mask, (int(x0), y0, int(x1), y1), name, extent)
    return Detection(mask, extent, name, extent)


class Detector(Protocol):
    name: str
    needs_disparity: bool  # False: detect() ignores disparity and points (they may be None)

    def detect(
        self,
        left_rgb: np.ndarray,
        disparity: np.ndarray,
        points: np.ndarray | None,
        truth_mask: np.ndarray | None = None,
    ) -> Detection | None:
        """``disparity`` H×W float32 (NaN invalid); ``points`` H×W×3 robot-frame points [m] of
        the valid disparities (NaN elsewhere) or None; ``truth_mask`` for the oracle."""
        ...


class ColorDetector:
    """The largest blob of the target's hue: H within ±``hue_tol`` of ``hue`` (degrees), with
    saturation ≥ ``min_sat`` and value ≥ ``min_val`` (0–255), closed morphologically."""

    name = "color"
    needs_disparity = False

    def __init__(
        self,
        hue: float = 15.0,
        hue_tol: float = 12.0,
        min_sat: int = 120,
        min_val: int = 50,
        min_area: int = 30,
    ) -> None:
        self.hue, self.hue_tol, self.min_sat, self.min_val = hue, hue_tol, min_sat, min_val
        self.min_area = min_area
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

    def _ranges(self) -> list[tuple[tuple[int, int, int], tuple[int, int, int]]]:
        """The HSV boxes (lower, upper, inclusive, OpenCV's H in degrees / 2) whose union is
        the pixels that pass: one per run of accepted hues (two when the hue window wraps
        through 0°), S ≥ ``min_sat``, V ≥ ``min_val``."""
        key = (self.hue, self.hue_tol, self.min_sat, self.min_val)
        if getattr(self, "_ranges_key", None) != key:
            h = np.arange(180)
            dh = np.abs((h * 2 - round(self.hue) + 180) % 360 - 180)
            ok = np.flatnonzero(dh <= self.hue_tol)
            runs = np.split(ok, np.flatnonzero(np.diff(ok) > 1) + 1) if ok.size else []
            # the smallest passing S and V (the tests are S >= min_sat, V >= min_val)
            s, v = (max(math.ceil(t), 0) for t in (self.min_sat, self.min_val))
            self._ranges_list = [
                ((int(r[0]), s, v), (int(r[-1]), 255, 255)) for r in runs if s <= 255 and v <= 255
            ]
            self._ranges_key = key
        return self._ranges_list

    def detect(self, left_rgb, disparity, points, truth_mask=None) -> Detection | None:
        hsv = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2HSV)
        mask = np.zeros(hsv.shape[:2], np.uint8)
        for lower, upper in self._ranges():
            mask |= cv2.inRange(hsv, lower, upper)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel)
        n, labels, stats = _components(mask)
        if n <= 1:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA]
        best = 1 + int(np.argmax(areas))
        if stats[best, cv2.CC_STAT_AREA] < self.min_area:
            return None
        tied = 1 + np.flatnonzero(areas == areas[best - 1])
        if tied.size > 1:  # equal areas: the blob met first in raster order, as label order
            best = min(tied, key=lambda lab: int(np.argmax(labels.ravel() == lab)))
        x0, y0 = int(stats[best, cv2.CC_STAT_LEFT]), int(stats[best, cv2.CC_STAT_TOP])
        x1 = x0 + int(stats[best, cv2.CC_STAT_WIDTH]) - 1
        y1 = y0 + int(stats[best, cv2.CC_STAT_HEIGHT]) - 1
        box = (x0, y0, x1, y1)
        return Detection(labels == best, box, self.name, box)


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """8-connected components of a uint8 mask: (count with the background, labels, stats), as
    ``cv2.connectedComponentsWithStats``. Run with OpenCV's block-based algorithm (Grana's
    BBDT) and 16-bit labels when they cannot overflow (≤ 65535 components; an 8-connected
    component needs a 2×2 cell of its own), which is faster than the default call. The
    components and their stats are the same; only the order of the labels may differ."""
    h, w = mask.shape
    ltype = cv2.CV_16U if ((h + 1) // 2) * ((w + 1) // 2) < 65535 else cv2.CV_32S
    n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        mask, 8, ltype, cv2.CCL_GRANA
    )
    return n, labels, stats


class DepthDetector:
    """The nearest upright cluster above the ground plane.

    Robot-frame points (from the disparity) between ``min_height`` and ``max_height`` above the
    floor are binned on a floor grid of ``cell`` metres; 8-connected occupied cells form
    clusters; a cluster counts if its points span at least ``min_extent`` vertically (a person,
    not a box on the floor) and hold ``min_points`` points. The nearest such cluster's pixels are
    the detection. Only textured pixels (local grey-level standard deviation ≥ ``min_texture``
    over 5×5) take part: semi-global matching smears a foreground disparity into the textureless
    background next to it (a white wall or sky), which would otherwise widen the cluster.
    """

    name = "depth"
    needs_disparity = True

    def __init__(
        self,
        cell: float = 0.1,
        min_height: float = 0.15,
        max_height: float = 2.5,
        min_extent: float = 0.8,
        min_points: int = 150,
        max_range: float = 12.0,
        min_texture: float = 4.0,
    ) -> None:
        self.cell, self.min_height, self.max_height = cell, min_height, max_height
        self.min_extent, self.min_points, self.max_range = min_extent, min_points, max_range
        self.min_texture = min_texture

    def _textured(self, left_rgb: np.ndarray) -> np.ndarray:
        gray = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
        mean = cv2.blur(gray, (5, 5))
        var = cv2.blur(gray * gray, (5, 5)) - mean * mean
        return var >= self.min_texture**2

    def detect(self, left_rgb, disparity, points, truth_mask=None) -> Detection | None:
        if points is None:
            return None
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        keep = (
            self._textured(left_rgb)
            & np.isfinite(z)
            & (z > self.min_height)
            & (z < self.max_height)
            & (x > 0)
            & (x < self.max_range)
        )
        if np.count_nonzero(keep) < self.min_points:
            return None
        n_cells = int(np.ceil(2 * self.max_range / self.cell))
        ix = np.floor(x[keep] / self.cell).astype(np.int64)
        iy = np.floor((y[keep] + self.max_range) / self.cell).astype(np.int64)
        inside = (ix >= 0) & (ix < n_cells) & (iy >= 0) & (iy < n_cells)
        grid = np.zeros((n_cells, n_cells), np.uint8)
        grid[ix[inside], iy[inside]] = 1
        n, labels = cv2.connectedComponents(grid, connectivity=8)
        if n <= 1:
            return None
        pixel_label = np.zeros(x.shape, np.int32)
        rows, cols = np.nonzero(keep)
        pixel_label[rows[inside], cols[inside]] = labels[ix[inside], iy[inside]]
        best, best_range = 0, np.inf
        for label in range(1, n):
            sel = pixel_label == label
            count = int(np.count_nonzero(sel))
            if count < self.min_points:
                continue
            zs = z[sel]
            if np.percentile(zs, 98) - np.percentile(zs, 2) < self.min_extent:
                continue
            rng = float(np.median(np.hypot(x[sel], y[sel])))
            if rng < best_range:
                best, best_range = label, rng
        if best == 0:
            return None
        # semi-global matching fattens the silhouette onto the background behind it: the box
        # (whose edges give the direction) leaves out the outermost 3 % of columns on each side
        return _detection(pixel_label == best, self.name, trim=3.0)


class OracleDetector:
    """The ground-truth mask of the human (simulation only): measures pure stereo error."""

    name = "oracle"
    needs_disparity = False

    def detect(self, left_rgb, disparity, points, truth_mask=None) -> Detection | None:
        if truth_mask is None:
            raise ValueError(
                "detector 'oracle' needs a ground-truth mask (simulated runs only; a recorded "
                "dataset has none)"
            )
        return _detection(np.asarray(truth_mask, dtype=bool), self.name)


DetectorName = Literal["color", "depth", "oracle"]
"""The detectors :func:`make_detector` builds."""
DETECTORS = {"color": ColorDetector, "depth": DepthDetector, "oracle": OracleDetector}
assert set(DETECTORS) == set(get_args(DetectorName))


def make_detector(name: str) -> Detector:
    """A detector by name (``color``, ``depth``, ``oracle``)."""
    try:
        return DETECTORS[name]()
    except KeyError:
        raise ValueError(
            f"unknown detector {name!r} (choose from {', '.join(sorted(DETECTORS))})"
        ) from None
