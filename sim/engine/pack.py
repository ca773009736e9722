"""Parameter objects packed into a lane's parameter row (:mod:`.layout`): the one place where
the laws' constants are derived from the parameter classes that own them."""

from __future__ import annotations

import math

import numpy as np

from stereotrack.control.follower import FollowerParams
from stereotrack.control.fuzzy import FuzzyController
from stereotrack.control.pd import SpeedLoopParams, discretise
from stereotrack.control.robot import RobotParams
from stereotrack.perception.noise import FrameDrops, Latency
from stereotrack.sim.engine import laws


def pack_robot(p: np.ndarray, robot: RobotParams, physics_rate: float, control_rate: float):
    """The model world's and the encoders' constants into a lane's parameter row."""
    md = robot.mass * robot.com_offset
    inv_m, inv_i = 1.0 / robot.mass, 1.0 / robot.inertia
    p[laws.P_R], p[laws.P_RC] = robot.wheel_radius, robot.half_axle
    p[laws.P_K_OMEGA] = robot.wheel_radius / (2.0 * robot.half_axle)
    p[laws.P_INV_M], p[laws.P_INV_I] = inv_m, inv_i
    p[laws.P_CV], p[laws.P_CW] = md * inv_m, md * inv_i
    p[laws.P_H], p[laws.P_DT] = 1.0 / physics_rate, 1.0 / control_rate


def pack_speed_loop(p: np.ndarray, robot: RobotParams, params: SpeedLoopParams, period: float):
    """The PD law's discretisation (:func:`~stereotrack.control.pd.discretise`)."""
    k = discretise(robot, params, period)
    p[laws.P_KAPPA_V], p[laws.P_KAPPA_W], p[laws.P_PD_CV], p[laws.P_PD_CW] = k[:4]
    p[laws.P_DECAY_V], p[laws.P_DECAY_W], p[laws.P_INV_DT] = k.decay_v, k.decay_w, k.inv_h
    p[laws.P_PD_M], p[laws.P_PD_I], p[laws.P_PD_MD] = k.m, k.inertia, k.md
    p[laws.P_HALF_R], p[laws.P_INV_RC] = k.half_r, k.inv_rc
    p[laws.P_LIMIT] = math.inf if params.torque_limit is None else params.torque_limit
    p[laws.P_REF_ALPHA] = k.ref_alpha


def pack_follower(p: np.ndarray, params: FollowerParams):
    """Set points, hold time, search rate and the feed-forward."""
    p[laws.P_D_D], p[laws.P_PHI_D] = params.d_d, params.phi_d
    p[laws.P_HOLD], p[laws.P_SEARCH] = params.hold_time, params.search_rate
    p[laws.P_FF] = 1.0 if params.feedforward else 0.0
    p[laws.P_FF_GAIN] = params.feedforward_gain
    p[laws.P_FF_TURN_GAIN] = params.feedforward_turn_gain
    p[laws.P_FF_FADE] = params.feedforward_fade
    p[laws.P_FF_MIN_RANGE] = params.feedforward_min_range
    p[laws.P_FF_Q] = params.feedforward_accel_sigma * params.feedforward_accel_sigma
    p[laws.P_FF_R2] = params.feedforward_meas_sigma * params.feedforward_meas_sigma


def pack_perception(p: np.ndarray, cfg, noisy, stages) -> None:
    """Analytic perception (``noisy`` a NoisyPerception, or None: ideal), the scene faults of
    :func:`stereotrack.sim.build.scene_faults` and the timing stages ``stages`` (drops,
    latency) of ``NoiseStages.build``."""
    if noisy is not None:
        m = noisy.model
        p[laws.P_NOISY] = 1.0
        p[laws.P_SCALE_FB], p[laws.P_FB] = noisy.disparity_scale * noisy.fb, noisy.fb
        p[laws.P_OFFSET], p[laws.P_FOCAL] = noisy.disparity_offset, m.focal_px
        p[laws.P_SIGMA_D], p[laws.P_SIGMA_U] = m.sigma_d, m.sigma_u
    if cfg.noise.model_fov:
        p[laws.P_FOV], p[laws.P_HALF_FOV] = 1.0, 0.5 * float(cfg.camera.hfov)
    crossing = cfg.scene.crossing
    if crossing.enabled:
        p[laws.P_CROSS], p[laws.P_CROSS_FIRST] = 1.0, crossing.first
        p[laws.P_CROSS_PERIOD] = crossing.period
        p[laws.P_CROSS_HALF] = 0.5 * crossing.width / crossing.speed
    for stage in stages:
        if isinstance(stage, FrameDrops):
            p[laws.P_DROP_P], p[laws.P_DROP_STAY] = stage.p, stage.p_stay
            p[laws.P_DROP_ENTER] = stage.p_enter
        elif isinstance(stage, Latency):
            p[laws.P_LATENCY] = stage.n
        else:
            raise ValueError(f"the kernel has no {type(stage).__name__} stage")


TABLE_CELLS = 4096
"""Cells of the uniform grid that starts each table look-up (:func:`.laws.table`)."""


def tables(distance: FuzzyController, angle: FuzzyController) -> tuple[np.ndarray, ...]:
    """The two controllers' tables as the compiled laws take them: (knots, values, slopes, grid)
    per controller, the grid as :func:`.laws.table` reads it."""
    out: list[np.ndarray] = []
    for c in (distance, angle):
        kx = np.ascontiguousarray(c.table.x, dtype=float)
        lo, hi = float(kx[0]), float(kx[-1])
        inv = TABLE_CELLS / (hi - lo)
        starts = lo + np.arange(TABLE_CELLS) / inv
        first = np.maximum(np.searchsorted(kx, starts, side="right") - 1, 0)
        grid = np.concatenate([[lo, inv], first.astype(float)])
        out += [
            kx,
            np.ascontiguousarray(c.table.y, float),
            np.ascontiguousarray(c.table.slope, float),
            grid,
        ]
    return tuple(out)
