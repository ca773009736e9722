"""Plots of a run (``plots/``), of the step response and of a fuzzy system, on matplotlib's
headless Agg backend. matplotlib is imported on first use (it is slow to import); the helpers
that turn trajectory columns into what is drawn (running mean, shaded intervals, the noise
label) need no matplotlib and are tested on their own."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from stereotrack.sim.results import MODE_CODES

TORQUE_MEAN_WINDOW = 0.25
"""[s] the running mean drawn over the raw torque (the PD loop chatters from step to step)."""

HOLD_COLOUR, SEARCH_COLOUR, DROPOUT_COLOUR = "tab:orange", "tab:red", "0.35"


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib  # slow to import: only when plotting

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # slow to import: only when plotting

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)


def running_mean(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred running mean of ``y`` over ``window`` seconds (2h + 1 samples, h the nearest
    whole number of sample steps in half the window); near the ends the window shrinks to the
    samples there are, so the curve neither lags nor drops to zero at the edges."""
    y = np.asarray(y, dtype=float)
    if len(y) < 2:
        return y.copy()
    dt = float(np.median(np.diff(t)))
    h = max(0, round(window / (2.0 * dt))) if dt > 0 else 0
    c = np.concatenate(([0.0], np.cumsum(y)))
    i = np.arange(len(y))
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, len(y))
    return (c[hi] - c[lo]) / (hi - lo)


def intervals(t: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of the runs of true ``flags``: a run lasts from its first sample's
    time to the time of the sample after its last (the final sample lasts one median step),
    so back-to-back runs and single samples are drawn with their real width."""
    t = np.asarray(t, dtype=float)
    f = np.asarray(flags, dtype=bool)
    if not f.any():
        return []
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    edges = np.append(t, t[-1] + step)
    d = np.diff(np.concatenate(([0], f.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(float(edges[s]), float(edges[e])) for s, e in zip(starts, ends, strict=True)]


_NOISE_NAMES = {
    "sigma_d": "σ_d",
    "sigma_u": "σ_u",
    "image_sigma": "image σ",
    "drop_p": "drop p",
    "latency_frames": "latency",
    "jitter_frames": "jitter",
}


def _unit(cls: Any, name: str) -> str:
    """The unit a field's description starts with (``[px] …`` → ``px``; ``[-]`` → ``""``)."""
    info = getattr(cls, "__pydantic_fields__", {}).get(name)
    text = (getattr(info, "description", None) or "").strip()
    if not text.startswith("[") or "]" not in text:
        return ""
    unit = text[1 : text.index("]")]
    return "" if unit == "-" else unit


def noise_label(cfg) -> str:
    """The perception noise of a scenario in a few words: σ_d and σ_u when perception is not
    ideal (they are what noisy perception draws, and the σ stereo reports), and every other
    ``[noise]`` setting that differs from its default (image noise, drops, latency, …)."""
    noise = cfg.noise
    default = type(noise)()
    parts = []
    for f in dataclasses.fields(noise):
        value = getattr(noise, f.name)
        if isinstance(value, bool) or not isinstance(value, int | float | tuple):
            continue
        relevant = f.name in ("sigma_d", "sigma_u") and cfg.perception != "ideal"
        if not relevant and value == getattr(default, f.name):
            continue
        shown = "/".join(f"{v:g}" for v in value) if isinstance(value, tuple) else f"{value:g}"
        unit = _unit(type(noise), f.name)
        parts.append(f"{_NOISE_NAMES.get(f.name, f.name)} {shown}{' ' + unit if unit else ''}")
    if getattr(noise, "model_fov", False) and cfg.perception != "stereo":
        parts.append("field of view")
    return ", ".join(parts) if parts else "no perception noise"


def run_title(cfg) -> str:
    """Two title lines: scenario, world, perception and seed; the noise settings."""
    return (
        f"{cfg.name} — {cfg.world} world, {cfg.perception} perception, seed {cfg.seed}\n"
        f"noise: {noise_label(cfg)}"
    )


def _limit_lines(ax, limit: float, ls: str, name: str) -> None:
    """Black lines at ±``limit`` [N·m], one legend entry ``name ±limit N·m``."""
    for sign in (1, -1):
        ax.axhline(sign * limit, color="k", ls=ls, lw=0.9,
                   label=f"{name} ±{limit:g} N·m" if sign > 0 else None)  # fmt: skip


def _legend_outside(ax) -> None:
    """The legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)


def _mark_modes(axes, t: np.ndarray, mode: np.ndarray, valid: np.ndarray, capture) -> None:
    """Shade hold and search, mark perception dropouts (est_valid = 0) as a strip along the
    bottom of each time panel, and draw the capture time; the legend entries go on the first."""
    spans = (
        (intervals(t, mode == MODE_CODES["hold"]), HOLD_COLOUR, "hold (last estimate)"),
        (intervals(t, mode == MODE_CODES["search"]), SEARCH_COLOUR, "search"),
    )
    dropouts = intervals(t, valid < 0.5)
    for k, ax in enumerate(axes):
        first = k == 0
        for spans_, colour, label in spans:
            if spans_:
                ax.broken_barh(
                    [(a, b - a) for a, b in spans_],
                    (0, 1),
                    color=colour,
                    alpha=0.15,
                    lw=0,
                    transform=ax.get_xaxis_transform(),
                    label=label if first else None,
                )
        if dropouts:
            ax.broken_barh(
                [(a, b - a) for a, b in dropouts],
                (0, 0.05),
                color=DROPOUT_COLOUR,
                lw=0,
                transform=ax.get_xaxis_transform(),
                label="no valid estimate (est_valid = 0)" if first else None,
            )
        if capture is not None:
            ax.axvline(
                capture,
                color="g",
                ls=":",
                lw=1.2,
                label=f"capture {capture:.1f} s" if first else None,
            )
        elif first:
            ax.plot([], [], " ", label="never captured")


def plot_run(result, out_dir: Path) -> None:
    """trajectory.png (like the paper's Fig. 7/8), errors.png, controls.png in ``out_dir``.
    The time panels shade hold and search, mark perception dropouts and the capture time; the
    torque panel draws the raw torques faint under their running mean, with the run's torque
    limit; the titles name the world, perception, seed and noise settings."""
    plt = pyplot()
    out_dir.mkdir(parents=True, exist_ok=True)
    c = result.column
    t = c("t")
    cfg = result.config
    title = run_title(cfg)
    capture = result.summary.capture_time

    fig, ax = plt.subplots(figsize=(6.4, 6.2))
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
        if capture is not None:
            i = min(int(np.searchsorted(t, capture)), len(t) - 1)
            ax.plot(
                c("robot_x")[i], c("robot_y")[i], "g^", label=f"robot at capture {capture:.1f} s"
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=7)
    ax.set_title(title, fontsize=8)
    _save(fig, out_dir / "trajectory.png")

    mode, valid = c("mode"), c("est_valid")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9.0, 5.8), sharex=True)
    a1.plot(t, c("e_d_true"), "k-", lw=1, label="true")
    a1.plot(t, c("e_d"), "c-", lw=0.8, alpha=0.8, label="as perceived")
    a1.axhspan(-0.2, 0.2, color="g", alpha=0.08, label="capture band ±0.2 m")
    a1.set_ylabel("distance error e_d [m]")
    a2.plot(t, np.degrees(c("e_phi_true")), "k-", lw=1, label="true")
    a2.plot(t, np.degrees(c("e_phi")), "c-", lw=0.8, alpha=0.8, label="as perceived")
    a2.set_ylabel("bearing error e_φ [deg]\n(+ = target to the right)")
    a2.set_xlabel("t [s]")
    _mark_modes((a1, a2), t, mode, valid, capture)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        _legend_outside(a)
    a1.set_title(title, fontsize=8)
    _save(fig, out_dir / "errors.png")

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9.0, 7.6), sharex=True)
    a1.plot(t, c("v_ref"), "r--", lw=1, label="v_ref")
    a1.plot(t, c("v"), "b-", lw=1, label="v (encoders)")
    a1.set_ylabel("v [m/s]")
    a2.plot(t, c("omega_ref"), "r--", lw=1, label="ω_ref")
    a2.plot(t, c("omega"), "b-", lw=1, label="ω (encoders)")
    a2.set_ylabel("ω [rad/s]")
    ms = f"{TORQUE_MEAN_WINDOW * 1000:.0f} ms"
    for name, colour, label in (("tau_r", "m", "τ_R"), ("tau_l", "g", "τ_L")):
        tau = c(name)
        a3.plot(t, tau, "-", color=colour, lw=0.5, alpha=0.3, label=f"{label} (raw)")
        a3.plot(
            t,
            running_mean(t, tau, TORQUE_MEAN_WINDOW),
            "-",
            color=colour,
            lw=1.6,
            label=f"{label}, {ms} running mean",
        )
    limit = cfg.controller.torque_limit
    if limit is not None:
        _limit_lines(a3, limit, "--", "torque limit")
    else:
        a3.plot([], [], " ", label="no torque limit")
    a3.set_ylabel("wheel torque [N·m]")
    a3.set_xlabel("t [s]")
    _mark_modes((a1, a2, a3), t, mode, valid, capture)
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
        _legend_outside(a)
    a1.set_title(title, fontsize=8)
    _save(fig, out_dir / "controls.png")


def plot_step(
    cases, analytic: tuple[np.ndarray, np.ndarray], path: Path, *, t_end: float, title: str
) -> None:
    """step.png: v and ω of each case (:class:`~stereotrack.sim.step.StepCase`: the paper's
    unlimited loop, the loop with the runs' torque limit) against the references and the
    analytic continuous response, and each case's wheel torques in a panel of its own (the
    unlimited torque peaks far above the limit). Time runs from the step to ``t_end``."""
    plt = pyplot()
    v_an, w_an = analytic
    t0 = cases[0].rows[:, 0]
    fig, axes = plt.subplots(
        2 + len(cases), 1, figsize=(9.0, 2.3 * (2 + len(cases))), sharex=True, squeeze=False
    )
    axes = axes[:, 0]
    colours = ("tab:blue", "tab:orange", "tab:purple")
    for ax, col, ref_col, name, an, unit in (
        (axes[0], 2, 1, "v", v_an, "m/s"),
        (axes[1], 4, 3, "omega", w_an, "rad/s"),
    ):
        sym = "v" if name == "v" else "ω"
        ax.plot(t0, cases[0].rows[:, ref_col], "r--", lw=1, label=f"{sym}_ref")
        ax.plot(t0, an, "k:", lw=1.8, label="continuous closed loop (no limit)")
        for case, colour in zip(cases, colours, strict=False):
            m = case.metrics.get(name)
            settle = ""
            if m is not None:
                settle = (
                    ", never settles"
                    if m.settling_time is None
                    else f", settles {m.settling_time:.2f} s"
                )
            ax.plot(
                case.rows[:, 0],
                case.rows[:, col],
                "-",
                color=colour,
                lw=1.3,
                label=f"{sym}, {case.label}{settle}",
            )
        ax.set_ylabel(f"{sym} [{unit}]")
    limits = [c.torque_limit for c in cases if c.torque_limit is not None]
    for ax, case, colour in zip(axes[2:], cases, colours, strict=False):
        t, tau = case.rows[:, 0], case.rows[:, 5:7]
        ax.plot(t, tau[:, 0], "-", color=colour, lw=1.2, label=f"τ_R, {case.label}")
        ax.plot(t, tau[:, 1], "--", color=colour, lw=1.2, label=f"τ_L, {case.label}")
        shown = case.torque_limit if case.torque_limit is not None else max(limits, default=None)
        if shown is not None:
            _limit_lines(ax, shown, ":", "limit")
        if case.torque_limit is None and len(t) > 1:
            # the first period carries the reference jump (κ·Δ in one period): a spike that
            # would flatten the rest of the panel; it is named instead of drawn to scale
            peak, rest = float(np.max(np.abs(tau[0]))), float(np.max(np.abs(tau[1:])))
            scale = 1.5 * max(rest, shown or 0.0)
            if peak > 2 * scale > 0:
                ax.set_ylim(-scale, scale)
                ax.plot([], [], " ", label=f"first period: |τ| {peak:.3g} N·m (off scale)")
        ax.set_ylabel("wheel torque [N·m]")
    axes[-1].set_xlabel("t since the step [s]")
    axes[-1].set_xlim(0.0, t_end)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
    axes[0].set_title(title, fontsize=9)
    _save(fig, path)


def plot_fis(ctrl, path: Path, units: dict[str, str] | None = None) -> None:
    """Membership functions of a SISO fuzzy system's input and output, and its control curve;
    ``units`` maps a variable name to its unit for the axis labels."""
    plt = pyplot()
    units = units or {}

    def label(name: str) -> str:
        return f"{name} [{units[name]}]" if name in units else name

    lo, hi = ctrl.input_range
    ylo, yhi = ctrl.output_range
    x = np.linspace(lo, hi, 2001)
    y = np.linspace(ylo, yhi, 2001)
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8.0, 8.4))
    for mf in ctrl.input_mfs:
        a1.plot(x, mf(x), lw=1.2, label=mf.name)
    a1.set_xlabel(f"input {label(ctrl.input_name)}")
    a1.set_ylabel("membership [0–1]")
    a1.set_title(f"fuzzy system '{ctrl.name}': input sets", fontsize=10)
    for mf in ctrl.output_mfs:
        a2.plot(y, mf(y), lw=1.2, label=mf.name)
    a2.set_xlabel(f"output {label(ctrl.output_name)}")
    a2.set_ylabel("membership [0–1]")
    a2.set_title("output sets", fontsize=9)
    a3.plot(x, ctrl(x), "k-", lw=1.5, label="centroid output")
    a3.set_xlabel(label(ctrl.input_name))
    a3.set_ylabel(label(ctrl.output_name))
    a3.set_title("control curve (Mamdani min–max, centroid)", fontsize=9)
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
        _legend_outside(a)
    _save(fig, path)
