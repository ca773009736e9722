"""Scene faults seen by analytic perception: the camera's field of view and occluders crossing
the line of sight.

Each is a wrapper around a perception stage — a callable ``(x, y) -> (est_x, est_y, valid)``
taking the target's true position in the robot frame (REP-103: x forward, y left) [m], like
:class:`~.model.IdealPerception` and :class:`~.model.NoisyPerception`. A wrapper always calls
the perception it wraps (so a noisy stage draws the same random numbers whether or not the
target is hidden) and replaces the result with :data:`~.noise.NO_ESTIMATE` when the scene hides
the target. The rendered (PyBullet) world needs neither: its camera has a field of view and its
crossing box is drawn in the images; :class:`CrossingSchedule` is the geometry both share.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pydantic import Field, StrictFloat, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS
from stereotrack.perception.stage import NO_ESTIMATE, Est, PerceptionStage

CROSSING_MARGIN = 1.0
"""[m] how far beyond its half width from the line of sight a crossing box enters and leaves."""


class FieldOfView:
    """The target is seen only within the camera's horizontal field of view.

    The model world's camera sits at the axle midpoint looking along the robot's x axis, so the
    target's bearing is atan2(y, x); the estimate is invalid when |bearing| > hfov/2 or the
    target is not in front of the camera (x ≤ 0: behind it, or at it). The vertical field of
    view is not checked (the target is a point on the floor plane).

    Args:
        perception: the stage to wrap. hfov: horizontal field of view [rad], 0 < hfov < π.
    """

    name = "field_of_view"

    def __init__(self, perception: PerceptionStage, hfov: float) -> None:
        if not 0 < hfov < math.pi:
            raise ValueError(f"hfov must be in (0, π) rad, got {hfov!r}")
        self.perception, self.hfov = perception, float(hfov)
        self._half = 0.5 * self.hfov

    def visible(self, x: float, y: float) -> bool:
        """Whether a target at (x, y) [m] (robot frame) is inside the field of view."""
        return x > 0.0 and abs(math.atan2(y, x)) <= self._half

    def __call__(self, x: float, y: float) -> Est:
        est = self.perception(x, y)
        return est if self.visible(x, y) else NO_ESTIMATE


@dataclass(frozen=True, config=PARAMS)
class CrossingSchedule:
    """When a crossing box is where (the timing of section ``[scene.crossing]``).

    Crossing k (k = 0, 1, …) is centred on the line of sight at t_k = first + k·period; the
    box centre's signed offset from the line, along the line's left normal, is
    s(t) = speed·(t − t_k): it comes from the camera's right (s < 0) and leaves to its left.
    It is on stage while |s| ≤ width/2 + :data:`CROSSING_MARGIN`. A point target behind it is
    occluded exactly while |s| ≤ width/2, i.e. |t − t_k| ≤ width/(2·speed). Crossings must
    not overlap: period ≥ (width + 2·margin)/speed. ``period = 0`` switches them off.
    """

    period: StrictFloat = Field(0.0, ge=0, description="[s] between crossings; 0 = off")
    first: StrictFloat = Field(5.0, ge=0, description="[s] the first crossing's centre time")
    width: StrictFloat = Field(0.5, gt=0, le=5.0, description="[m] box extent along its motion")
    speed: StrictFloat = Field(1.0, gt=0, le=20.0, description="[m/s]")

    @model_validator(mode="after")
    def _no_overlap(self) -> CrossingSchedule:
        need = (self.width + 2.0 * CROSSING_MARGIN) / self.speed
        if self.period > 0 and self.period < need * (1 - 1e-9):
            raise ValueError(
                f"period: {self.period} s is shorter than one crossing ((width + "
                f"{2 * CROSSING_MARGIN:g} m)/speed = {need:.3g} s): crossings would overlap"
            )
        return self

    @property
    def enabled(self) -> bool:
        return self.period > 0

    def centre_time(self, t: float) -> float:
        """t_k of the crossing nearest to time t [s]."""
        k = max(0, round((t - self.first) / self.period))
        return self.first + k * self.period

    def offset(self, t: float) -> float | None:
        """The box centre's signed offset s [m] from the line of sight at time t, or None when
        the box is off stage (always, when crossings are off)."""
        if self.period == 0:
            return None
        s = self.speed * (t - self.centre_time(t))
        return s if abs(s) <= 0.5 * self.width + CROSSING_MARGIN else None

    def occluded(self, t: float) -> bool:
        """Whether the box covers the line of sight at time t [s]."""
        if self.period == 0:
            return False
        return abs(t - self.centre_time(t)) <= 0.5 * self.width / self.speed

    def intervals(self, t_end: float) -> list[tuple[float, float]]:
        """The occlusion intervals [t_k − w/(2v), t_k + w/(2v)] that start before ``t_end``."""
        if self.period == 0:
            return []
        half = 0.5 * self.width / self.speed
        out, k = [], 0
        while self.first + k * self.period - half < t_end:
            tk = self.first + k * self.period
            out.append((tk - half, tk + half))
            k += 1
        return out


class CrossingOcclusion:
    """Analytic perception blanked while the crossing box covers the line of sight.

    The box is placed relative to the current camera and target positions, so whether it
    covers the line depends on time alone (:meth:`CrossingSchedule.occluded`).

    Args:
        perception: the stage to wrap. schedule: the crossing's timing and size.
        clock: returns the current simulated time [s] (the world's clock).
    """

    name = "crossing_occlusion"

    def __init__(
        self, perception: PerceptionStage, schedule: CrossingSchedule, clock: Callable[[], float]
    ) -> None:
        self.perception, self.schedule, self.clock = perception, schedule, clock

    def __call__(self, x: float, y: float) -> Est:
        est = self.perception(x, y)
        return NO_ESTIMATE if self.schedule.occluded(self.clock()) else est
