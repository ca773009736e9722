"""Appearance descriptors of people: colour histograms of the upper and lower body.

A body part is described by where its pixels fall in HSV: pixels with enough saturation and
brightness for their hue to mean something go into a hue × saturation histogram (hue and
saturation do not change when the light gets brighter or dimmer, only the value does);
the others (black, grey, white clothing, deep shadow) go into a coarse value histogram, so a
black shirt and a white one still differ. Both parts are histograms over the whole part, not
over its layout, so the front and the back of a shirt of one colour look alike even when only
the front carries a print. Votes are shared between neighbouring bins (hue circularly), so a
colour on a bin edge does not flip between bins with the noise.

Descriptors are compared with the Bhattacharyya (Hellinger) distance, √(1 − Σ√(p·q)), in
[0, 1] (OpenCV's ``HISTCMP_BHATTACHARYYA`` for normalised histograms). A track keeps an
:class:`AppearanceModel`, an exponentially weighted mean of its descriptors with a time
constant of ``memory`` seconds.

Where it fails: two people in the same colours cannot be told apart (motion has to do it);
a coloured light shifts hue; a mask that includes background or another person (partial
occlusion) pollutes the histogram, so a detector should hand over no descriptor then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass as std_dataclass
from functools import cached_property

import cv2
import numpy as np
from pydantic import Field, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS


@dataclass(frozen=True, config=PARAMS)
class AppearanceParams:
    """Colour descriptors (section ``[appearance]``): bins, which pixels have a hue, how fast
    a track's model follows what it sees."""

    hue_bins: StrictInt = Field(16, ge=2, le=180, description="[-] hue bins over 360°")
    sat_bins: StrictInt = Field(4, ge=1, le=64, description="[-] saturation bins over [s_min, 1]")
    value_bins: StrictInt = Field(
        4, ge=1, le=64, description="[-] value bins of the achromatic pixels over [0, 1]"
    )
    s_min: StrictFloat = Field(
        0.25, gt=0, lt=1, description="[-] saturation below which a pixel's hue is not used"
    )
    v_min: StrictFloat = Field(
        0.15, ge=0, lt=1, description="[-] value below which a pixel's hue is not used"
    )
    min_pixels: StrictInt = Field(
        40, ge=1, description="[px] a part with fewer mask pixels has no descriptor"
    )
    upper_weight: StrictFloat = Field(
        0.5, gt=0, lt=1, description="[-] weight of the upper body in the distance"
    )
    memory: StrictFloat = Field(
        2.0, gt=0, description="[s] time constant of a track's appearance model"
    )

    @property
    def size(self) -> int:
        """Length of one part's histogram."""
        return self.hue_bins * self.sat_bins + self.value_bins


@std_dataclass(frozen=True)
class Descriptor:
    """One view of a person: normalised histograms (sum 1) of the upper and lower body, or
    None for a part that was not seen well enough."""

    upper: np.ndarray | None
    lower: np.ndarray | None

    @property
    def empty(self) -> bool:
        return self.upper is None and self.lower is None

    @cached_property
    def roots(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """√ of each part's histogram (what the Bhattacharyya coefficient multiplies)."""
        return tuple(None if h is None else np.sqrt(h) for h in (self.upper, self.lower))


def _soft_votes(x: np.ndarray, n: int, circular: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear split of values x in [0, 1] (bin centres at (i + ½)/n) between two bins: returns
    (lower bin, upper bin, weight of the upper bin)."""
    pos = x * n - 0.5
    lo = np.floor(pos)
    w = pos - lo
    lo = lo.astype(np.int64)
    hi = lo + 1
    if circular:
        lo %= n
        hi %= n
    else:
        lo = np.clip(lo, 0, n - 1)
        hi = np.clip(hi, 0, n - 1)
    return lo, hi, w


def hsv_histogram(
    h: np.ndarray, s: np.ndarray, v: np.ndarray, params: AppearanceParams
) -> np.ndarray | None:
    """The part histogram of pixels with hue h [turns, 0…1), saturation s and value v in
    [0, 1] (1-D arrays of one length); None when there are fewer than ``min_pixels``."""
    h, s, v = (np.asarray(a, dtype=np.float64).ravel() for a in (h, s, v))
    if h.size < params.min_pixels:
        return None
    hb, sb, vb = params.hue_bins, params.sat_bins, params.value_bins
    out = np.zeros(params.size)
    chroma = (s >= params.s_min) & (v >= params.v_min)
    if np.any(chroma):
        h0, h1, wh = _soft_votes(np.mod(h[chroma], 1.0), hb, circular=True)
        s_rel = (np.clip(s[chroma], params.s_min, 1.0) - params.s_min) / (1.0 - params.s_min)
        s0, s1, ws = _soft_votes(s_rel, sb, circular=False)
        for hi, wh_ in ((h0, 1.0 - wh), (h1, wh)):
            for si, ws_ in ((s0, 1.0 - ws), (s1, ws)):
                out[: hb * sb] += np.bincount(hi * sb + si, weights=wh_ * ws_, minlength=hb * sb)
    grey = ~chroma
    if np.any(grey):
        v0, v1, wv = _soft_votes(np.clip(v[grey], 0.0, 1.0), vb, circular=False)
        out[hb * sb :] += np.bincount(v0, weights=1.0 - wv, minlength=vb)
        out[hb * sb :] += np.bincount(v1, weights=wv, minlength=vb)
    return out / out.sum()


def describe(
    image: np.ndarray,
    upper_mask: np.ndarray | None,
    lower_mask: np.ndarray | None,
    params: AppearanceParams,
) -> Descriptor:
    """The descriptor of one detection: ``image`` the left RGB image (H×W×3 uint8), the masks
    H×W booleans (or None) of the pixels of the upper and the lower body."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image: expected an H×W×3 uint8 RGB image, got {img.shape} {img.dtype}")
    hsv = None
    parts = []
    for name, mask in (("upper_mask", upper_mask), ("lower_mask", lower_mask)):
        if mask is None:
            parts.append(None)
            continue
        m = np.asarray(mask, dtype=bool)
        if m.shape != img.shape[:2]:
            raise ValueError(f"{name}: shape {m.shape} does not match the image {img.shape[:2]}")
        if hsv is None:
            hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL)  # H, S, V all on 0…255
        px = hsv[m].astype(np.float64)
        parts.append(hsv_histogram(px[:, 0] / 256.0, px[:, 1] / 255.0, px[:, 2] / 255.0, params))
    return Descriptor(upper=parts[0], lower=parts[1])


def bhattacharyya(p: np.ndarray, q: np.ndarray) -> float:
    """√(1 − Σ√(p·q)) of two normalised histograms, in [0, 1]: 0 the same, 1 disjoint."""
    bc = float(np.sum(np.sqrt(p * q)))
    return math.sqrt(max(0.0, 1.0 - bc))


def distance(a: Descriptor, b: Descriptor, params: AppearanceParams) -> float:
    """Weighted Bhattacharyya distance over the parts both descriptors have; NaN when they
    share none (appearance unknown: never read as a match)."""
    total = weight = 0.0
    (au, al), (bu, bl) = a.roots, b.roots
    for ra, rb, w in ((au, bu, params.upper_weight), (al, bl, 1.0 - params.upper_weight)):
        if ra is not None and rb is not None:
            total += w * math.sqrt(max(0.0, 1.0 - float(np.dot(ra, rb))))
            weight += w
    return total / weight if weight > 0 else math.nan


class AppearanceModel:
    """A track's appearance: an exponentially weighted mean of its descriptors per part.

    A new descriptor at time t enters with weight α = 1 − exp(−Δt/memory) (Δt since the
    previous one, at most ``memory``), and at least 1/(n + 1) after n views, so the first
    views are averaged rather than the first one dominating.
    """

    def __init__(self, params: AppearanceParams) -> None:
        self.params = params
        self.upper: np.ndarray | None = None
        self.lower: np.ndarray | None = None
        self.samples = 0  # descriptors that had at least one part
        self._n = [0, 0]
        self._t = [-math.inf, -math.inf]
        self._descriptor: Descriptor | None = None

    @property
    def descriptor(self) -> Descriptor:
        """The model's mean as a descriptor."""
        if self._descriptor is None:
            self._descriptor = Descriptor(upper=self.upper, lower=self.lower)
        return self._descriptor

    def update(self, t: float, d: Descriptor | None) -> None:
        """Fold in the descriptor seen at time t [s] (None or empty: nothing happens)."""
        if d is None or d.empty:
            return
        self.samples += 1
        self._descriptor = None
        for i, new in enumerate((d.upper, d.lower)):
            if new is None:
                continue
            old = self.upper if i == 0 else self.lower
            if old is None:
                mixed = new.copy()
            else:
                dt = min(max(t - self._t[i], 0.0), self.params.memory)
                alpha = max(1.0 - math.exp(-dt / self.params.memory), 1.0 / (self._n[i] + 1))
                mixed = (1.0 - alpha) * old + alpha * new
            self._n[i] += 1
            self._t[i] = t
            if i == 0:
                self.upper = mixed
            else:
                self.lower = mixed

    def distance(self, d: Descriptor | None) -> float:
        """Distance from the model to a descriptor; NaN if either is unknown."""
        if d is None or self.samples == 0:
            return math.nan
        return distance(self.descriptor, d, self.params)

    def copy(self) -> AppearanceModel:
        out = AppearanceModel(self.params)
        out.upper = None if self.upper is None else self.upper.copy()
        out.lower = None if self.lower is None else self.lower.copy()
        out.samples, out._n, out._t = self.samples, list(self._n), list(self._t)
        return out
