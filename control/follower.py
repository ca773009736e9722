"""The high-level loop: perceived target → (v_ref, ω_ref), eq. 15–18, plus what the paper leaves
out — what to do while the target is not seen.

With a valid estimate the two fuzzy controllers act on e_d and e_φ (eq. 17–18). Without one, the
last estimate is held for ``hold_time`` seconds (a short dropout should not stop the robot): it
is kept where it was seen in the odometry frame, so the errors follow the robot's own motion and
it approaches the last seen position instead of repeating a stale command. After that the robot
stands and turns at ``search_rate`` rad/s toward where the target went: the side toward which
it was moving across the view during the last second it was seen (a person who walks out of
view to the left is found by turning left), or, if it was not moving across, the side of its
last bearing. Nothing non-finite ever leaves this object.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

from pydantic import Field, StrictFloat, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.control.params import PARAMS

TRACK, HOLD, SEARCH = "track", "hold", "search"


class SisoController(Protocol):
    def __call__(self, x: float) -> float: ...


@dataclass(frozen=True, config=PARAMS)
class FollowerParams:
    """The high-level loop's parameters (in section ``[controller]``): eq. 15–16's set points
    and what to do while the target is not seen."""

    d_d: StrictFloat = Field(0.0, ge=0, description="[m] desired distance (eq. 15)")
    phi_d: StrictFloat = Field(
        0.0, ge=-math.pi, le=math.pi, description="[rad] desired bearing, positive right"
    )
    hold_time: StrictFloat = Field(
        0.5, ge=0, description="[s] how long the last estimate keeps being used when lost"
    )
    search_rate: StrictFloat = Field(
        1.0, ge=0, description="[rad/s] |ω| of the search turn toward where the target went"
    )


@dataclass(frozen=True, config=PARAMS)
class SafetyParams:
    """Never drive into anyone (in section ``[controller]``). The clearance is the distance
    from the axle midpoint to the nearest obstacle point ahead within ``corridor`` of the
    robot's axis: anyone or anything the sensors see, except the person followed unless they
    are nearer than ``stop_distance`` (keeping the distance to them is the distance
    controller's job). Below ``slow_distance`` the forward speed command is scaled down
    linearly, to 0 at ``stop_distance``, and it resumes as the path clears. Turning on the
    spot stays allowed. With the defaults a robot whose front is 0.18 m ahead of its axle
    stops with a person crossing its path at least a body radius (0.3 m) clear of it."""

    stop_distance: StrictFloat = Field(
        0.5, ge=0, description="[m] clearance at which the robot stops moving forward"
    )
    slow_distance: StrictFloat = Field(
        0.9, ge=0, description="[m] clearance below which it slows down"
    )
    corridor: StrictFloat = Field(
        0.3, gt=0, description="[m] half width of the path ahead that is watched"
    )

    @model_validator(mode="after")
    def _ordered(self) -> SafetyParams:
        if self.slow_distance < self.stop_distance:
            raise ValueError(
                f"slow_distance: {self.slow_distance} m is below stop_distance "
                f"{self.stop_distance} m"
            )
        return self

    def speed_factor(self, clearance: float) -> float:
        """The share of a forward speed command kept at ``clearance`` [m] (0…1)."""
        if not clearance < self.slow_distance:  # also inf and NaN (nothing seen)
            return 1.0
        if clearance <= self.stop_distance:
            return 0.0
        return (clearance - self.stop_distance) / (self.slow_distance - self.stop_distance)


class TargetFollower:
    """Eq. 15–18 with a hold-then-search policy for lost targets, and a safety stop.

    Args:
        distance: FLC_distance (e_d [m] → v [m/s]); angle: FLC_angle (e_φ [rad] → ω [rad/s]).
        params: set points, hold time and search rate.
        safety: when to slow down and stop for an obstacle ahead (None: never).
    """

    def __init__(
        self,
        distance: SisoController,
        angle: SisoController,
        params: FollowerParams,
        safety: SafetyParams | None = None,
    ) -> None:
        self.distance, self.angle = distance, angle
        self.params, self.safety = params, safety
        self.d_d, self.phi_d = params.d_d, params.phi_d
        self.hold_time, self.search_rate = params.hold_time, params.search_rate
        self.mode = SEARCH
        self.e_d = self.e_phi = math.nan
        self.v_ref = self.omega_ref = 0.0
        self._last_seen = -math.inf
        self._last_e_phi = 0.0
        self._held = (0.0, 0.0)  # last seen target, odometry frame [m]
        self._history: deque = deque()  # (t, x, y) seen in the last second, odometry frame
        self._turn = -1.0  # search direction: +1 CCW, −1 CW

    def update(
        self,
        t: float,
        x: float,
        y: float,
        valid: bool,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        clearance: float = math.inf,
    ) -> tuple[float, float]:
        """A new perception result at time t [s]: the target at (x, y) in the robot frame [m]
        (ignored unless ``valid``); ``pose`` is the robot's odometry pose (x, y, θ);
        ``clearance`` [m] the free distance ahead (see :class:`SafetyParams`). Returns
        (v_ref [m/s], ω_ref [rad/s]); ``mode``, ``e_d`` and ``e_phi`` tell what was done
        (e_d/e_phi NaN while searching)."""
        ox, oy, oth = pose
        if valid and math.isfinite(x) and math.isfinite(y):
            self.mode = TRACK
            self._last_seen = t
            c, s = math.cos(oth), math.sin(oth)
            self._held = (ox + c * x - s * y, oy + s * x + c * y)
            self._steer(x, y)
            self._remember(t, (ox, oy))
        elif t - self._last_seen <= self.hold_time:
            self.mode = HOLD
            self._steer(*to_robot_frame(*self._held, ox, oy, oth))
        else:
            self.mode = SEARCH
            self.e_d = self.e_phi = math.nan
            self.v_ref = 0.0
            self.omega_ref = self._turn * self.search_rate
        if self.safety is not None and self.v_ref > 0.0:
            self.v_ref *= self.safety.speed_factor(clearance)
        return self.v_ref, self.omega_ref

    def _remember(self, t: float, robot_xy: tuple[float, float]) -> None:
        """Track the last second of sightings and decide now which way a search would turn."""
        history = self._history
        history.append((t, *self._held))
        while history[0][0] < t - 1.0:
            history.popleft()
        _, x0, y0 = history[0]
        hx, hy = self._held
        rx, ry = hx - robot_xy[0], hy - robot_xy[1]
        # (target − robot) × (target motion): > 0 when it moves counter-clockwise around us
        cross = rx * (hy - y0) - ry * (hx - x0)
        if math.hypot(hx - x0, hy - y0) > 0.1:
            self._turn = 1.0 if cross > 0 else -1.0
        else:  # Table 1's sign: a target last seen to the right (e_φ > 0): turn clockwise
            self._turn = -1.0 if self._last_e_phi >= 0 else 1.0

    def _steer(self, x: float, y: float) -> None:
        self.e_d, self.e_phi = tracking_errors(x, y, self.d_d, self.phi_d)
        self._last_e_phi = self.e_phi
        self.v_ref, self.omega_ref = self.distance(self.e_d), self.angle(self.e_phi)
