"""Whether a person's stereo range can be trusted: checks that hold for any calibrated camera.

A block matcher searches a fixed disparity range. A body nearer than the range allows (its
disparity above the largest searched) is not "not found": each of its pixels gets the cost
minimum the range has — the clamped end of the range, or an aliased match of its texture —
and the median of those is a confident, far too distant range (0.76 m for a person 0.20 m
away). The checks below refuse such an estimate and say why; each needs only the disparity
map, the calibration (f, B) and the clock, nothing of the scene's colours or renderer.

* :meth:`RangeChecks.range_end` — the target's matched disparities pile up at the search
  range's largest value: part of the body lies beyond the range.
* :meth:`RangeChecks.beyond` — the probe: the target's box matched again at low resolution
  (1/``probe_scale``) over ``probe_range`` times the configured range; when much of the
  target matches beyond the configured range, what the configured range found is an alias
  (a body 0.4 m away, its true disparity 87 px, read as 32 px and 1.4 m by a 64 px search;
  the probe's median there was 88 px).
* :meth:`RangeChecks.size` — the body's image size and its range disagree: a person's width
  and height in pixels are about f·W/Z and f·H/Z, so a range that makes the outline wider or
  taller than any person is wrong (an upper bound holds even when the image border cuts the
  outline; the lower bound only for an outline the border does not cut).
* :class:`MotionGate` — the range moved faster than a person and the robot can close on each
  other, beyond the stereo noise: |ΔZ| ≤ v_max·Δt + margin + k·√(σ_Z,1² + σ_Z,2²), with
  σ_Z = Z²σ_d/(f·B) the error model's.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS

REASON_RANGE_END = "nearer than the disparity range"
REASON_TOO_LARGE = "too large for its range"
REASON_TOO_SMALL = "too small for its range"
REASON_MOTION = "range jumped"
VALIDITY_REASONS = (REASON_RANGE_END, REASON_TOO_LARGE, REASON_TOO_SMALL, REASON_MOTION)
"""The reasons these checks give (the pipelines add their own)."""


@dataclass(frozen=True, config=PARAMS)
class RangeChecks:
    """Thresholds of the range checks (section ``[stereo.validity]``, and
    ``[stereo_people.validity]`` for the people pipeline's range-end test). Why each value:

    ``range_end_margin`` 2 px: OpenCV's sub-pixel fit reports at most one pixel below the
    range's end, and a pixel whose true disparity lies beyond the range gets the clamped
    minimum there — 62.0–63.0 px with a 64 px range on every rendered body nearer than it.
    ``max_range_end_fraction`` 0.8: the fallback without the probe, for a body almost wholly
    beyond the range (67–95 % of its matches there at 0.2–0.3 m with a 64 px range). A body
    whose front only reaches past the range keeps up to 69 % of its matches there (0.7 m, a
    corner of follow_rectangle at 0.85 m) and is still measured to within 0.1 m by its part
    inside, so the share at the end alone does not tell a wrong range from a right one.
    ``blind_range_end_fraction`` 0.1 where the probe is blind (it matched less than
    ``min_probe_density`` 0.5 of the target's pixels, or is off): a body at the left border
    nearer than the range has no match in the right image at its true disparity, for the probe
    as for the search; there a body inside the range has 0–2 % of its matches at the end (0.8
    m), one beyond it 14–95 % (0.2–0.65 m), and the 21–34 % of 0.75 m are refused with them.
    ``min_width`` 0.1 m, ``max_width`` 1.2 m, ``max_height`` 2.4 m: a person seen from the side
    is about 0.25 m deep, from the front 0.35–0.55 m across the shoulders and up to about 1 m
    with arms and a bag; nobody is taller than 2.4 m. The bounds are generous (a person is
    0.45 × 1.75 m on the rendered proxy at every range), so only a range off by a large
    factor fails them. ``max_speed`` 4 m/s: a person at a brisk 2.5 m/s walking at the robot
    while it drives at them at 1.5 m/s. ``motion_margin`` 0.15 m: what the estimated centre
    may move with no motion at all (a switch of the range cue, the body offset of a turn, a
    swung arm), measured ≤ 0.1 m on the rendered proxy. ``motion_sigmas`` 4: four standard
    deviations of the two ranges' difference, so that noise alone refuses one frame in about
    16,000. ``probe_scale`` 4, ``probe_range`` 3: the probe searches up to 3× the configured
    disparities at quarter resolution (a 64 px range: 192 px, a body 0.18 m from the camera)
    for about a sixth of the cost of the configured search over the same box at full
    resolution. ``max_beyond_fraction`` 0.5: measured on the rendered proxy, a body inside the
    range has 0–14 % of its probe matches beyond it (0.75–0.9 m), one whose front reaches past
    the range while its range is still right within 0.07 m 36–52 % (0.7 m standing, 0.87 m at
    follow_rectangle's corners), and one whose range is 0.11–1 m wrong 82–100 % (0.2–0.65 m,
    the legs of issue 16's circle at 0.4–0.57 m). Half: the body's median is beyond the range.
    (The corners' deepest frames, 61–71 % and 0.02–0.09 m off, are refused with it.)
    ``motion_memory`` 1 s: a refused jump is judged against the last accepted range
    only this long; after it the next range is accepted on its own (so a wrong range accepted
    once cannot lock the right one out for more than a second).
    """

    range_end_margin: StrictFloat = Field(
        2.0, ge=0, le=16, description="[px] a disparity this near the range's end is at it"
    )
    max_range_end_fraction: StrictFloat = Field(
        0.8, gt=0, le=1, description="[-] larger share of the target's pixels at the end refused"
    )
    blind_range_end_fraction: StrictFloat = Field(
        0.1, gt=0, le=1, description="[-] the same where the probe is blind"
    )
    min_probe_density: StrictFloat = Field(
        0.5, ge=0, le=1, description="[-] the probe sees a target it matched this much of"
    )
    probe_scale: Literal[0, 2, 4, 8] = Field(
        4, description="[-] resolution 1/s of the probe beyond the range (0: no probe)"
    )
    probe_range: StrictFloat = Field(
        3.0, gt=1, le=8, description="[-] the probe searches this many times the range"
    )
    max_beyond_fraction: StrictFloat = Field(
        0.5, gt=0, le=1, description="[-] larger share of the probe's matches beyond refused"
    )
    min_width: StrictFloat = Field(
        0.1, ge=0, description="[m] narrowest person (an outline the image border does not cut)"
    )
    max_width: StrictFloat = Field(1.2, gt=0, description="[m] widest person")
    max_height: StrictFloat = Field(2.4, gt=0, description="[m] tallest visible extent")
    max_speed: StrictFloat = Field(
        4.0, gt=0, description="[m/s] fastest person and robot close on or leave each other"
    )
    motion_margin: StrictFloat = Field(
        0.15, ge=0, description="[m] the centre's jitter with no motion (cue, pose, arms)"
    )
    motion_sigmas: StrictFloat = Field(
        4.0, gt=0, description="[σ] stereo noise allowed in a range's change"
    )
    motion_memory: StrictFloat = Field(
        1.0, gt=0, description="[s] a range is judged against the last accepted one this long"
    )

    def range_end(self, disparities: np.ndarray, d_end: float, blind: bool = False) -> bool:
        """True when more than ``max_range_end_fraction`` (``blind_range_end_fraction`` when
        the probe is ``blind``) of the target's matched ``disparities`` [px] lie within
        ``range_end_margin`` of ``d_end``, one past the largest disparity searched [px]
        (``MatcherConfig.max_disparity``)."""
        d = np.asarray(disparities)
        if d.size == 0:
            return False
        at_end = np.count_nonzero(d >= d_end - 1.0 - self.range_end_margin)
        share = self.blind_range_end_fraction if blind else self.max_range_end_fraction
        return at_end > share * d.size

    def nearer_than_range(
        self, disparities: np.ndarray, probe: np.ndarray | None, n_target: int, d_end: float
    ) -> bool:
        """Both range-end tests: ``disparities`` the target's matches in the configured
        search, ``probe`` the probe's finite matches over the same ``n_target`` pixels (None:
        no probe), ``d_end`` one past the configured range's largest disparity [px]."""
        if probe is not None and self.beyond(probe, d_end):
            return True
        blind = probe is None or probe.size < self.min_probe_density * max(n_target, 1)
        return self.range_end(disparities, d_end, blind)

    def beyond(self, probe_disparities: np.ndarray, d_end: float) -> bool:
        """True when more than ``max_beyond_fraction`` of the target's probe matches [px,
        full resolution] lie at or beyond ``d_end``, one past the configured range's largest
        disparity."""
        d = np.asarray(probe_disparities)
        if d.size == 0:
            return False
        return np.count_nonzero(d >= d_end) > self.max_beyond_fraction * d.size

    def probe_disparities(self, max_disparity: int) -> tuple[int, int]:
        """The probe's search ``(min, count)`` at 1/``probe_scale`` resolution: from 0 to
        ``probe_range`` times ``max_disparity`` [px], in whole multiples of 16."""
        s = self.probe_scale
        return 0, 16 * max(1, math.ceil(self.probe_range * max_disparity / s / 16))

    def size(
        self,
        width_px: float,
        height_px: float,
        z: float,
        f: float,
        cut_sides: bool,
    ) -> str:
        """'' when an outline ``width_px`` × ``height_px`` [px] is a person's size at depth
        ``z`` [m] with focal length ``f`` [px], else the reason. ``cut_sides``: the image's
        left or right border cuts the outline (its width is then a lower bound only, and the
        narrow side is not tested)."""
        width, height = width_px * z / f, height_px * z / f
        if width > self.max_width or height > self.max_height:
            return REASON_TOO_LARGE
        if not cut_sides and width < self.min_width:
            return REASON_TOO_SMALL
        return ""


class MotionGate:
    """The plausible-motion test of :class:`RangeChecks` for one target's range over time.

    :meth:`check` compares a new range with the last accepted one (if at most
    ``motion_memory`` old); :meth:`accept` makes a range the reference. Without timestamps
    (``t`` None) nothing is tested: a frame interval cannot be assumed."""

    def __init__(self, checks: RangeChecks) -> None:
        self.checks = checks
        self._ref: tuple[float, float, float] | None = None  # (t, range, σ)

    def reset(self) -> None:
        """Forget the reference (the target was lost, or another one is followed)."""
        self._ref = None

    def check(self, t: float | None, rng: float, sigma: float) -> bool:
        """True when range ``rng`` [m] (σ ``sigma`` [m]) at time ``t`` [s] is a plausible
        move from the reference."""
        if self._ref is None or t is None or not math.isfinite(t):
            return True
        t0, r0, s0 = self._ref
        dt = t - t0
        c = self.checks
        if not 0.0 <= dt <= c.motion_memory:
            return True
        allowed = c.max_speed * dt + c.motion_margin + c.motion_sigmas * math.hypot(sigma, s0)
        return abs(rng - r0) <= allowed

    def accept(self, t: float | None, rng: float, sigma: float) -> None:
        """Make ``rng`` [m] at ``t`` [s] the reference (without a time: no reference)."""
        if t is None or not math.isfinite(t):
            self._ref = None
        else:
            self._ref = (float(t), float(rng), float(sigma))
