"""Tracking errors of the paper, eq. 15–16, and the one place where the bearing sign converts.

The robot frame is REP-103 (x forward, y left). The paper's Table 1 angle rules
(e_φ NB → ω PB, …) hold for a bearing measured positive to the robot's *right* — the stereo
camera's +X axis — while ω is positive counter-clockwise. So a target to the right (y < 0) gives
e_φ > 0, which Table 1 maps to a negative (clockwise) ω: the robot turns toward it.
:func:`tracking_errors` is the only code that flips the sign; everything downstream (the angle
controller, trajectory.csv's ``e_phi`` column) uses the paper's convention.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def wrap_angle(a: ArrayLike) -> np.ndarray:
    """Wrap angles [rad] to [−π, π)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def tracking_errors(x_h: float, y_h: float, d_d: float, phi_d: float) -> tuple[float, float]:
    """Eq. 15–16 for one estimate: (e_d [m], e_φ [rad, positive = target to the right]).

    Args:
        x_h, y_h: the human's position in the robot frame (REP-103: x forward, y left) [m].
        d_d: desired distance [m]; phi_d: desired bearing [rad], in the paper's convention.

    e_d = √(x_h² + y_h²) − d_d (eq. 15) and e_φ = −atan2(y_h, x_h) − φ_d (eq. 16 with the sign
    converted from REP-103's left-positive to the paper's right-positive bearing, and the
    four-quadrant arctangent so that a target behind the robot is not mistaken for one ahead),
    wrapped to [−π, π).
    """
    e_d = math.hypot(x_h, y_h) - d_d
    e_phi = (-math.atan2(y_h, x_h) - phi_d + math.pi) % (2.0 * math.pi) - math.pi
    return e_d, e_phi


def to_robot_frame(px: float, py: float, x: float, y: float, theta: float) -> tuple[float, float]:
    """A world-frame point (px, py) [m] in the frame of a robot at pose (x, y, θ) (REP-103)."""
    dx, dy = px - x, py - y
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy
