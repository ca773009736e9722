"""The lane layout: which column of a lane's parameter row (``P_*``), state row (``S_*``) and
running-metrics row (``A_*``) holds what. The compiled laws (:mod:`.laws`) and the code that
packs and reads lanes share these indices; this module imports nothing compiled."""

from __future__ import annotations

import math

import numpy as np

# ---------------------------------------------------------------- lane parameters (p)
P_R, P_RC, P_K_OMEGA, P_INV_M, P_INV_I, P_CV, P_CW, P_H, P_DT = range(9)
"""Robot and timing: wheel radius r, half axle r_c, r/(2r_c), 1/m, 1/I, m·d/m, m·d/I, the
physics period h and the control period."""
P_KAPPA_V, P_KAPPA_W, P_PD_CV, P_PD_CW, P_DECAY_V, P_DECAY_W, P_INV_DT = range(9, 16)
P_PD_M, P_PD_I, P_PD_MD, P_HALF_R, P_INV_RC, P_LIMIT = range(16, 22)
"""The PD law's discretisation (:func:`stereotrack.control.pd.discretise`); the torque limit
(inf: none)."""
P_D_D, P_PHI_D, P_HOLD, P_SEARCH = range(22, 26)
"""The follower: d_d, φ_d, hold time, search rate."""
P_NOISY, P_SCALE_FB, P_FB, P_OFFSET, P_FOCAL, P_SIGMA_D, P_SIGMA_U = range(26, 33)
"""Perception: 1 noisy (the stereo error model) or 0 ideal; its constants."""
P_FOV, P_HALF_FOV, P_CROSS, P_CROSS_FIRST, P_CROSS_PERIOD, P_CROSS_HALF = range(33, 39)
"""Scene faults: field of view on/off and hfov/2; crossing occluder on/off, first centre time,
period and half the occluded interval (width/(2·speed))."""
P_DROP_P, P_DROP_STAY, P_DROP_ENTER, P_LATENCY = range(39, 43)
"""Timing faults: drop probability, burst persistence, P(good → bad), latency [frames]."""
P_START_X, P_START_Y, P_START_TH = range(43, 46)
N_P = 46

# ---------------------------------------------------------------- lane state (s)
S_X, S_Y, S_TH, S_V, S_W, S_FORCE, S_MOMENT = range(7)
"""Model world: pose, body velocity, the held force (τ_R + τ_L)/r and moment r_c(τ_R − τ_L)/r."""
S_PREV_VREF, S_PREV_WREF = range(7, 9)
"""PD law: the previous references."""
S_OX, S_OY, S_OTH, S_OCOS, S_OSIN = range(9, 14)
"""Odometry: pose and the cos/sin of its heading."""
S_MODE, S_E_D, S_E_PHI, S_V_REF, S_W_REF, S_LAST_SEEN, S_LAST_EPHI = range(14, 21)
S_HELD_X, S_HELD_Y, S_TURN, S_HEAD, S_TAIL = range(21, 26)
"""Follower: mode (0 track, 1 hold, 2 search), the errors it saw, its outputs, when and where
(odometry frame) the target was last seen, the search direction and the sighting ring."""
S_EST_X, S_EST_Y, S_VALID, S_FRAME, S_BAD, S_USED, S_UNIFORM, S_FAILED = range(26, 34)
"""Perception loop: the current estimate, frames perceived, the drop chain's state (−1 before
the first frame), normals and uniforms consumed in the current block, and whether the lane went
non-finite (the kernel stops it there)."""
N_S = 34

# running metrics (a): see :func:`metrics_step`
(A_STEPS, A_LAST_OUT, A_FIRST_IN, A_MAX_IN, A_N_AFTER, A_SUM_ED, A_MEAN_ED, A_M2_ED, A_SUM_ED2,
 A_SUM_EPHI2, A_SUM_TAU2, A_SLIP_MAX, A_FRAMES, A_VALID, A_LOST, A_PREV_VALID, A_N_SEEN,
 A_SUM_RANGE, A_SUM_RANGE2, A_SUM_BEARING2) = range(20)  # fmt: skip
N_A = 20

MODE_TRACK, MODE_HOLD, MODE_SEARCH = 0.0, 1.0, 2.0

OK, BAD_INPUT = 0, 1
"""Status of a law: fine, or a non-finite input where the reference raises."""

TWO_PI = 2.0 * math.pi


def new_state(n: int) -> np.ndarray:
    """Zeroed state rows for ``n`` lanes, with the fields that do not start at 0 set."""
    s = np.zeros((n, N_S))
    s[:, S_OCOS] = 1.0
    s[:, S_MODE] = MODE_SEARCH
    s[:, S_E_D] = s[:, S_E_PHI] = math.nan
    s[:, S_LAST_SEEN] = -math.inf
    s[:, S_TURN] = -1.0
    s[:, S_EST_X] = s[:, S_EST_Y] = math.nan
    s[:, S_BAD] = -1.0
    return s


def new_metrics(n: int) -> np.ndarray:
    """Running-metric accumulators for ``n`` lanes (:func:`metrics_step`)."""
    a = np.zeros((n, N_A))
    a[:, A_LAST_OUT] = a[:, A_FIRST_IN] = -1.0
    return a
