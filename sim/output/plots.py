"""Plots of a run (``plots/``) and of the step response, with matplotlib's headless backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_run(result, out_dir: Path) -> None:
    """trajectory.png (like the paper's Fig. 7/8), errors.png, controls.png in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    c = result.column
    t = c("t")
    cfg = result.config
    title = f"{cfg.name} — {cfg.world} world, {cfg.perception} perception"

    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    ax.plot(c("target_x"), c("target_y"), "r--", lw=1.2, label="target")
    ax.plot(c("robot_x"), c("robot_y"), "b-", lw=1.2, label="robot (axle midpoint)")
    if len(t):
        ax.plot(c("target_x")[0], c("target_y")[0], "ro", label="target start")
        ax.plot(c("robot_x")[0], c("robot_y")[0], "bs", label="robot start")
        th0 = c("robot_theta")[0]
        ax.annotate(
            "",
            xy=(c("robot_x")[0] + 0.4 * np.cos(th0), c("robot_y")[0] + 0.4 * np.sin(th0)),
            xytext=(c("robot_x")[0], c("robot_y")[0]),
            arrowprops={"arrowstyle": "->", "color": "b"},
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=9)
    _save(fig, out_dir / "trajectory.png")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    a1.plot(t, c("e_d_true"), "k-", lw=1, label="true")
    a1.plot(t, c("e_d"), "c-", lw=0.8, alpha=0.8, label="as perceived")
    a1.axhspan(-0.2, 0.2, color="g", alpha=0.08, label="capture band ±0.2 m")
    capture = result.summary.capture_time
    for a in (a1, a2):
        if capture is not None:
            a.axvline(capture, color="g", ls=":", lw=1)
        a.grid(True, alpha=0.3)
    a1.set_ylabel("distance error e_d [m]")
    a1.legend(loc="best", fontsize=8)
    a2.plot(t, np.degrees(c("e_phi_true")), "k-", lw=1, label="true")
    a2.plot(t, np.degrees(c("e_phi")), "c-", lw=0.8, alpha=0.8, label="as perceived")
    a2.set_ylabel("bearing error e_φ [deg]\n(+ = target to the right)")
    a2.set_xlabel("t [s]")
    a2.legend(loc="best", fontsize=8)
    a1.set_title(title, fontsize=9)
    _save(fig, out_dir / "errors.png")

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    a1.plot(t, c("v_ref"), "r--", lw=1, label="v_ref")
    a1.plot(t, c("v"), "b-", lw=1, label="v")
    a1.set_ylabel("v [m/s]")
    a2.plot(t, c("omega_ref"), "r--", lw=1, label="ω_ref")
    a2.plot(t, c("omega"), "b-", lw=1, label="ω")
    a2.set_ylabel("ω [rad/s]")
    a3.plot(t, c("tau_r"), "m-", lw=1, label="τ_R")
    a3.plot(t, c("tau_l"), "g-", lw=1, label="τ_L")
    a3.set_ylabel("torque [N·m]")
    a3.set_xlabel("t [s]")
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    a1.set_title(title, fontsize=9)
    _save(fig, out_dir / "controls.png")


def plot_step(rows: np.ndarray, analytic: tuple[np.ndarray, np.ndarray], path: Path) -> None:
    """step.png: v and ω against their references and the analytic continuous response."""
    t = rows[:, 0]
    v_an, w_an = analytic
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    a1.plot(t, rows[:, 1], "r--", lw=1, label="v_ref")
    a1.plot(t, rows[:, 2], "b-", lw=1.2, label="v (model world)")
    a1.plot(t, v_an, "k:", lw=1.5, label="continuous closed loop")
    a1.set_ylabel("v [m/s]")
    a2.plot(t, rows[:, 3], "r--", lw=1, label="ω_ref")
    a2.plot(t, rows[:, 4], "b-", lw=1.2, label="ω (model world)")
    a2.plot(t, w_an, "k:", lw=1.5, label="continuous closed loop")
    a2.set_ylabel("ω [rad/s]")
    a3.plot(t, rows[:, 5], "m-", lw=1, label="τ_R")
    a3.plot(t, rows[:, 6], "g-", lw=1, label="τ_L")
    a3.set_ylabel("torque [N·m]")
    a3.set_xlabel("t [s]")
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    a1.set_title(
        "PD speed loop step response (eq. 19–20, K_pv=218, K_dv=45, K_pω=181, K_dω=28)", fontsize=9
    )
    _save(fig, path)


def plot_fis(ctrl, path: Path) -> None:
    """Membership functions of a SISO fuzzy system's input and output, and its control curve."""
    lo, hi = ctrl.input_range
    ylo, yhi = ctrl.output_range
    x = np.linspace(lo, hi, 2001)
    y = np.linspace(ylo, yhi, 2001)
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.0, 8.0))
    for mf in ctrl.input_mfs:
        a1.plot(x, mf(x), lw=1.2, label=mf.name)
    a1.set_xlabel(f"{ctrl.input_name}")
    a1.set_ylabel("membership")
    for mf in ctrl.output_mfs:
        a2.plot(y, mf(y), lw=1.2, label=mf.name)
    a2.set_xlabel(f"{ctrl.output_name}")
    a2.set_ylabel("membership")
    a3.plot(x, ctrl(x), "k-", lw=1.5)
    a3.set_xlabel(ctrl.input_name)
    a3.set_ylabel(ctrl.output_name)
    a3.set_title("control curve (Mamdani min–max, centroid)", fontsize=9)
    for a in (a1, a2):
        a.legend(loc="upper right", fontsize=7, ncol=3)
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
    a1.set_title(f"fuzzy system '{ctrl.name}'", fontsize=10)
    _save(fig, path)
