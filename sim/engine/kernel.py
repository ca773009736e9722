"""The model world's whole control loop as one compiled kernel over lanes.

:func:`run_block` advances every lane by a block of control steps, lane after lane (a lane never
reads another's numbers, so its result does not depend on its neighbours or on their count):
sense (pose, encoder rates, odometry) → at the perception rate perceive, the timing faults, the
follower → the PD law → the running metrics (and the trajectory row, when rows are wanted) →
RK4 over the physics substeps, exactly the sequence of :func:`stereotrack.sim.runner.run`.
What changes between blocks (the random numbers, the target positions) is refilled by the caller
(:mod:`.lanes`), which also writes the rows out.
"""

from __future__ import annotations

import math

from numba import njit

from stereotrack.sim.engine.laws import (
    apply_torques,
    follower,
    measured_velocity,
    metrics_frame,
    metrics_step,
    odometry,
    pd_torques,
    perceive,
    rk4,
    to_robot_frame,
    tracking_errors,
)  # fmt: skip
from stereotrack.sim.engine.layout import (
    P_D_D,
    P_DT,
    P_H,
    P_PHI_D,
    S_E_D,
    S_E_PHI,
    S_EST_X,
    S_EST_Y,
    S_FAILED,
    S_MODE,
    S_OCOS,
    S_OSIN,
    S_OX,
    S_OY,
    S_TH,
    S_V_REF,
    S_VALID,
    S_W_REF,
    S_X,
    S_Y,
)  # fmt: skip
from stereotrack.sim.results import COL, COLUMNS

# the row layout the kernel writes (trajectory.csv's columns)
(C_T, C_X, C_Y, C_TH, C_V, C_W, C_VREF, C_WREF, C_TAUR, C_TAUL, C_TX, C_TY, C_EX, C_EY, C_VALID,
 C_ED, C_EPHI, C_XR, C_YR, C_ED_TRUE, C_EPHI_TRUE, C_SLIP, C_MODE) = range(23)  # fmt: skip
assert COLUMNS[C_MODE] == "mode" and COL["e_phi_true"] == C_EPHI_TRUE and len(COLUMNS) == 23
N_COLUMNS = len(COLUMNS)


@njit(cache=True)
def run_block(
    p, s, a, hist, ring, normals, uniforms, targets, lane_target, k0, n, every, substeps,
    control_rate, tol, dx, dy, ds, ax, ay, as_, rows,
):  # fmt: skip
    """Advance every lane from control step ``k0`` by ``n`` steps.

    Args:
        p, s, a: the lanes' parameters, state and running metrics (rows of :mod:`.laws`).
        hist, ring: per lane, the follower's sightings (3 × cap) and the latency ring.
        normals, uniforms: per lane, this block's pre-drawn normals and uniforms.
        targets: (paths, n, 2) target positions of the block's steps; ``lane_target`` the
            path of each lane.
        every, substeps: control steps per perception frame, physics steps per control step.
        control_rate: [Hz]; tol: the capture band [m].
        dx, dy, ds, ax, ay, as_: the distance and angle controllers' tables.
        rows: (lanes, n, columns) to receive the trajectory rows, or (0, 0, 0) for none.

    A lane whose numbers go non-finite where the reference raises is marked ``S_FAILED`` and
    stops there (its caller re-runs it through the Python loop for the reference's error).
    """
    write = rows.shape[0] > 0
    for i in range(p.shape[0]):
        pi, si, ai = p[i], s[i], a[i]
        if si[S_FAILED] != 0.0:
            continue
        d_d, phi_d, dt = pi[P_D_D], pi[P_PHI_D], pi[P_DT]
        h_world = pi[P_H]
        path = lane_target[i]
        for j in range(n):
            k = k0 + j
            t = k / control_rate
            x, y, th = si[S_X], si[S_Y], si[S_TH]
            phi_r, phi_l, vm, wm = measured_velocity(pi, si)
            if k:
                odometry(pi, si, phi_r, phi_l, dt)
            tx, ty = targets[path, j, 0], targets[path, j, 1]
            c, sn = math.cos(th), math.sin(th)
            xr, yr = to_robot_frame(tx, ty, x, y, c, sn)
            if k % every == 0:
                perceive(pi, si, xr, yr, (k * substeps) * h_world, normals[i], uniforms[i],
                         ring[i])  # fmt: skip
                valid = si[S_VALID] > 0.0
                status = follower(
                    pi, si, hist[i], t, si[S_EST_X], si[S_EST_Y], valid, si[S_OX], si[S_OY],
                    si[S_OCOS], si[S_OSIN], dx, dy, ds, ax, ay, as_,
                )  # fmt: skip
                if status != 0:
                    si[S_FAILED] = 1.0
                    break
                metrics_frame(ai, valid, si[S_EST_X], si[S_EST_Y], xr, yr)
            status, tau_r, tau_l = pd_torques(pi, si, si[S_V_REF], si[S_W_REF], vm, wm)
            if status != 0:
                si[S_FAILED] = 1.0
                break
            e_d_true, e_phi_true = tracking_errors(xr, yr, d_d, phi_d)
            metrics_step(ai, k, tol, e_d_true, e_phi_true, tau_r, tau_l, 0.0)
            if write:
                row = rows[i, j]
                row[C_T], row[C_X], row[C_Y], row[C_TH] = t, x, y, th
                row[C_V], row[C_W], row[C_VREF], row[C_WREF] = vm, wm, si[S_V_REF], si[S_W_REF]
                row[C_TAUR], row[C_TAUL], row[C_TX], row[C_TY] = tau_r, tau_l, tx, ty
                row[C_EX], row[C_EY], row[C_VALID] = si[S_EST_X], si[S_EST_Y], si[S_VALID]
                row[C_ED], row[C_EPHI], row[C_XR], row[C_YR] = si[S_E_D], si[S_E_PHI], xr, yr
                row[C_ED_TRUE], row[C_EPHI_TRUE] = e_d_true, e_phi_true
                row[C_SLIP], row[C_MODE] = 0.0, si[S_MODE]
            if not apply_torques(pi, si, tau_r, tau_l):
                si[S_FAILED] = 1.0
                break
            rk4(pi, si, substeps, c, sn)
