"""The compiled laws with one lane, behind the interfaces of their reference classes, for the
general Python loop of :func:`stereotrack.sim.runner.run` (the PyBullet world, stereo
perception, the Kalman filter, jitter): the loop and the kernel run the same compiled code, so
the controller outputs are the same for the same inputs.

Where a reference raises (a non-finite input to the PD law, a NaN into a fuzzy controller), the
wrapper raises the same error."""

from __future__ import annotations

import numpy as np

from stereotrack.control.follower import HOLD, SEARCH, TRACK, FollowerParams
from stereotrack.control.fuzzy import FuzzyController
from stereotrack.control.pd import SpeedLoopParams
from stereotrack.control.robot import RobotParams
from stereotrack.sim.engine import laws
from stereotrack.sim.engine import laws as L
from stereotrack.sim.engine.pack import pack_follower, pack_robot, pack_speed_loop, tables

_MODES = {L.MODE_TRACK: TRACK, L.MODE_HOLD: HOLD, L.MODE_SEARCH: SEARCH}


def _lane() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(L.N_P), L.new_state(1)[0]


class SpeedController:
    """Eq. 19–20 (:class:`stereotrack.control.pd.SpeedController`) through the compiled law."""

    def __init__(self, robot: RobotParams, params: SpeedLoopParams, period: float) -> None:
        self.robot, self.gains, self.period = robot, params, period
        self.torque_limit = params.torque_limit
        self._p, self._s = _lane()
        pack_speed_loop(self._p, robot, params, period)

    def reset(self) -> None:
        """Forget the previous references (back to a robot at rest: (0, 0))."""
        self._s[L.S_PREV_VREF] = self._s[L.S_PREV_WREF] = 0.0
        self._s[[L.S_REF_V1, L.S_REF_V2, L.S_REF_W1, L.S_REF_W2]] = 0.0

    def __call__(self, v_ref: float, omega_ref: float, v: float, omega: float) -> tuple:
        status, tau_r, tau_l = laws.pd_torques(self._p, self._s, v_ref, omega_ref, v, omega)
        if status != L.OK:
            raise ValueError(
                f"speed controller got a non-finite input (v_ref={v_ref}, omega_ref={omega_ref}, "
                f"v={v}, omega={omega}); refusing to produce a torque"
            )
        return tau_r, tau_l


class Odometry:
    """Dead reckoning (:class:`stereotrack.control.robot.Odometry`) through the compiled law."""

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self._p, self._s = _lane()
        pack_robot(self._p, params, 1.0, 1.0)  # (the rates do not enter the odometry)

    @property
    def x(self) -> float:
        return float(self._s[L.S_OX])

    @property
    def y(self) -> float:
        return float(self._s[L.S_OY])

    @property
    def theta(self) -> float:
        return float(self._s[L.S_OTH])

    def update(self, phi_dot_r: float, phi_dot_l: float, dt: float) -> tuple[float, float, float]:
        """Advance by dt [s] with wheel rates [rad/s]; returns the pose (x, y, θ)."""
        laws.odometry(self._p, self._s, phi_dot_r, phi_dot_l, dt)
        return self.x, self.y, self.theta


class TargetFollower:
    """Eq. 15–18 with hold-then-search (:class:`stereotrack.control.follower.TargetFollower`)
    through the compiled law; the controllers are evaluated from their tables."""

    def __init__(
        self, distance: FuzzyController, angle: FuzzyController, params: FollowerParams
    ) -> None:
        self.distance, self.angle, self.params = distance, angle, params
        self.d_d, self.phi_d = params.d_d, params.phi_d
        self.hold_time, self.search_rate = params.hold_time, params.search_rate
        self._p, self._s = _lane()
        pack_follower(self._p, params)
        self._tables = tables(distance, angle)
        self._hist = np.zeros((3, 64))

    @property
    def mode(self) -> str:
        return _MODES[float(self._s[L.S_MODE])]

    @property
    def e_d(self) -> float:
        return float(self._s[L.S_E_D])

    @property
    def e_phi(self) -> float:
        return float(self._s[L.S_E_PHI])

    @property
    def v_ref(self) -> float:
        return float(self._s[L.S_V_REF])

    @property
    def omega_ref(self) -> float:
        return float(self._s[L.S_W_REF])

    def update(
        self,
        t: float,
        x: float,
        y: float,
        valid: bool,
        pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> tuple[float, float]:
        """A perception result at time t [s] (robot frame [m], ``valid``) and the odometry pose;
        returns (v_ref [m/s], ω_ref [rad/s])."""
        ox, oy, oth = pose
        self._fit_history()
        s_oth, c_oth = laws.sin_cos(oth)  # the odometry's own (the kernel's) cos and sin
        status = laws.follower(
            self._p, self._s, self._hist, t, x, y, bool(valid), ox, oy, c_oth, s_oth,
            *self._tables,
        )  # fmt: skip
        if status != L.OK:  # the reference raises here: let its controller say why
            self.distance(self.e_d)
            self.angle(self.e_phi)
        return self.v_ref, self.omega_ref

    def _fit_history(self) -> None:
        """Grow the sighting ring when it is about to hold more than it can (its span is one
        second of sightings, whatever the caller's rate)."""
        s, hist = self._s, self._hist
        cap = hist.shape[1]
        head, tail = int(s[L.S_HEAD]), int(s[L.S_TAIL])
        if tail - head + 2 < cap:
            return
        order = [(head + i) % cap for i in range(tail - head)]
        grown = np.zeros((3, 2 * cap))
        grown[:, : len(order)] = hist[:, order]
        self._hist = grown
        s[L.S_HEAD], s[L.S_TAIL] = 0.0, float(len(order))


class RunningMetrics:
    """The summary's figures folded in step by step (:func:`.laws.metrics_step`,
    :func:`.laws.metrics_frame`), so a long run keeps no trajectory to summarise."""

    def __init__(self, capture_tolerance: float, hold_time: float) -> None:
        self.acc = L.new_metrics(1)[0]
        self.tol, self.hold = capture_tolerance, hold_time

    def step(self, k, e_d_true, e_phi_true, tau_r, tau_l, slip) -> None:
        laws.metrics_step(self.acc, k, self.tol, e_d_true, e_phi_true, tau_r, tau_l, slip)

    def frame(self, t, valid, est_x, est_y, true_x, true_y) -> None:
        laws.metrics_frame_xy(self.acc, t, self.hold, bool(valid), est_x, est_y, true_x, true_y)
