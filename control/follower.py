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

With ``feedforward`` on, the target's own velocity is added to the fuzzy outputs: a static map
from e_d to v needs an error to produce speed, so against a person walking at 1 m/s it lags by
the error at which the map gives 1 m/s. The velocity comes from the people tracker's filter
where there is one (passed to :meth:`TargetFollower.update`), else from a constant-velocity
Kalman filter of the follower's own on the estimates in the odometry frame (fixed to the
ground, so the robot's own motion is not taken for the target's). Its projection on the robot's
heading is added to v; its lateral component (across the heading) over the range (at least
``feedforward_min_range``, so that a target at the robot's axle does not make ω explode) to ω;
times ``feedforward_gain`` and ``feedforward_turn_gain``; the sums stay within the fuzzy
controllers' own output spans (so catching up is as fast as without it, not faster). Behind a
person on a curve of radius R at range d, the lateral component is v·sin(d/R), so ω gets
≈ v/R: the turn rate it needs. While the target is held, the held point moves on with that
velocity.

With d_d = 0 (the paper's cases) the robot drives onto its target, and two things change. The
ω term degenerates (the range is clamped, and the filter's velocity lags a turning person's
heading by more than the chord's angle, so it turns the wrong way): set its gain to 0. And
the bearing of a target centimetres ahead swings with millimetres of lateral error, so a
faster arrival costs bearing accuracy: ``feedforward_fade`` [m] fades both terms out linearly
as |e_d| grows to it, so far from the set point the fuzzy map alone drives the approach (the
paper's capture) and the feed-forward only removes the steady lag. With the gentle
``follow_*`` maps keep it 0: a robot that falls behind a person needs the feed-forward most.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

from pydantic import Field, StrictBool, StrictFloat, model_validator
from pydantic.dataclasses import dataclass

from stereotrack.control.errors import to_robot_frame, tracking_errors
from stereotrack.control.params import PARAMS

TRACK, HOLD, SEARCH = "track", "hold", "search"


class SisoController(Protocol):
    input_range: tuple[float, float]

    def __call__(self, x: float) -> float: ...


@dataclass(frozen=True, config=PARAMS)
class FollowerParams:
    """The high-level loop's parameters (in section ``[controller]``): eq. 15–16's set points,
    what to do while the target is not seen, and the optional feed-forward of the target's
    velocity (its filter's q from the ≈ 1 m/s² that walking people accelerate with)."""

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
    feedforward: StrictBool = Field(
        False, description="add the target's velocity to the fuzzy outputs (off: the paper's law)"
    )
    feedforward_gain: StrictFloat = Field(
        1.0, ge=0, le=10, description="[-] share of the target's velocity fed forward to v"
    )
    feedforward_turn_gain: StrictFloat = Field(
        1.0, ge=0, le=10, description="[-] share of its lateral velocity over range fed to ω"
    )
    feedforward_fade: StrictFloat = Field(
        0.0, ge=0, description="[m] |e_d| at which the feed-forward has faded out (0: never)"
    )
    feedforward_accel_sigma: StrictFloat = Field(
        1.0, gt=0, description="[m/s²] how hard people accelerate (the velocity filter's q)"
    )
    feedforward_meas_sigma: StrictFloat = Field(
        0.05, gt=0, description="[m] σ of an estimate in the velocity filter"
    )
    feedforward_min_range: StrictFloat = Field(
        0.5, gt=0, description="[m] smallest range the lateral term divides by"
    )


@dataclass(frozen=True, config=PARAMS)
class SafetyParams:
    """Never drive into anyone (in section ``[controller]``). The clearance is the distance
    from the axle midpoint to the nearest obstacle point ahead within ``corridor`` of the
    robot's axis: anyone or anything the sensors see, except the person followed unless they
    are nearer than ``stop_distance`` (keeping the distance to them is the distance
    controller's job; slowing for them from ``slow_distance`` on would hold the robot back
    behind anyone it follows at 1 m, whose front is 0.75 m away). Below ``slow_distance`` the
    forward speed command is scaled down linearly, to 0 at ``stop_distance``, and never above
    the speed from which braking at ``brake_decel`` stops it by ``stop_distance``; it resumes
    as the path clears. Turning on the spot stays allowed. A forward-looking camera does not
    see behind the robot, so it never reverses faster than ``reverse_speed`` (people step out
    of its way). With the
    defaults a robot whose front is 0.18 m ahead of its axle stops with a person crossing its
    path at least a body radius (0.3 m) clear of it."""

    stop_distance: StrictFloat = Field(
        0.5, ge=0, description="[m] clearance at which the robot stops moving forward"
    )
    slow_distance: StrictFloat = Field(
        0.9, ge=0, description="[m] clearance below which it slows down"
    )
    corridor: StrictFloat = Field(
        0.3, gt=0, description="[m] half width of the path ahead that is watched"
    )
    brake_decel: StrictFloat = Field(
        1.5, gt=0, description="[m/s²] deceleration the forward speed limit allows for"
    )
    reverse_speed: StrictFloat = Field(
        0.3, gt=0, description="[m/s] fastest reversing (nothing watches behind the robot)"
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

    def speed_limit(self, clearance: float) -> float:
        """The fastest forward speed [m/s] from which the robot still stops, braking at
        ``brake_decel``, before ``stop_distance``: √(2·a·(clearance − stop_distance))."""
        if not clearance < math.inf:  # also NaN: nothing seen
            return math.inf
        return math.sqrt(2.0 * self.brake_decel * max(0.0, clearance - self.stop_distance))


def output_span(controller: SisoController) -> tuple[float, float]:
    """(least, greatest) of a monotone controller's outputs: its values at its inputs' ends."""
    a, b = (controller(x) for x in controller.input_range)
    return min(a, b), max(a, b)


class VelocityFilter:
    """A constant-velocity Kalman filter per axis of the odometry frame, on position
    measurements: the follower's estimate of the target's velocity when no tracker gives one.
    White acceleration noise of σ_a = ``accel_sigma``, isotropic measurement noise, so both axes
    share one covariance (P00, P01, P11). A new track starts at rest with σ_v = 2 m/s."""

    def __init__(self, accel_sigma: float, meas_sigma: float) -> None:
        self.q, self.r2 = accel_sigma * accel_sigma, meas_sigma * meas_sigma
        self.reset()

    def reset(self) -> None:
        """Forget the target: the next measurement starts a new track."""
        self.on = False
        self.x = self.y = self.vx = self.vy = 0.0
        self.p00 = self.p01 = self.p11 = 0.0
        self.t = 0.0

    def update(self, t: float, zx: float, zy: float) -> tuple[float, float]:
        """Predict to t [s], correct with the measurement (zx, zy) [m]; returns (vx, vy) [m/s]."""
        if not self.on:
            self.on = True
            self.x, self.y, self.vx, self.vy = zx, zy, 0.0, 0.0
            self.p00, self.p01, self.p11 = self.r2, 0.0, 4.0
            self.t = t
            return 0.0, 0.0
        dt = t - self.t
        if dt > 0.0:
            q = self.q
            self.x += self.vx * dt
            self.y += self.vy * dt
            dt2 = dt * dt
            self.p00 += 2.0 * dt * self.p01 + dt2 * self.p11 + 0.25 * q * dt2 * dt2
            self.p01 += dt * self.p11 + 0.5 * q * dt2 * dt
            self.p11 += q * dt2
            self.t = t
        inv = 1.0 / (self.p00 + self.r2)
        k0, k1 = self.p00 * inv, self.p01 * inv
        ix, iy = zx - self.x, zy - self.y
        self.x += k0 * ix
        self.y += k0 * iy
        self.vx += k1 * ix
        self.vy += k1 * iy
        self.p11 -= k1 * self.p01
        self.p01 *= 1.0 - k0
        self.p00 *= 1.0 - k0
        return self.vx, self.vy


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
        self.feedforward = params.feedforward
        self._ff_gain, self._ff_min_range = params.feedforward_gain, params.feedforward_min_range
        self._ff_turn_gain, self._ff_fade = params.feedforward_turn_gain, params.feedforward_fade
        self._velocity = VelocityFilter(
            params.feedforward_accel_sigma, params.feedforward_meas_sigma
        )
        self._held_v = (0.0, 0.0)  # the target's velocity when last seen, odometry frame [m/s]
        if self.feedforward:  # the sum stays within what each controller commands at its ends
            self._v_span = output_span(distance)
            self._omega_span = output_span(angle)

    def update(
        self,
        t: float,
        x: float,
        y: float,
        valid: bool,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        clearance: float = math.inf,
        velocity: tuple[float, float] | None = None,
    ) -> tuple[float, float]:
        """A new perception result at time t [s]: the target at (x, y) in the robot frame [m]
        (ignored unless ``valid``); ``pose`` is the robot's odometry pose (x, y, θ);
        ``clearance`` [m] the free distance ahead (see :class:`SafetyParams`); ``velocity`` the
        target's ground velocity (vx, vy) [m/s] in the robot frame's axes from a tracker (None:
        the follower's own filter, if feed-forward is on). Returns (v_ref [m/s], ω_ref
        [rad/s]); ``mode``, ``e_d`` and ``e_phi`` tell what was done (NaN while searching)."""
        ox, oy, oth = pose
        if valid and math.isfinite(x) and math.isfinite(y):
            self.mode = TRACK
            c, s = math.cos(oth), math.sin(oth)
            self._held = (ox + c * x - s * y, oy + s * x + c * y)
            if self.feedforward:
                if t - self._last_seen > self.hold_time:  # a new sighting after a search
                    self._velocity.reset()
                if velocity is not None and math.isfinite(velocity[0] + velocity[1]):
                    vx, vy = c * velocity[0] - s * velocity[1], s * velocity[0] + c * velocity[1]
                else:
                    vx, vy = self._velocity.update(t, *self._held)
                self._held_v = (vx, vy)
            self._last_seen = t
            self._steer(x, y)
            self._remember(t, (ox, oy))
            if self.feedforward:
                self._feed_forward(x, y, oth)
        elif t - self._last_seen <= self.hold_time:
            self.mode = HOLD
            hx, hy = self._held
            if self.feedforward:  # the held point walks on at the target's last velocity
                age = t - self._last_seen
                hx, hy = hx + self._held_v[0] * age, hy + self._held_v[1] * age
            hx, hy = to_robot_frame(hx, hy, ox, oy, oth)
            self._steer(hx, hy)
            if self.feedforward:
                self._feed_forward(hx, hy, oth)
        else:
            self.mode = SEARCH
            self.e_d = self.e_phi = math.nan
            self.v_ref = 0.0
            self.omega_ref = self._turn * self.search_rate
        if self.safety is not None:
            if self.v_ref > 0.0:
                v = self.v_ref * self.safety.speed_factor(clearance)
                self.v_ref = min(v, self.safety.speed_limit(clearance))
            else:
                self.v_ref = max(self.v_ref, -self.safety.reverse_speed)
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

    def _feed_forward(self, x: float, y: float, oth: float) -> None:
        """Add the target's velocity (odometry frame) to the fuzzy outputs for a target at
        (x, y) (robot frame): along the heading to v, across it over the range to ω (REP-103:
        positive CCW)."""
        c, s = math.cos(oth), math.sin(oth)
        vx, vy = self._held_v
        vxr, vyr = c * vx + s * vy, -s * vx + c * vy
        rng = max(math.hypot(x, y), self._ff_min_range)
        g, gw = self._ff_gain, self._ff_turn_gain
        if self._ff_fade > 0.0:
            share = max(0.0, 1.0 - abs(self.e_d) / self._ff_fade)
            g, gw = g * share, gw * share
        lo, hi = self._v_span
        self.v_ref = min(max(self.v_ref + g * vxr, lo), hi)
        lo, hi = self._omega_span
        self.omega_ref = min(max(self.omega_ref + gw * vyr / rng, lo), hi)

    def _steer(self, x: float, y: float) -> None:
        self.e_d, self.e_phi = tracking_errors(x, y, self.d_d, self.phi_d)
        self._last_e_phi = self.e_phi
        self.v_ref, self.omega_ref = self.distance(self.e_d), self.angle(self.e_phi)
