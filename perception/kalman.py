"""Optional constant-velocity Kalman filter on the target estimates.

The filter runs in a frame fixed to the ground (the robot's odometry frame), where a walking
person moves smoothly; the robot's own motion would otherwise look like target motion. State
[x, y, ẋ, ẏ] [m, m/s], white-acceleration process noise of ``accel_sigma`` [m/s²],
measurements of (x, y) with standard deviation ``meas_sigma`` [m]. A measurement whose squared
Mahalanobis distance from the prediction exceeds ``gate`` (χ² with 2 degrees of freedom: 9.21 is
the 99 % quantile) is rejected as an outlier; through a dropout the prediction stands in for up to
``max_coast`` seconds. Off by default: the paper's loop acts on the raw estimates.
"""

from __future__ import annotations

import math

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
            self.x = np.array([z[0], z[1], 0.0, 0.0])
            self.P = np.diag([self.r2, self.r2, 4.0, 4.0])  # a walking speed is ~1–2 m/s
            self.t = self.t_update = t
            return float(z[0]), float(z[1]), True
        self._predict(t)
        if z is not None:
            innovation = np.asarray(z, dtype=float) - self.x[:2]
            S = self.P[:2, :2] + self.r2 * np.eye(2)
            if innovation @ np.linalg.solve(S, innovation) <= self.gate:
                K = self.P[:, :2] @ np.linalg.inv(S)
                self.x = self.x + K @ innovation
                self.P = (np.eye(4) - K @ np.eye(2, 4)) @ self.P
                self.t_update = t
        if t - self.t_update > self.max_coast:
            self.x = None  # lost: the next measurement starts a new track
            return math.nan, math.nan, False
        return float(self.x[0]), float(self.x[1]), True
