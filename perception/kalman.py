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

Velocity = tuple[float, float] | None
"""A ground velocity (vx, vy) [m/s], or None: unknown."""


@dataclass(frozen=True, config=PARAMS)
class KalmanParams:
    """The filter's parameters (section ``[filter]``)."""

    accel_sigma: StrictFloat = Field(1.0, gt=0, description="[m/s²] process noise")
    meas_sigma: StrictFloat = Field(0.05, gt=0, description="[m] measurement noise")
    gate: StrictFloat = Field(9.21, gt=0, description="[-] squared Mahalanobis gate (χ², 2 dof)")
    max_coast: StrictFloat = Field(0.5, ge=0, description="[s] prediction through a dropout")
    model: Literal["cv", "turn", "walker"] = Field(
        "cv",
        description="constant velocity, a coordinated turn of unknown rate, or the walker's "
        "two turn models (steady and manoeuvring) interacting",
    )
    turn_sigma: StrictFloat = Field(
        1.0, gt=0, description="[rad/s²] how fast a walker's turn rate changes (model turn)"
    )
    max_turn: StrictFloat = Field(
        3.0, gt=0, description="[rad/s] the turn rate's bound (models turn, walker)"
    )
    manoeuvre_accel_sigma: StrictFloat = Field(
        2.0, gt=0, description="[m/s²] the walker's manoeuvring model: stopping, starting"
    )
    manoeuvre_turn_sigma: StrictFloat = Field(
        3.0, gt=0, description="[rad/s²] the walker's manoeuvring model: rounding a corner"
    )
    steady_time: StrictFloat = Field(
        4.0, gt=0, description="[s] how long a walker keeps a steady walk, on average"
    )
    manoeuvre_time: StrictFloat = Field(
        1.0, gt=0, description="[s] how long a stop, a start or a corner takes, on average"
    )


def make_filter(params: KalmanParams) -> ConstantVelocityKF:
    """The filter of ``params.model``."""
    if params.model == "walker":
        return WalkerKF(params)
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
        velocity: Velocity = None,
    ) -> tuple[float, float, bool]:
        """:meth:`step` with z, ``velocity`` and the result in the frame of a robot at ``pose``
        (x, y, θ) in the filter's fixed frame (odometry), REP-103."""
        px, py, th = pose
        c, s = math.cos(th), math.sin(th)
        if z is not None:
            z = (px + c * z[0] - s * z[1], py + s * z[0] + c * z[1])
        if velocity is not None:
            velocity = (c * velocity[0] - s * velocity[1], s * velocity[0] + c * velocity[1])
        x, y, valid = self.step(t, z, velocity)
        dx, dy = x - px, y - py
        return c * dx + s * dy, -s * dx + c * dy, valid

    def step(
        self,
        t: float,
        z: tuple[float, float] | None,
        velocity: Velocity = None,
    ) -> tuple[float, float, bool]:
        """Advance to time t [s] with a measurement (x, y) [m] or None; returns the filtered
        position and whether it is valid (measured, or coasting within ``max_coast``). A new
        track starts at ``velocity`` [m/s] (another filter's, e.g. the people tracker's, with
        σ_v = 0.5 m/s) where one is given, else at rest."""
        if self.x is None:
            if z is None:
                return math.nan, math.nan, False
            self._begin(t, z, velocity)
            return float(z[0]), float(z[1]), True
        self._advance(t, z)
        if t - self.t_update > self.max_coast:
            self.x = None  # lost: the next measurement starts a new track
            return math.nan, math.nan, False
        return float(self.x[0]), float(self.x[1]), True

    def _begin(self, t: float, z: tuple[float, float], velocity: Velocity) -> None:
        """Start a new track at z (and ``velocity``) at time t."""
        self.x, self.P = self._start(z, velocity)
        self.t = self.t_update = t

    def _advance(self, t: float, z: tuple[float, float] | None) -> None:
        """Predict to t and fold in z unless the gate refuses it (then ``t_update`` stays)."""
        self._predict(t)
        if z is not None:
            nu, S = _innovation(self.x, self.P, z, self.r2)
            if nu @ np.linalg.solve(S, nu) <= self.gate:
                self.x, self.P = self._bounded(*_correct(self.x, self.P, nu, S))
                self.t_update = t

    def velocity_in(self, pose: tuple[float, float, float]) -> tuple[float, float] | None:
        """The target's ground velocity (vx, vy) [m/s] in the axes of a robot at ``pose``
        (the estimate's frame), or None while there is no track."""
        if self.x is None:
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vx, vy = float(self.x[2]), float(self.x[3])
        return c * vx + s * vy, -s * vx + c * vy

    def _start(
        self, z: tuple[float, float], velocity: Velocity = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A new track at z: at ``velocity`` with σ_v = 0.5 m/s, or at rest with σ_v = 2 m/s
        (a walking speed is ~1–2 m/s)."""
        vx, vy, pv = (0.0, 0.0, 4.0) if velocity is None else (*velocity, 0.25)
        return np.array([z[0], z[1], vx, vy]), np.diag([self.r2, self.r2, pv, pv])

    def _bounded(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A corrected state kept physical (nothing to keep for constant velocity)."""
        return x, P


def _innovation(
    x: np.ndarray, P: np.ndarray, z: tuple[float, float], r2: float
) -> tuple[np.ndarray, np.ndarray]:
    """The measurement z's innovation against the state (x, P) and its covariance S (H = [I 0],
    isotropic measurement variance r2)."""
    return np.asarray(z, dtype=float) - x[:2], P[:2, :2] + r2 * np.eye(2)


def _correct(
    x: np.ndarray, P: np.ndarray, nu: np.ndarray, S: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman correction of (x, P) by the innovation nu of covariance S (H = [I 0])."""
    n = len(x)
    K = P[:, :2] @ np.linalg.inv(S)
    return x + K @ nu, (np.eye(n) - K @ np.eye(2, n)) @ P


class CoordinatedTurnKF(ConstantVelocityKF):
    """An extended Kalman filter of the coordinated-turn model in Cartesian velocity: state
    [x, y, ẋ, ẏ, ω], the velocity turning at ω, which walks randomly (``turn_sigma``), plus
    white acceleration (``accel_sigma``). The exact motion over a step at fixed ω is used, so
    a walker on an arc is predicted on the arc; the Cartesian velocity keeps it defined at
    rest (where ω is simply unobserved). ω is bounded by ``max_turn``."""

    def __init__(self, params: KalmanParams) -> None:
        super().__init__(params)
        self.q_turn, self.max_turn = params.turn_sigma**2, params.max_turn

    def _start(
        self, z: tuple[float, float], velocity: Velocity = None
    ) -> tuple[np.ndarray, np.ndarray]:
        x, P = super()._start(z, velocity)
        return np.append(x, 0.0), np.diag([*np.diag(P), 1.0])

    def _predict(self, t: float) -> None:
        T = t - self.t
        if T <= 0:
            return
        self.x, self.P = turn_predict(self.x, self.P, T, self.q, self.q_turn)
        self.t = t

    def _bounded(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x[4] = min(max(x[4], -self.max_turn), self.max_turn)
        return x, 0.5 * (P + P.T)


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


def turn_predict(
    x: np.ndarray, P: np.ndarray, T: float, q: float, q_turn: float
) -> tuple[np.ndarray, np.ndarray]:
    """The coordinated turn's prediction over T [s]: state and covariance, with white
    acceleration of variance q [m²/s⁴] and a turn-rate random walk of variance q_turn
    [rad²/s⁴] per unit time squared."""
    moved, F = turn_motion(x, T)
    h = 0.5 * T * T
    g = np.array([[h, 0.0, 0.0], [0.0, h, 0.0], [T, 0.0, 0.0], [0.0, T, 0.0], [0.0, 0.0, T]])
    return moved, F @ P @ F.T + g @ np.diag([q, q, q_turn]) @ g.T


class WalkerKF(CoordinatedTurnKF):
    """Two coordinated-turn models interacting (IMM, Blom and Bar-Shalom): a *steady* walk
    (``accel_sigma``, ``turn_sigma``: it passes little of the stride's sway) and a
    *manoeuvre* (``manoeuvre_accel_sigma``, ``manoeuvre_turn_sigma``: stopping, starting,
    rounding a corner), switching as a Markov chain whose mean sojourns are ``steady_time``
    and ``manoeuvre_time``. Each frame the models are mixed by their probabilities, predicted,
    corrected and weighed by how well each predicted the measurement; the output is their
    combination. One smooth filter lags a person who stops (the robot closes in) and one quick
    filter follows the sway: the mixture does neither."""

    def __init__(self, params: KalmanParams) -> None:
        super().__init__(params)
        self.noise = (
            (self.q, self.q_turn),
            (params.manoeuvre_accel_sigma**2, params.manoeuvre_turn_sigma**2),
        )
        self.sojourn = (params.steady_time, params.manoeuvre_time)
        self.models: list[tuple[np.ndarray, np.ndarray]] = []
        self.mu = np.array([0.5, 0.5])

    def _begin(self, t: float, z: tuple[float, float], velocity: Velocity) -> None:
        super()._begin(t, z, velocity)
        self.models = [(self.x.copy(), self.P.copy()) for _ in self.noise]
        self.mu = np.array([0.5, 0.5])

    def _advance(self, t: float, z: tuple[float, float] | None) -> None:
        T = t - self.t
        if T > 0:
            stay = np.exp(-T / np.array(self.sojourn))
            Pi = np.array([[stay[0], 1.0 - stay[0]], [1.0 - stay[1], stay[1]]])
            c = Pi.T @ self.mu  # predicted model probabilities
            mixed = []
            for j, (q, q_turn) in enumerate(self.noise):
                w = Pi[:, j] * self.mu / c[j]
                x0 = sum(w[i] * self.models[i][0] for i in range(2))
                P0 = sum(
                    w[i] * (self.models[i][1] + np.outer(self.models[i][0] - x0,
                                                         self.models[i][0] - x0))
                    for i in range(2)
                )  # fmt: skip
                mixed.append(turn_predict(x0, P0, T, q, q_turn))
            self.models, self.mu = mixed, c
            self.t = t
            self._combine()
        if z is not None:
            nu, S = _innovation(self.x, self.P, z, self.r2)
            if nu @ np.linalg.solve(S, nu) <= self.gate:
                updated, like = [], np.empty(2)
                for j, (x, P) in enumerate(self.models):
                    nj, Sj = _innovation(x, P, z, self.r2)
                    updated.append(self._bounded(*_correct(x, P, nj, Sj)))
                    like[j] = math.exp(-0.5 * nj @ np.linalg.solve(Sj, nj)) / (
                        2.0 * math.pi * math.sqrt(max(np.linalg.det(Sj), 1e-300))
                    )
                mu = self.mu * like
                total = mu.sum()
                self.mu = mu / total if total > 0 and math.isfinite(total) else self.mu
                self.models = updated
                self._combine()
                self.t_update = t

    def _combine(self) -> None:
        """The output: the models' states weighed by their probabilities (and the spread)."""
        self.mu = np.clip(self.mu, 1e-6, None)
        self.mu /= self.mu.sum()
        self.x = sum(m * x for m, (x, _) in zip(self.mu, self.models, strict=True))
        self.P = sum(
            m * (P + np.outer(x - self.x, x - self.x))
            for m, (x, P) in zip(self.mu, self.models, strict=True)
        )
