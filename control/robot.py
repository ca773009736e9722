"""The differential-drive robot of the paper: parameters, kinematics (eq. 1–7), reduced dynamics
(eq. 13–14).

Everything here is a small pure function over floats or numpy arrays (broadcasting), in SI units.
Conventions: the robot frame is REP-103 (x forward, y left), its origin the midpoint of
the driving-wheel axle, the paper's point I = (x1, y1); heading θ and angular velocity ω are
positive counter-clockwise seen from above; φ̇_R, φ̇_L are the right and left wheel rates in
rad/s, positive when the wheel rolls the robot forward.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass

from stereotrack.control.params import PARAMS


@dataclass(frozen=True, config=PARAMS)
class RobotParams:
    """Physical parameters of the robot (section ``[robot]``); the paper's Section 5 values are
    the defaults. The moment of inertia is about the vertical axis through the axle midpoint
    (the paper's eq. 14 uses it directly, as in Fierro & Lewis's reduced model). The upper
    bounds are generous for a wheeled robot and keep the laws' arithmetic finite (a 1e300 kg
    robot made NaN torques)."""

    mass: StrictFloat = Field(3.6, gt=0, le=1000, description="[kg] total mass m")
    inertia: StrictFloat = Field(
        0.1, gt=0, le=1000, description="[kg·m²] I about the axle midpoint"
    )
    com_offset: StrictFloat = Field(0.05, ge=0, le=1.0, description="[m] d, CoM ahead of the axle")
    wheel_radius: StrictFloat = Field(0.05, gt=0, le=1.0, description="[m] driving-wheel radius r")
    half_axle: StrictFloat = Field(
        0.2025, gt=0, le=2.0, description="[m] r_c, axle midpoint to a wheel"
    )

    def b_matrix(self) -> np.ndarray:
        """B̄ of eq. 14 (maps wheel torques [τ_R, τ_L] to [force N, moment N·m])."""
        r, rc = self.wheel_radius, self.half_axle
        return np.array([[1.0, 1.0], [rc, -rc]]) / r


def body_velocity(phi_dot_r: ArrayLike, phi_dot_l: ArrayLike, p: RobotParams) -> tuple:
    """Eq. 1–2: wheel rates [rad/s] → (v [m/s], ω [rad/s]); floats or numpy arrays."""
    v = p.wheel_radius * (phi_dot_r + phi_dot_l) / 2.0
    omega = p.wheel_radius / (2.0 * p.half_axle) * (phi_dot_r - phi_dot_l)
    return v, omega


def wheel_rates(v: ArrayLike, omega: ArrayLike, p: RobotParams) -> tuple:
    """Inverse of eq. 1–2: (v [m/s], ω [rad/s]) → (φ̇_R, φ̇_L) [rad/s]; floats or arrays."""
    return (v + p.half_axle * omega) / p.wheel_radius, (v - p.half_axle * omega) / p.wheel_radius


def pose_rates(theta: ArrayLike, v: ArrayLike, omega: ArrayLike) -> np.ndarray:
    """Eq. 4 (= eq. 10, q̇ = S(q) u): heading θ [rad], v [m/s], ω [rad/s] → [ẋ, ẏ, θ̇].

    Returns an array of shape (3, ...) broadcast over the inputs.
    """
    theta, v, omega = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (theta, v, omega)))
    return np.stack([v * np.cos(theta), v * np.sin(theta), omega])


def constraint_residuals(
    q_dot: ArrayLike, theta: ArrayLike, phi_dot_r: ArrayLike, phi_dot_l: ArrayLike, p: RobotParams
) -> np.ndarray:
    """Eq. 5–7: residuals of the nonholonomic constraints; all zero for rolling without slipping.

    Args:
        q_dot: pose rates [ẋ, ẏ, θ̇] (shape (3, ...)) [m/s, m/s, rad/s].
        theta: heading [rad].
        phi_dot_r, phi_dot_l: wheel rates [rad/s].

    Returns:
        Array (3, ...): [lateral slip (eq. 5), right rolling (eq. 6), left rolling (eq. 7)] in m/s.
        Eq. 6–7 are printed with r_c·θ; the rolling constraint holds for the rate r_c·θ̇.
    """
    xd, yd, thd = np.asarray(q_dot, dtype=float)
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    forward = xd * c + yd * s
    return np.stack(
        [
            -xd * s + yd * c,
            forward + p.half_axle * thd - p.wheel_radius * np.asarray(phi_dot_r, dtype=float),
            forward - p.half_axle * thd - p.wheel_radius * np.asarray(phi_dot_l, dtype=float),
        ]
    )


def body_acceleration(
    v: float, omega: float, tau_r: float, tau_l: float, p: RobotParams
) -> tuple[float, float]:
    """Eq. 13–14, u̇ = M̄⁻¹(B̄τ − C̄(θ̇)u), with u = [v, ω] and θ̇ = ω; τ̄_d = 0.

    With M̄ = diag(m, I), C̄ = [[0, −m·d·θ̇], [m·d·θ̇, 0]], B̄ = (1/r)[[1, 1], [r_c, −r_c]]:
        v̇ = ((τ_R + τ_L)/r + m·d·ω²) / m
        ω̇ = (r_c(τ_R − τ_L)/r − m·d·ω·v) / I
    C̄ does no work (uᵀC̄u = 0), so ½mv² + ½Iω² is conserved at zero torque.

    Args are floats (SI: m/s, rad/s, N·m); works elementwise on numpy arrays too.
    Returns (v̇ [m/s²], ω̇ [rad/s²]).
    """
    r = p.wheel_radius
    mdw = p.mass * p.com_offset * omega
    v_dot = ((tau_r + tau_l) / r + mdw * omega) / p.mass
    omega_dot = (p.half_axle * (tau_r - tau_l) / r - mdw * v) / p.inertia
    return v_dot, omega_dot


def kinetic_energy(v: ArrayLike, omega: ArrayLike, p: RobotParams) -> np.ndarray:
    """½·m·v² + ½·I·ω² [J], the energy of the reduced model (eq. 13 with I about the axle)."""
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    return 0.5 * p.mass * v**2 + 0.5 * p.inertia * omega**2


class Odometry:
    """Dead reckoning from the wheel encoders: eq. 1–2 give (v, ω), eq. 4 integrated exactly for
    (v, ω) held over each period (an arc) gives the pose in the frame the robot started in.

    This is all a real robot knows of its own motion; the lost-target logic uses it to keep the
    last seen target position while the robot moves.
    """

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self.x = self.y = self.theta = 0.0

    def update(self, phi_dot_r: float, phi_dot_l: float, dt: float) -> tuple[float, float, float]:
        """Advance by dt [s] with wheel rates [rad/s]; returns the pose (x, y, θ)."""
        v, omega = body_velocity(phi_dot_r, phi_dot_l, self.params)
        dth = omega * dt
        if abs(dth) < 1e-9:
            self.x += v * dt * math.cos(self.theta + 0.5 * dth)
            self.y += v * dt * math.sin(self.theta + 0.5 * dth)
        else:
            radius = v / omega
            self.x += radius * (math.sin(self.theta + dth) - math.sin(self.theta))
            self.y -= radius * (math.cos(self.theta + dth) - math.cos(self.theta))
        self.theta += dth
        return self.x, self.y, self.theta
