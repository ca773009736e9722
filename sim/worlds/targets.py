"""Target (human) paths in the world frame: the paper's circle and rectangle, and a general
polyline with pauses.

Every path maps time t [s] (a float or a numpy array) to a position (x, y) [m] and a walking
direction [rad, CCW from world +x]; a path is periodic where it loops.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike


class CirclePath:
    """Eq. 21 with a settable phase rate: p(t) = c + R·[cos(φ₀ + ωₜt), sin(φ₀ + ωₜt)].

    The paper prints x = 1 + 3cos t, y = 1 + 3sin t (phase rate 1 rad/s, i.e. 3 m/s on a 3 m
    radius) but states the target walks at 1 m/s; the default phase rate is therefore 1/3 rad/s
    (1 m/s). A negative phase rate walks clockwise.
    """

    def __init__(
        self,
        center: Sequence[float] = (1.0, 1.0),
        radius: float = 3.0,
        phase_rate: float = 1.0 / 3.0,
        phase0: float = 0.0,
    ) -> None:
        self.cx, self.cy = float(center[0]), float(center[1])
        self.radius, self.phase_rate, self.phase0 = float(radius), float(phase_rate), float(phase0)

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


class PolylinePath:
    """Walk through waypoints at a constant speed, pausing at waypoints, optionally looping.

    Args:
        waypoints: (x, y) [m] points, at least two; the walk starts at the first.
        speed: walking speed [m/s] > 0.
        pauses: dwell time [s] at each waypoint (same length as waypoints; the first entry is
            a wait before setting off), or None for no pauses.
        loop: after the last waypoint walk back to the first and start over; otherwise stop
            (and stand) at the last waypoint.

    The path is tabulated as time knots with repeated positions for pauses, so a position is a
    linear interpolation in time.
    """

    def __init__(
        self,
        waypoints: Sequence[Sequence[float]],
        speed: float = 1.0,
        pauses: Sequence[float] | None = None,
        loop: bool = True,
    ) -> None:
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError("target.waypoints: need at least two [x, y] points")
        if not speed > 0:
            raise ValueError(f"target.speed: must be positive, got {speed!r}")
        pauses = [0.0] * len(pts) if pauses is None else [float(p) for p in pauses]
        if len(pauses) != len(pts) or any(p < 0 for p in pauses):
            raise ValueError("target.pauses: need one non-negative dwell time per waypoint")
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
        self.speed, self.loop = float(speed), bool(loop)
        self._t, self._x, self._y, self._h = times, xs, ys, headings
        self._ta = np.asarray(times)
        self._xa, self._ya = np.asarray(xs), np.asarray(ys)
        self.period = times[-1]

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


def rectangle_path(
    corner: Sequence[float] = (0.0, 0.0),
    width: float = 4.0,
    height: float = 3.0,
    speed: float = 1.0,
    clockwise: bool = False,
) -> PolylinePath:
    """The paper's second case: a rectangle walked from ``corner`` at ``speed`` [m/s], looping.

    Counter-clockwise by default: along +x for ``width`` [m], then +y for ``height`` [m], and back.

    The paper gives only the start (0, 0) and the speed (its Fig. 8 is lost). The default
    4 m × 3 m is chosen to span about the same area as the circle case (6 m across) and to give
    3–4 s of straight walking per side at 1 m/s — several times the closed loop's settling
    time — so that each 90° corner is a transient of its own that the metrics can see.
    """
    x0, y0 = float(corner[0]), float(corner[1])
    pts = [(x0, y0), (x0 + width, y0), (x0 + width, y0 + height), (x0, y0 + height)]
    if clockwise:
        pts = [pts[0], *pts[:0:-1]]
    return PolylinePath(pts, speed=speed, loop=True)


def raised_cosine_plateau(t: ArrayLike, start: float, duration: float, ramp: float) -> np.ndarray:
    """h(t) of a sidestep: 0 before ``start``; a raised-cosine ramp h = (1 − cos(π·s/ramp))/2
    up to 1 over ``ramp`` [s] (s = t − start); 1 until ``start + duration − ramp``; the mirror
    ramp down to 0 at ``start + duration``; 0 after. Continuous with a continuous first
    derivative (peak slope π/(2·ramp)); needs 0 < 2·ramp ≤ duration."""
    s = np.asarray(t, dtype=float) - start
    up = np.clip(s / ramp, 0.0, 1.0)
    down = np.clip((duration - s) / ramp, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * np.minimum(up, down)))


class Sidestep:
    """A path with a lateral excursion: the walker darts ``offset`` [m] sideways and back.

    p(t) = base(t) + offset·h(t)·n, with h from :func:`raised_cosine_plateau` and n the unit
    left normal (−sin ψ₀, cos ψ₀) of the base path's walking direction ψ₀ at ``start``; n is
    held fixed for the whole excursion so that a corner walked meanwhile causes no jump. A
    positive offset steps to the walker's left. The walking direction (``heading``, where the
    person faces) stays the base path's: a sidestep, not a turn. Outside
    [start, start + duration] the path is the base path exactly.

    Args:
        base: any path (position/positions/heading). start [s], duration [s] > 0,
            ramp [s] with 0 < 2·ramp ≤ duration, offset [m].
    """

    def __init__(self, base, start: float, offset: float, duration: float, ramp: float) -> None:
        if not (duration > 0 and 0 < 2.0 * ramp <= duration * (1 + 1e-9)):
            raise ValueError(
                f"sidestep: need duration > 0 and 0 < ramp <= duration/2, got duration "
                f"{duration!r}, ramp {ramp!r}"
            )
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
