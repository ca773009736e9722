"""Analytic multi-person perception for the model world: people as points → detections.

The world hands over every person's true position in the robot frame (REP-103) and an id each
frame; :class:`AnalyticPeople` turns them into the :class:`~.track.Observation` list a person
detector would give: everyone inside the camera's horizontal field of view and range, not
hidden behind someone nearer on the same bearing, seen through the stereo error model (noise on
the disparity and the image column, triangulated back, as
:class:`~stereotrack.perception.model.NoisyPerception` does) with the covariance that model
predicts. The model-world camera sits at the axle midpoint looking along the robot's x axis.

Appearance is synthetic: each person wears :class:`Clothing` (a hue, saturation and value for
the upper and the lower body); its pixels spread around those colours and are binned exactly
as image pixels are (:func:`~.appearance.hsv_histogram`), and each frame ``pixels`` of them are
drawn (multinomial counts) at that frame's brightness. A distractor wears the target's clothes
with probability ``appearance_confusion``, otherwise clothes at least ``distinct`` away from
the target's, so identity failures can be swept without rendering.

All randomness comes from the generator handed in: one child dresses people, the other spawns
each person's own noise stream when it is first seen, so hiding or adding one person does not
change the noise of the others.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass as std_dataclass

import numpy as np
from pydantic import Field, StrictBool, StrictFloat, StrictInt
from pydantic.dataclasses import dataclass

from stereotrack.perception.model import StereoErrorModel
from stereotrack.perception.params import PARAMS
from stereotrack.perception.people.appearance import (
    AppearanceParams,
    Descriptor,
    distance,
    hsv_histogram,
)
from stereotrack.perception.people.track import Observation


@functools.cache
def _nodes() -> np.ndarray:
    """Quadrature nodes of a standard normal."""
    from scipy.special import ndtri  # slow to import: on first use

    return ndtri((np.arange(12) + 0.5) / 12)


_LIGHT_STEP = 0.02  # [-] log-brightness resolution of the synthetic histograms

PersonTruth = tuple[int, float, float]
"""(id, x [m], y [m]): a person's true footprint in the robot frame."""


@dataclass(frozen=True, config=PARAMS)
class AnalyticPeopleParams:
    """Analytic person detection (section ``[noise.people]``): what is seen, its noise beyond the
    stereo error model, and how people look."""

    range_max: StrictFloat = Field(6.0, gt=0, description="[m] people farther away are not seen")
    occlusion: StrictBool = Field(True, description="[-] a nearer person hides one behind")
    body_radius: StrictFloat = Field(
        0.25, gt=0, description="[m] half the width of a person, as an occluder"
    )
    footprint_sigma: StrictFloat = Field(
        0.03, ge=0, description="[m] jitter of the footprint a detector finds on a body"
    )
    miss_p: StrictFloat = Field(
        0.0, ge=0, lt=1, description="[-] probability that a visible person is not detected"
    )
    appearance_confusion: StrictFloat = Field(
        0.0, ge=0, le=1, description="[-] probability that a distractor dresses as the target"
    )
    distinct: StrictFloat = Field(
        0.6, ge=0, lt=1, description="[-] least appearance distance of other clothes"
    )
    pixels: StrictInt = Field(300, ge=1, description="[px] pixels per body part per frame")
    hue_sigma: StrictFloat = Field(
        0.02, ge=0, description="[turns] hue spread of a garment's pixels"
    )
    sat_sigma: StrictFloat = Field(0.05, ge=0, description="[-] saturation spread of the pixels")
    value_sigma: StrictFloat = Field(0.1, ge=0, description="[-] log-value spread of the pixels")
    light_sigma: StrictFloat = Field(
        0.1, ge=0, description="[-] per-frame log-brightness change of a person (light, pose)"
    )


@std_dataclass(frozen=True)
class Clothing:
    """What a person wears: (hue [turns, 0…1), saturation [0…1], value [0…1]) of the upper
    and the lower body."""

    upper: tuple[float, float, float]
    lower: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("upper", "lower"):
            h, s, v = getattr(self, name)
            if not (math.isfinite(h) and 0 <= s <= 1 and 0 <= v <= 1):
                raise ValueError(
                    f"clothing.{name}: expected (hue, sat, value) in [0, 1], got {(h, s, v)}"
                )


class AnalyticPeople:
    """People as points → person detections (see the module docstring).

    Args:
        params: the detection model. model: the stereo error model (f, B, σ_d, σ_u).
        hfov: horizontal field of view [rad], 0 < hfov < π. rng: this stage's generator.
        target_id: the person the robot is to follow (distractors are dressed against it).
        appearance: the descriptor bins (the tracker's).
        disparity_scale, disparity_offset: a calibration error the model does not know, as
            :class:`~stereotrack.perception.model.NoisyPerception` has it: the true disparity
            is ``disparity_scale·f·B/Z + disparity_offset`` [px] while triangulation assumes
            f·B/Z (so ``noise.calib_*`` act on the people as on a single target).
    """

    name = "analytic_people"

    def __init__(
        self,
        params: AnalyticPeopleParams,
        model: StereoErrorModel,
        hfov: float,
        rng: np.random.Generator,
        target_id: int,
        appearance: AppearanceParams | None = None,
        disparity_scale: float = 1.0,
        disparity_offset: float = 0.0,
    ) -> None:
        if not 0 < hfov < math.pi:
            raise ValueError(f"hfov must be in (0, π) rad, got {hfov!r}")
        self.params, self.model, self.hfov = params, model, float(hfov)
        self.appearance = appearance or AppearanceParams()
        self._quadrature = dataclasses.replace(self.appearance, min_pixels=1)
        self.target_id = target_id
        self._clothes_rng, self._noise_rng = rng.spawn(2)
        self._people_rng: dict[int, np.random.Generator] = {}
        self._expected: dict[tuple[Clothing, float], Descriptor] = {}
        self._clothes: dict[int, Clothing] = {}
        self._fb = model.focal_px * model.baseline
        self.disparity_scale, self.disparity_offset = disparity_scale, disparity_offset
        self.last_visible: frozenset[int] = frozenset()
        self._clothes[target_id] = self._random_clothing()

    # ----------------------------------------------------------------- clothing
    def dress(self, person_id: int, clothing: Clothing) -> None:
        """Put these clothes on a person (from the next frame on)."""
        self._clothes[person_id] = clothing

    def clothing(self, person_id: int) -> Clothing:
        """A person's clothes, drawn the first time the person is asked about."""
        if person_id not in self._clothes:
            self._clothes[person_id] = self._distractor_clothing()
        return self._clothes[person_id]

    def _random_clothing(self) -> Clothing:
        rng = self._clothes_rng

        def garment(p_grey: float) -> tuple[float, float, float]:
            if rng.random() < p_grey:
                return (
                    float(rng.random()),
                    float(rng.uniform(0.0, 0.12)),
                    float(rng.uniform(0.05, 0.95)),
                )
            return (
                float(rng.random()),
                float(rng.uniform(0.35, 0.95)),
                float(rng.uniform(0.35, 0.95)),
            )

        return Clothing(garment(0.2), garment(0.5))

    def _distractor_clothing(self) -> Clothing:
        target = self._clothes[self.target_id]
        if self._clothes_rng.random() < self.params.appearance_confusion:
            return target
        ref = self.expected(target)
        best, best_d = None, -1.0
        for _ in range(100):
            c = self._random_clothing()
            d = distance(self.expected(c), ref, self.appearance)
            if d >= self.params.distinct:
                return c
            if d > best_d:
                best, best_d = c, d
        return best  # type: ignore[return-value]

    def expected(self, clothing: Clothing, light: float = 0.0) -> Descriptor:
        """The noise-free descriptor of these clothes at log-brightness ``light`` (a
        deterministic quadrature of the pixels' hue, saturation and value spread)."""
        key = (clothing, light)
        if key not in self._expected:
            p = self.params
            qh, qs, qv = (a.ravel() for a in np.meshgrid(*(_nodes(),) * 3, indexing="ij"))
            parts = []
            for h, s, v in (clothing.upper, clothing.lower):
                hues = np.mod(h + p.hue_sigma * qh, 1.0)
                sats = np.clip(s + p.sat_sigma * qs, 0.0, 1.0)
                vals = np.clip(v * math.exp(light) * np.exp(p.value_sigma * qv), 0.0, 1.0)
                parts.append(hsv_histogram(hues, sats, vals, self._quadrature))
            self._expected[key] = Descriptor(parts[0], parts[1])
        return self._expected[key]

    # ----------------------------------------------------------------- geometry
    def visible(self, people: Iterable[PersonTruth]) -> dict[int, bool]:
        """Whether each person is seen: in front of the camera, within hfov/2 of its axis and
        ``range_max``, and (with ``occlusion``) not behind a nearer person whose body covers
        its bearing (angular half width atan(body_radius/range))."""
        people = list(people)
        half, p = 0.5 * self.hfov, self.params
        geo = []
        for pid, x, y in people:
            r, b = math.hypot(x, y), math.atan2(y, x)
            geo.append((pid, r, b, x > 0 and abs(b) <= half and r <= p.range_max))
        out = {}
        for pid, r, b, seen in geo:
            if seen and p.occlusion:
                for other, r2, b2, _ in geo:
                    if other == pid or not r2 < r:
                        continue
                    gap = abs(math.remainder(b - b2, math.tau))
                    if gap < math.atan(p.body_radius / max(r2, 1e-9)):
                        seen = False
                        break
            out[pid] = seen
        return out

    # ----------------------------------------------------------------- detection
    def __call__(self, people: Iterable[PersonTruth]) -> list[Observation]:
        """This frame's detections of ``people`` ((id, x, y) true, robot frame), ordered left
        to right in the image. ``last_visible`` holds the ids that could be seen."""
        people = sorted((int(i), float(x), float(y)) for i, x, y in people)
        seen = self.visible(people)
        self.last_visible = frozenset(pid for pid, ok in seen.items() if ok)
        p = self.params
        f, sd, su = self.model.focal_px, self.model.sigma_d, self.model.sigma_u
        fs2 = p.footprint_sigma**2
        out = []
        for pid, x, y in people:
            if not seen[pid]:
                continue
            rng = self._rng(pid)
            n_d, n_u, n_x, n_y, light = rng.standard_normal(5)
            if p.miss_p > 0 and rng.random() < p.miss_p:
                continue
            desc = self._descriptor(rng, self.clothing(pid), float(light))
            disparity = (
                self.disparity_scale * self._fb / x + self.disparity_offset + sd * float(n_d)
            )
            if disparity <= 0.0:
                continue
            z = self._fb / disparity
            u = -f * y / x + su * float(n_u)
            zx = z + p.footprint_sigma * float(n_x)
            zy = -u * z / f + p.footprint_sigma * float(n_y)
            j00, j10, j11 = -z * z / self._fb, -z * zy / self._fb, -z / f
            cov = (
                j00 * j00 * sd * sd + fs2,
                j00 * j10 * sd * sd,
                (j10 * j10 * sd * sd + j11 * j11 * su * su) + fs2,
            )
            out.append((-zy / zx, Observation(zx, zy, cov, desc)))
        out.sort(key=lambda item: item[0])
        return [ob for _, ob in out]

    def _rng(self, person_id: int) -> np.random.Generator:
        """The person's own noise stream (spawned when the person is first seen)."""
        rng = self._people_rng.get(person_id)
        if rng is None:
            (rng,) = self._noise_rng.spawn(1)
            self._people_rng[person_id] = rng
        return rng

    def _descriptor(self, rng: np.random.Generator, clothing: Clothing, light: float) -> Descriptor:
        """One frame's synthetic descriptor: per part, ``pixels`` pixels drawn from the
        garment's expected histogram at this frame's brightness (multinomial counts)."""
        n = self.params.pixels
        if n < self.appearance.min_pixels:
            return Descriptor(None, None)
        level = _LIGHT_STEP * round(self.params.light_sigma * light / _LIGHT_STEP)
        ref = self.expected(clothing, level)
        return Descriptor(
            rng.multinomial(n, ref.upper) / n,  # type: ignore[arg-type]
            rng.multinomial(n, ref.lower) / n,  # type: ignore[arg-type]
        )
