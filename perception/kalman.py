"""Optional Kalman filter on the target estimates: constant velocity, or a coordinated turn.

The filter runs in a frame fixed to the ground (the robot's odometry frame), where a walking
person moves smoothly; the robot's own motion would otherwise look like target motion.
``model = "cv"``: state [x, y, ẋ, ẏ] [m, m/s], white-acceleration process noise of
``accel_sigma`` [m/s²]. ``model = "turn"`` (:class:`CoordinatedTurnKF`): the velocity also
turns at a rate ω [rad/s] of its own, a random walk of ``turn_sigma`` [rad/s²] — people walk
arcs and round corners, and a constant-velocity filter lags a turning walker's heading (its
velocity points along an earlier tangent), which a feed-forward of that velocity turns into a
steady error. Measurements of (x, y) with standard deviation ``meas_sigma`` [m]. A measurement
whose squared Mahalanobis distance from the prediction exceeds ``gate`` (χ² with 2 degrees of
freedom: 9.21 is the 99 % quantile) is rejected as an outlier; through a dropout the
prediction stands in for up to ``max_coast`` seconds. Off by default: the paper's loop acts on
the raw estimates.

A walker's body sways at the stride frequency (about 0.8 Hz laterally, ±2–3 cm at the pelvis
and shoulders; twice that along the walk), which the measurements carry and the person's path
does not: with a small ``accel_sigma`` and a ``meas_sigma`` of the sway's size the filter
follows the path and passes little of the sway to the wheels, while the turn rate keeps it from
lagging on curves.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS


@dataclass(frozen=True, config=PARAMS)
class KalmanParams:
    """The filter's parameters (section ``[filter]``)."""

    accel_sigma: StrictFloat = Field(1.0, gt=0, description="[m/s²] process noise")
    meas_sigma: StrictFloat = Field(0.05, gt=0, description="[m] measurement noise")
    gate: StrictFloat = Field(9.21, gt=0, description="[-] squared Mahalanobis gate (χ², 2 dof)")
    max_coast: StrictFloat = Field(0.5, ge=0, description="[s] prediction through a dropout")
    model: Literal["cv", "turn"] = Field(
        "cv", description="constant velocity, or a coordinated turn of unknown rate"
    )
    turn_sigma: StrictFloat = Field(
        1.0, gt=0, description="[rad/s²] how fast a walker's turn rate changes (model turn)"
    )
    max_turn: StrictFloat = Field(
        3.0, gt=0, description="[rad/s] the turn rate's bound (model turn)"
    )


def make_filter(params: KalmanParams) -> ConstantVelocityKF:
    """The filter of ``params.model``."""
    return CoordinatedTurnKF(params) if params.model == "turn" else ConstantVelocityKF(params)


class ConstantVelocityKF:
    """Track one target: :meth:`step` with each new perception result."""

    def __init__(self, params: KalmanParams) -> None:
        accel_sigma, meas_sigma = params.accel_sigma, params.meas_sigma
        gate, max_coast = params.gate, params.max_coast
        self.q, self.r2, self.gate, self.max_coast = accel_sigma**2, meas_sigma**2, gate, max_coast
        self.x: np.ndarray | None = None  # state
        self.P = np.eye(4)
        self.t = -math.inf
        self.t_update = -math.inf

    def _predict(self, t: float) -> None:
        dt = t - self.t
        if dt > 0:
            F = np.eye(4)
            F[0, 2] = F[1, 3] = dt
            g = np.array([[0.5 * dt * dt, 0], [0, 0.5 * dt * dt], [dt, 0], [0, dt]])
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + self.q * (g @ g.T)
            self.t = t

    def step_in(
        self,
        t: float,
        z: tuple[float, float] | None,
        pose: tuple[float, float, float],
    ) -> tuple[float, float, bool]:
        """:meth:`step` with z and the result in the frame of a robot at ``pose`` (x, y, θ) in
        the filter's fixed frame (odometry), REP-103."""
        px, py, th = pose
        c, s = math.cos(th), math.sin(th)
        if z is not None:
            z = (px + c * z[0] - s * z[1], py + s * z[0] + c * z[1])
        x, y, valid = self.step(t, z)
        dx, dy = x - px, y - py
        return c * dx + s * dy, -s * dx + c * dy, valid

    def step(self, t: float, z: tuple[float, float] | None) -> tuple[float, float, bool]:
        """Advance to time t [s] with a measurement (x, y) [m] or None; returns the filtered
        position and whether it is valid (measured, or coasting within ``max_coast``)."""
        if self.x is None:
            if z is None:
                return math.nan, math.nan, False
            self.x, self.P = self._start(z)
            self.t = self.t_update = t
            return float(z[0]), float(z[1]), True
        self._predict(t)
        if z is not None:
            innovation = np.asarray(z, dtype=float) - self.x[:2]
            S = self.P[:2, :2] + self.r2 * np.eye(2)
            if innovation @ np.linalg.solve(S, innovation) <= self.gate:
                n = len(self.x)
                K = self.P[:, :2] @ np.linalg.inv(S)
                self.x = self.x + K @ innovation
                self.P = (np.eye(n) - K @ np.eye(2, n)) @ self.P
                self._bound()
                self.t_update = t
        if t - self.t_update > self.max_coast:
            self.x = None  # lost: the next measurement starts a new track
            return math.nan, math.nan, False
        return float(self.x[0]), float(self.x[1]), True

    def velocity_in(self, pose: tuple[float, float, float]) -> tuple[float, float] | None:
        """The target's ground velocity (vx, vy) [m/s] in the axes of a robot at ``pose``
        (the estimate's frame), or None while there is no track."""
        if self.x is None:
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vx, vy = float(self.x[2]), float(self.x[3])
        return c * vx + s * vy, -s * vx + c * vy

    def _start(self, z: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """A new track at z, at rest with σ_v = 2 m/s (a walking speed is ~1–2 m/s)."""
        return np.array([z[0], z[1], 0.0, 0.0]), np.diag([self.r2, self.r2, 4.0, 4.0])

    def _bound(self) -> None:
        """Keep the state physical after a correction (nothing to keep for constant velocity)."""


class CoordinatedTurnKF(ConstantVelocityKF):
    """An extended Kalman filter of the coordinated-turn model in Cartesian velocity: state
    [x, y, ẋ, ẏ, ω], the velocity turning at ω, which walks randomly (``turn_sigma``), plus
    white acceleration (``accel_sigma``). The exact motion over a step at fixed ω is used, so
    a walker on an arc is predicted on the arc; the Cartesian velocity keeps it defined at
    rest (where ω is simply unobserved). ω is bounded by ``max_turn``."""

    def __init__(self, params: KalmanParams) -> None:
        super().__init__(params)
        self.q_turn, self.max_turn = params.turn_sigma**2, params.max_turn

    def _start(self, z: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        return np.array([z[0], z[1], 0.0, 0.0, 0.0]), np.diag([self.r2, self.r2, 4.0, 4.0, 1.0])

    def _predict(self, t: float) -> None:
        T = t - self.t
        if T <= 0:
            return
        self.x, F = turn_motion(self.x, T)
        h = 0.5 * T * T
        g = np.array([[h, 0.0, 0.0], [0.0, h, 0.0], [T, 0.0, 0.0], [0.0, T, 0.0], [0.0, 0.0, T]])
        Q = g @ np.diag([self.q, self.q, self.q_turn]) @ g.T
        self.P = F @ self.P @ F.T + Q
        self.t = t

    def _bound(self) -> None:
        self.x[4] = min(max(self.x[4], -self.max_turn), self.max_turn)
        self.P = 0.5 * (self.P + self.P.T)


def turn_motion(state: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The coordinated turn over T [s]: the state [x, y, ẋ, ẏ, ω] moved along its arc at fixed
    ω, and the Jacobian of that motion (5×5). Near ω = 0 the series of sin(ωT)/ω and
    (1 − cos ωT)/ω stand in for the quotients."""
    x, y, vx, vy, w = (float(v) for v in state)
    a = w * T
    sa, ca = math.sin(a), math.cos(a)
    if abs(a) < 1e-4:
        S, C = T * (1.0 - a * a / 6.0), T * a * 0.5
        dS, dC = -w * T**3 / 3.0, T * T * (0.5 - a * a / 8.0)
    else:
        S, C = sa / w, (1.0 - ca) / w
        dS, dC = (T * ca - S) / w, (T * sa - C) / w
    moved = np.array(
        [x + S * vx - C * vy, y + C * vx + S * vy, ca * vx - sa * vy, sa * vx + ca * vy, w]
    )
    F = np.array([
        [1.0, 0.0, S, -C, dS * vx - dC * vy],
        [0.0, 1.0, C, S, dC * vx + dS * vy],
        [0.0, 0.0, ca, -sa, -T * (sa * vx + ca * vy)],
        [0.0, 0.0, sa, ca, T * (ca * vx - sa * vy)],
        [0.0, 0.0, 0.0, 0.0, 1.0],
    ])  # fmt: skip
    return moved, F
