"""Target (human) paths in the world frame: the paper's circle and rectangle, and a general
polyline with pauses.

Every path maps time t [s] (a float or a numpy array) to a position (x, y) [m] and a walking
direction [rad, CCW from world +x]; a path is periodic where it loops.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, StrictBool, StrictFloat, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.sim.params import PARAMS

Point = tuple[StrictFloat, StrictFloat]
"""[x, y] [m]."""


@dataclass(frozen=True, config=PARAMS)
class CirclePath:
    """Eq. 21 with a settable phase rate: p(t) = c + R·[cos(φ₀ + ωₜt), sin(φ₀ + ωₜt)].

    The paper prints x = 1 + 3cos t, y = 1 + 3sin t (phase rate 1 rad/s, i.e. 3 m/s on a 3 m
    radius) but states the target walks at 1 m/s; the default phase rate is therefore 1/3 rad/s
    (1 m/s). A negative phase rate walks clockwise.
    """

    path: Literal["circle"] = Field("circle", kw_only=True, description="[-] the path type")
    center: Point = Field((1.0, 1.0), description="[m] world frame")
    radius: StrictFloat = Field(3.0, gt=0, description="[m]")
    phase_rate: StrictFloat = Field(1.0 / 3.0, description="[rad/s] ω_t; negative: clockwise")
    phase0: StrictFloat = Field(0.0, description="[rad] φ₀")

    def __post_init__(self) -> None:
        object.__setattr__(self, "cx", float(self.center[0]))
        object.__setattr__(self, "cy", float(self.center[1]))

    @property
    def speed(self) -> float:
        """Walking speed [m/s]."""
        return abs(self.radius * self.phase_rate)

    def position(self, t: float) -> tuple[float, float]:
        """Position [m] at time t [s] (scalar fast path)."""
        a = self.phase0 + self.phase_rate * t
        return self.cx + self.radius * math.cos(a), self.cy + self.radius * math.sin(a)

    def positions(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] at an array of times [s]."""
        a = self.phase0 + self.phase_rate * np.asarray(t, dtype=float)
        return self.cx + self.radius * np.cos(a), self.cy + self.radius * np.sin(a)

    def heading(self, t: float) -> float:
        """Walking direction [rad] at time t: the tangent, CCW for a positive phase rate."""
        a = self.phase0 + self.phase_rate * t
        return a + math.copysign(math.pi / 2.0, self.phase_rate)


@dataclass(frozen=True, config=PARAMS)
class PolylinePath:
    """Walk through waypoints at a constant speed, pausing at waypoints, optionally looping.

    ``pauses`` holds the dwell time [s] at each waypoint (one per waypoint; the first entry is
    a wait before setting off), or None for no pauses. ``speeds`` gives each segment its own
    speed; with ``accel`` the walker changes speed at that rate (people manage about
    1 m/s²), starting from rest, slowing down ahead of a pause or a slower segment and
    speeding up after it, instead of jumping between speeds. With ``loop`` the walker goes back to
    the first waypoint after the last and starts over; otherwise it stops (and stands) at the
    last one. The path is tabulated as time knots with repeated positions for pauses, so a
    position is a linear interpolation in time.
    """

    path: Literal["polyline"] = Field("polyline", kw_only=True, description="[-] the path type")
    waypoints: list[Point] = Field(min_length=2, description="[m] [x, y] points, world frame")
    speed: StrictFloat = Field(1.0, gt=0, description="[m/s] walking speed")
    pauses: list[Annotated[StrictFloat, Field(ge=0)]] | None = Field(
        None, description="[s] dwell time per waypoint"
    )
    loop: StrictBool = False
    speeds: list[Annotated[StrictFloat, Field(gt=0, le=5)]] | None = Field(
        None, description="[m/s] walking speed per segment (unset: speed on every one)"
    )
    accel: StrictFloat | None = Field(
        None, gt=0, le=10, description="[m/s²] the walker's acceleration (unset: instant)"
    )

    @model_validator(mode="after")
    def _pause_count(self) -> PolylinePath:
        if self.pauses is not None and len(self.pauses) != len(self.waypoints):
            raise ValueError(
                f"pauses: {len(self.pauses)} entries for {len(self.waypoints)} waypoints"
            )
        self._check_speeds()
        pts = np.asarray(self.waypoints, dtype=float)
        length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
        if self.loop and length == 0.0 and not any(self.pauses or ()):
            raise ValueError("waypoints: a looping path needs two different points or a pause")
        return self

    def _check_speeds(self) -> None:
        segments = len(self.waypoints) - (0 if self.loop else 1)
        if self.speeds is not None and len(self.speeds) != segments:
            raise ValueError(
                f"speeds: {len(self.speeds)} entries for {segments} segments "
                f"({len(self.waypoints)} waypoints{', looping' if self.loop else ''})"
            )

    def __post_init__(self) -> None:
        self._check_speeds()  # before the tables are built from them
        waypoints, speed, pauses, loop = self.waypoints, self.speed, self.pauses, self.loop
        pts = np.asarray(waypoints, dtype=float)
        pauses = [0.0] * len(pts) if pauses is None else [float(p) for p in pauses]
        route = np.vstack([pts, pts[:1]]) if loop else pts
        dwell = [*pauses, 0.0] if loop else pauses
        times, xs, ys, headings = [0.0], [route[0, 0]], [route[0, 1]], []
        seg = np.diff(route, axis=0)
        first_heading = math.atan2(seg[0, 1], seg[0, 0])
        for i, (dx, dy) in enumerate(seg):
            heading = math.atan2(dy, dx)
            if dwell[i] > 0:
                times.append(times[-1] + dwell[i])
                xs.append(route[i, 0])
                ys.append(route[i, 1])
                headings.append(headings[-1] if headings else first_heading)
            times.append(times[-1] + math.hypot(dx, dy) / speed)
            xs.append(route[i + 1, 0])
            ys.append(route[i + 1, 1])
            headings.append(heading)
        if self.speeds is not None or self.accel is not None:
            times, xs, ys, headings = _paced(route, self.speeds or [speed] * len(seg), dwell,
                                             self.accel, loop)  # fmt: skip
        tables = {
            "_t": times, "_x": xs, "_y": ys, "_h": headings, "_ta": np.asarray(times),
            "_xa": np.asarray(xs), "_ya": np.asarray(ys), "period": times[-1],
        }  # fmt: skip
        for name, value in tables.items():  # derived tables of a frozen dataclass
            object.__setattr__(self, name, value)

    def _local(self, t: float) -> float:
        if self.loop:
            return t % self.period
        return min(max(t, 0.0), self.period)

    def position(self, t: float) -> tuple[float, float]:
        """Position [m] at time t [s] (scalar fast path)."""
        t = self._local(t)
        i = min(bisect_right(self._t, t), len(self._t) - 1)
        t0, t1 = self._t[i - 1], self._t[i]
        s = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return (
            self._x[i - 1] + s * (self._x[i] - self._x[i - 1]),
            self._y[i - 1] + s * (self._y[i] - self._y[i - 1]),
        )

    def positions(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] at an array of times [s]: elementwise bit for bit what
        :meth:`position` gives (same knot search, same interpolation formula), so a batched
        simulation reproduces a single run exactly."""
        t = np.asarray(t, dtype=float)
        t = t % self.period if self.loop else np.minimum(np.maximum(t, 0.0), self.period)
        ta = self._ta
        i = np.minimum(np.searchsorted(ta, t, side="right"), len(ta) - 1)
        t0, t1 = ta[i - 1], ta[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(t1 > t0, (t - t0) / (t1 - t0), 1.0)
        xa, ya = self._xa, self._ya
        return xa[i - 1] + s * (xa[i] - xa[i - 1]), ya[i - 1] + s * (ya[i] - ya[i - 1])

    def heading(self, t: float) -> float:
        """Walking direction [rad] at time t (during a pause: of the segment just walked)."""
        t = self._local(t)
        i = min(bisect_right(self._t, t), len(self._t) - 1)
        return self._h[i - 1]


PACE_STEP = 0.01
"""[m] arc-length step of a paced walk's table (its knots, linear in time between them)."""
CORNER_RADIUS = 0.5
"""[m] the radius a person rounds a corner on: with an acceleration limit a, a corner that
turns by θ is passed at no more than √(a·ρ/sin(θ/2)) (0.84 m/s for 90° at 1 m/s²; people slow
down for a sharp turn rather than swing round it at full pace)."""


def _paced(
    route: np.ndarray, speeds: list[float], dwell: list[float], accel: float | None, loop: bool
):
    """Time knots (t, x, y, heading) of a walk along ``route`` at per-segment ``speeds`` with
    pauses ``dwell`` (before each segment's start): the fastest speed profile within each
    segment's speed and ±``accel`` (none: instant changes), at rest at every pause, slowed for
    corners (:data:`CORNER_RADIUS`) — the forward pass caps accelerating, the backward pass
    braking. An open walk starts and ends at rest; a loop without a pause at its first
    waypoint is periodic (the lap's end speed is its start's, the corner there included), so
    the walker does not stop at the loop's seam."""
    seg = np.diff(route, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cells = [max(1, math.ceil(length / PACE_STEP)) for length in lengths]
    n = sum(cells)
    vmax = np.concatenate([np.full(c, v) for c, v in zip(cells, speeds, strict=True)])
    ds = np.concatenate([np.full(c, length / c) for c, length in zip(cells, lengths, strict=True)])
    # speeds at the n + 1 cell edges: 0 where the walker stands
    cap = np.minimum(np.r_[vmax, vmax[-1]], np.r_[vmax[0], vmax])
    edge = np.cumsum([0, *cells])
    periodic = loop and dwell[0] == 0
    stops = [edge[i] for i in range(1, len(cells)) if dwell[i] > 0]
    if not periodic:
        stops += [0, n]
    if accel is not None:
        corners = list(range(1, len(cells))) + ([0] if periodic else [])
        for i in corners:  # taken on CORNER_RADIUS within ±accel
            a0 = math.atan2(seg[i - 1, 1], seg[i - 1, 0])  # i = 0: the lap's last segment
            a1 = math.atan2(seg[i, 1], seg[i, 0])
            half = abs(math.remainder(a1 - a0, 2.0 * math.pi)) / 2.0
            if half > 1e-9:
                cap[edge[i]] = min(cap[edge[i]], math.sqrt(accel * CORNER_RADIUS / math.sin(half)))
        if periodic:
            cap[0] = cap[n] = min(cap[0], cap[n], vmax[0], vmax[-1])
        cap[stops] = 0.0
        for _ in range(2 if periodic else 1):  # twice round a loop: its seam's speed settles
            for i in range(1, n + 1):  # speeding up
                cap[i] = min(cap[i], math.sqrt(cap[i - 1] ** 2 + 2.0 * accel * ds[i - 1]))
            for i in range(n - 1, -1, -1):  # slowing down
                cap[i] = min(cap[i], math.sqrt(cap[i + 1] ** 2 + 2.0 * accel * ds[i]))
            if periodic:
                cap[0] = cap[n] = min(cap[0], cap[n])
        dt = 2.0 * ds / (cap[:-1] + cap[1:])  # constant acceleration within a cell
    else:
        dt = ds / vmax
    times, xs, ys, headings = [0.0], [float(route[0, 0])], [float(route[0, 1])], []
    first_heading = math.atan2(seg[0, 1], seg[0, 0])
    k = 0
    for i, c in enumerate(cells):
        heading = math.atan2(seg[i, 1], seg[i, 0])
        if dwell[i] > 0:
            times.append(times[-1] + dwell[i])
            xs.append(xs[-1])
            ys.append(ys[-1])
            headings.append(headings[-1] if headings else first_heading)
        for j in range(1, c + 1):
            f = j / c
            times.append(times[-1] + float(dt[k]))
            xs.append(float(route[i, 0] + f * seg[i, 0]))
            ys.append(float(route[i, 1] + f * seg[i, 1]))
            headings.append(heading)
            k += 1
    return times, xs, ys, headings


@dataclass(frozen=True, config=PARAMS)
class RectanglePath:
    """The paper's second case: a rectangle walked from ``corner`` at ``speed``, looping;
    counter-clockwise by default (along +x for ``width``, then +y for ``height``, and back).

    The paper gives only the start (0, 0) and the speed (its Fig. 8 is lost). The default
    4 m × 3 m is chosen to span about the same area as the circle case (6 m across) and to give
    3–4 s of straight walking per side at 1 m/s — several times the closed loop's settling
    time — so that each 90° corner is a transient of its own that the metrics can see.
    """

    path: Literal["rectangle"] = Field("rectangle", kw_only=True, description="[-] the path type")
    corner: Point = Field((0.0, 0.0), description="[m] the start, world frame")
    width: StrictFloat = Field(4.0, gt=0, description="[m] along x")
    height: StrictFloat = Field(3.0, gt=0, description="[m] along y")
    speed: StrictFloat = Field(1.0, gt=0, description="[m/s]")
    clockwise: StrictBool = False

    def __post_init__(self) -> None:
        x0, y0 = float(self.corner[0]), float(self.corner[1])
        pts = [(x0, y0), (x0 + self.width, y0), (x0 + self.width, y0 + self.height),
               (x0, y0 + self.height)]  # fmt: skip
        if self.clockwise:
            pts = [pts[0], *pts[:0:-1]]
        polyline = PolylinePath(waypoints=pts, speed=self.speed, loop=True)
        object.__setattr__(self, "_polyline", polyline)
        object.__setattr__(self, "period", polyline.period)

    def position(self, t: float) -> tuple[float, float]:
        """Position [m] at time t [s]."""
        return self._polyline.position(t)

    def positions(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] at an array of times [s]."""
        return self._polyline.positions(t)

    def heading(self, t: float) -> float:
        """Walking direction [rad] at time t."""
        return self._polyline.heading(t)


PathConfig = Annotated[CirclePath | RectanglePath | PolylinePath, Field(discriminator="path")]
"""A path as a scenario gives it: told apart by its ``path`` key (``circle``, ``rectangle``,
``polyline``)."""
PATH_TAGS = ("circle", "rectangle", "polyline")


def raised_cosine_plateau(t: ArrayLike, start: float, duration: float, ramp: float) -> np.ndarray:
    """h(t) of a sidestep: 0 before ``start``; a raised-cosine ramp h = (1 − cos(π·s/ramp))/2
    up to 1 over ``ramp`` [s] (s = t − start); 1 until ``start + duration − ramp``; the mirror
    ramp down to 0 at ``start + duration``; 0 after. Continuous with a continuous first
    derivative (peak slope π/(2·ramp)); needs 0 < 2·ramp ≤ duration."""
    s = np.asarray(t, dtype=float) - start
    up = np.clip(s / ramp, 0.0, 1.0)
    down = np.clip((duration - s) / ramp, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * np.minimum(up, down)))


@dataclass(frozen=True, config=PARAMS)
class SidestepParams:
    """The human darts sideways (out of the camera's view) and comes back (section
    ``[scene.sidestep]``): a scene fault that moves the target itself, so it acts in both
    worlds (:class:`Sidestep`).

    From ``time`` the person is displaced by ``offset``·h(t) perpendicular to the walking
    direction at ``time`` (held fixed during the excursion; + = to the walker's left), where h
    rises from 0 to 1 in a raised-cosine ramp of ``ramp`` seconds, stays at 1, and falls back
    to 0 in another ``ramp`` so that it is 0 again at ``time + duration``:
    h = (1 − cos(π·s/ramp))/2 on the ramp up, s the time since ``time``. Position and velocity
    are continuous; the peak lateral speed is π·|offset|/(2·ramp). ``ramp = duration/2`` is a
    pure out-and-back bump. ``duration = 0`` or ``offset = 0`` switches it off. Whether
    perception loses the person is the camera's business.
    """

    time: StrictFloat = Field(0.0, ge=0, description="[s] start of the excursion")
    offset: StrictFloat = Field(0.0, ge=-20.0, le=20.0, description="[m] lateral, + to the left")
    duration: StrictFloat = Field(0.0, ge=0, description="[s] out, (stay) and back; 0 = off")
    ramp: StrictFloat = Field(1.0, gt=0, description="[s] each of the two raised-cosine ramps")

    @property
    def enabled(self) -> bool:
        return self.duration > 0 and self.offset != 0

    @model_validator(mode="after")
    def _ramps_fit(self) -> SidestepParams:
        if self.duration > 0 and 2.0 * self.ramp > self.duration * (1 + 1e-9):
            raise ValueError(
                f"ramp: two ramps of {self.ramp} s do not fit in duration {self.duration} s "
                "(need ramp <= duration/2)"
            )
        return self


class Sidestep:
    """A path with a lateral excursion (:class:`SidestepParams`): p(t) = base(t) + offset·h(t)·n,
    with h from :func:`raised_cosine_plateau` and n the unit left normal (−sin ψ₀, cos ψ₀) of
    the base path's walking direction ψ₀ at the start; n is held fixed for the whole excursion
    so that a corner walked meanwhile causes no jump. The walking direction (``heading``,
    where the person faces) stays the base path's: a sidestep, not a turn. Outside the
    excursion the path is the base path exactly.
    """

    def __init__(self, base, params: SidestepParams) -> None:
        if not params.enabled:
            raise ValueError("sidestep: needs duration > 0 and offset != 0")
        start, offset, duration, ramp = params.time, params.offset, params.duration, params.ramp
        self.base = base
        self.start, self.offset = float(start), float(offset)
        self.duration, self.ramp = float(duration), min(float(ramp), 0.5 * float(duration))
        psi = base.heading(self.start)
        self.nx, self.ny = -math.sin(psi), math.cos(psi)

    def lateral(self, t: ArrayLike) -> np.ndarray:
        """offset·h(t) [m]: the signed displacement along the left normal n."""
        return self.offset * raised_cosine_plateau(t, self.start, self.duration, self.ramp)

    def position(self, t: float) -> tuple[float, float]:
        """Position [m] at time t [s] (scalar fast path)."""
        x, y = self.base.position(t)
        s = t - self.start
        if s <= 0.0 or s >= self.duration:
            return x, y
        u = min(s, self.duration - s, self.ramp) / self.ramp
        d = self.offset * 0.5 * (1.0 - math.cos(math.pi * u))
        return x + d * self.nx, y + d * self.ny

    def positions(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Positions [m] at an array of times [s]."""
        t = np.asarray(t, dtype=float)
        x, y = self.base.positions(t)
        d = self.lateral(t)
        return x + d * self.nx, y + d * self.ny

    def heading(self, t: float) -> float:
        """Walking direction [rad]: the base path's."""
        return self.base.heading(t)
