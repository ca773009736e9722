"""The sweep report: report.md with a table per swept key (mean and 95 % interval over seeds),
the worst runs, the failed runs, and plots."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from stereotrack.perception.model import StereoErrorModel
from stereotrack.sim.config.load import key_unit
from stereotrack.sim.metrics import lost_time
from stereotrack.sim.output.files import write_text_atomic
from stereotrack.sim.sweep.spec import RunPlan, SweepSpec, slug, toml_value

REPORT_METRICS = ("rms_distance_error", "std_distance_error", "max_distance_error",
                  "rms_bearing_error_deg", "valid_fraction", "lost_time", "lost_events",
                  "dropped_frames", "perception.range_rmse", "torque_sign_changes_per_s",
                  "torque_rate_rms")  # fmt: skip
IDENTITY_METRICS = ("identity.wrong_follow_time", "identity.identity_switches",
                    "identity.reacquire_time_max", "identity.not_reacquired",
                    "identity.people_collisions")  # fmt: skip
"""Reported too when the sweep's runs tracked people."""


BOOTSTRAP_RESAMPLES = 2000
"""Resamples of the bootstrap interval (its seed is fixed: the same runs, the same report)."""


def bootstrap_interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and the 95 % percentile-bootstrap interval of the mean (nan bounds for n < 2).
    Its bounds are means of resamples of the values, so they stay within the values' range:
    a quantity that cannot be negative never gets a negative bound (a t interval can)."""
    a = np.asarray(values, dtype=float)
    mean = float(np.mean(a))
    if len(a) < 2:
        return mean, math.nan, math.nan
    rng = np.random.default_rng(0)
    means = a[rng.integers(0, len(a), size=(BOOTSTRAP_RESAMPLES, len(a)))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return mean, float(min(lo, mean)), float(max(hi, mean))


def wilson_interval(successes: int, n: int) -> tuple[float, float, float]:
    """A rate and its 95 % Wilson score interval (within [0, 1] by construction)."""
    if n == 0:
        return math.nan, math.nan, math.nan
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return p, lo, hi


CENSORED = ("rms_distance_error", "std_distance_error", "rms_bearing_error_deg")
"""Errors after capture: for a run that never captured, the error over the whole run is
averaged in (read from its trajectory.csv), so the runs that fail are not left out."""


def whole_run_errors(folder: Path) -> dict[str, float] | None:
    """The :data:`CENSORED` errors over the whole run (from ``folder/trajectory.csv``)."""
    try:
        e_d, e_phi = _columns(folder / "trajectory.csv", ("e_d_true", "e_phi_true")).T
    except (OSError, ValueError):
        return None
    if e_d.size == 0:
        return None
    return {
        "rms_distance_error": float(np.sqrt(np.mean(e_d**2))),
        "std_distance_error": float(np.std(e_d)),
        "rms_bearing_error_deg": float(np.degrees(np.sqrt(np.mean(e_phi**2)))),
    }


def run_lost_time(plan: RunPlan) -> float | None:
    """The run's :func:`~stereotrack.sim.metrics.lost_time` [s] from its trajectory.csv (the
    perception rows' ``est_valid``, the follower's hold time); None if unreadable."""
    try:
        t, valid = _columns(plan.folder / "trajectory.csv", ("t", "est_valid")).T
    except (OSError, ValueError):
        return None
    every = plan.config.rates.perception_every
    return lost_time(t[::every], valid[::every] > 0.5, plan.config.controller.hold_time)


def _columns(path: Path, names: tuple[str, ...]) -> np.ndarray:
    """The named columns of a trajectory.csv, one row per step (OSError, ValueError)."""
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
    cols = [header.index(c) for c in names]
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)


def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


SPLIT_LIMIT = 6
"""Up to this many combinations of the other swept keys, the report shows each combination
separately (a table row and a plot line each, the interval over seeds only); beyond it, pooled."""


def _groups(rows: list[dict], key: str, spec: SweepSpec) -> dict[tuple[str, Any], list[dict]]:
    """ok rows grouped by (series, value of the swept key), in first-seen order. A series is
    the scenario, plus the other swept keys' values when they have at most SPLIT_LIMIT
    combinations (so an interval is over seeds, not over the other keys too)."""
    others = [k for k in spec.grid if k != key]
    combos = math.prod(len(spec.grid[k]) for k in others)
    split = bool(others) and combos <= SPLIT_LIMIT
    groups: dict[tuple[str, Any], list[dict]] = {}
    for r in rows:
        if r["status"] != "ok":
            continue
        label = slug(r["scenario"])
        if split:
            label += ", " + ", ".join(f"{k}={toml_value(r[k])}" for k in others)
        groups.setdefault((label, toml_value(r[key])), []).append(r)
    return groups


def write_report(out: Path, spec: SweepSpec, plans: list[RunPlan], rows: list[dict]) -> None:
    """report.md and plots/ (one PNG per swept key, the range-error plot) in ``out``."""
    plot_dir = out / "plots"
    plot_dir.mkdir(exist_ok=True)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    metrics = REPORT_METRICS
    if any(r.get("identity.wrong_follow_time") is not None for r in ok):
        metrics += IDENTITY_METRICS
    lines = [
        f"# Sweep {spec.path.name}",
        "",
        f"{len(plans)} runs planned, {len(rows)} in results.csv: {len(ok)} ok, "
        f"{len(failed)} failed. Scenarios: {', '.join(spec.scenarios)}; seeds: "
        f"{', '.join(map(str, spec.seeds))}.",
        "",
        "Each cell is the mean over the runs with that value and its 95 % confidence interval "
        f"(percentile bootstrap of the mean, {BOOTSTRAP_RESAMPLES} resamples; it stays within "
        "the range of the values, so a quantity that cannot be negative gets no negative "
        "bound); `capture_rate` is the fraction of runs that captured, with its Wilson "
        "interval. The errors taken after capture (" + ", ".join(CENSORED) + ") include "
        "the runs that never captured, with their error over the whole run instead (marked "
        "`c` with their count): dropping them would make heavy noise look harmless. Where "
        f"the other swept keys have at most {SPLIT_LIMIT} combinations, each combination is a "
        "row of its own (and a line in the plot); beyond that the cells pool over them too. "
        "n counts the runs with a value. `lost_time` [s] is the time the target was lost: "
        "the perception frames without it more than the follower's hold time after it was "
        "last seen (or after the run began: a target never seen is lost for the whole run "
        "but the hold time), times the frame period; the short gaps the hold bridges are "
        "`dropped_frames`, and `lost_events` counts the losses.",
        "",
    ]
    whole: dict[int, dict | None] = {}
    lost: dict[int, float | None] = {}
    plan_of = {p.index: p for p in plans}
    for r in ok:
        if r.get("capture_time") is None:
            whole[r["index"]] = whole_run_errors(out / r["folder"])
        if r["index"] in plan_of:
            lost[r["index"]] = run_lost_time(plan_of[r["index"]])
    for key in spec.grid:
        groups = _groups(rows, key, spec)
        lines += [f"## `{key}`", "", f"![{key}](plots/{slug(key)}.png)", ""]
        lines.append("| runs | " + key + " | capture_rate | " + " | ".join(metrics) + " |")
        lines.append("|---" * (3 + len(metrics)) + "|")
        stats_by_metric: dict[str, dict] = {m: {} for m in ("capture_rate", *metrics)}
        for (scen, value), members in groups.items():
            captured = sum(r.get("capture_time") is not None for r in members)
            rate, lo, hi = wilson_interval(captured, len(members))
            stats_by_metric["capture_rate"][(scen, value)] = (rate, lo, hi)
            cells = [f"{_fmt(rate)} [{_fmt(lo)}, {_fmt(hi)}] ({captured}/{len(members)})"]
            for m in metrics:
                vals, censored = [], 0
                for r in members:
                    v = lost.get(r["index"]) if m == "lost_time" else r[m]
                    if v is None and m in CENSORED and whole.get(r["index"]) is not None:
                        v, censored = whole[r["index"]][m], censored + 1
                    if v is not None:
                        vals.append(v)
                if not vals:
                    cells.append("– (n=0)")
                    continue
                mean, lo, hi = bootstrap_interval(vals)
                stats_by_metric[m][(scen, value)] = (mean, lo, hi)
                mark = f", c={censored}" if censored else ""
                cells.append(f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}] (n={len(vals)}{mark})")
            lines.append(f"| {scen} | {value} | " + " | ".join(cells) + " |")
        lines.append("")
        _plot_key(plot_dir / f"{slug(key)}.png", key, groups, stats_by_metric)

    def badness(r: dict) -> float:
        v = r["rms_distance_error"]
        return math.inf if v is None else v

    worst = sorted(ok, key=lambda r: (-badness(r), r["index"]))[:5]
    lines += ["## Worst runs (by rms_distance_error; never captured counts as worst)", ""]
    lines += ["| run | scenario | seed | params | rms_distance_error | capture_time |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for r in worst:
        params = ", ".join(f"{k}={toml_value(r[k])}" for k in spec.grid)
        lines.append(f"| [{r['folder']}]({r['folder']}/) | {slug(r['scenario'])} | {r['seed']} "
                     f"| {params} | {_fmt(r['rms_distance_error'])} | "
                     f"{_fmt(r['capture_time'])} |")  # fmt: skip
    lines.append("")
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- [{r['folder']}]({r['folder']}/): {r['error']}" for r in failed]
        lines.append("")
    if _plot_range_error(plot_dir / "range_error.png", plans, {r["index"] for r in ok}):
        lines += [
            "## Perception range error against range",
            "",
            "RMS of (estimated − true) range of the valid estimates at the perception rate, "
            "in 0.25 m bins of true range, against the stereo model's σ_Z = Z²σ_d/(f·B) "
            "(f = (height/2)/tan(vfov/2)), one curve per (σ_d, B, f) in the sweep; the runs "
            "with a calibration error (`noise.calib_*`) are left out, their bias being no "
            "part of that model.",
            "",
            "![range error](plots/range_error.png)",
            "",
        ]
    write_text_atomic(out / "report.md", "\n".join(lines))


UNITS = {
    "capture_rate": "fraction of runs, 0–1", "rms_distance_error": "m", "std_distance_error": "m",
    "max_distance_error": "m", "rms_bearing_error_deg": "deg", "valid_fraction": "0–1",
    "lost_time": "s", "lost_events": "count", "dropped_frames": "count",
    "perception.range_rmse": "m",
    "identity.wrong_follow_time": "s",
    "identity.identity_switches": "count", "identity.reacquire_time_max": "s",
    "identity.not_reacquired": "count", "identity.people_collisions": "count",
    "torque_sign_changes_per_s": "1/s", "torque_rate_rms": "N·m/s",
}  # fmt: skip
"""The y-axis unit of each plotted metric."""

FRACTIONS = ("capture_rate", "valid_fraction")
"""Metrics that are fractions: their panels show the whole of [0, 1]."""

PLOT_COLUMNS = 3
"""Panels per row of a swept key's plot (a grid, not a strip of every metric)."""


def axis_label(name: str, unit: str | None) -> str:
    """``name [unit]``, or the bare name when there is no unit (``-`` counts as none)."""
    return f"{name} [{unit}]" if unit and unit != "-" else name


def _plot_key(path: Path, key: str, groups: dict, stats_by_metric: dict) -> None:
    from stereotrack.sim.output.plots import pyplot  # matplotlib is slow to import

    plt = pyplot()
    values = list(dict.fromkeys(v for _, v in groups))
    try:
        xs = {v: float(v) for v in values}
        numeric = True
    except ValueError:
        xs = {v: float(i) for i, v in enumerate(values)}
        numeric = False
    scenarios = list(dict.fromkeys(s for s, _ in groups))
    metrics = list(stats_by_metric)
    cols = min(len(metrics), PLOT_COLUMNS)
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.1 * rows + 0.9), squeeze=False)
    axes = axes.ravel()
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    x_label = axis_label(key, key_unit(key))
    for ax, m in zip(axes, metrics, strict=False):
        drawn = False
        for scen in scenarios:
            pts = [(xs[v], *stats_by_metric[m][(s, v)]) for s, v in groups
                   if s == scen and (s, v) in stats_by_metric[m]]  # fmt: skip
            if not pts:
                continue
            x, mean, lo, hi = (np.array(c, dtype=float) for c in zip(*sorted(pts), strict=True))
            line = ax.plot(x, mean, "o-", lw=1.2, label=scen)[0]
            ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())
            drawn = True
        if not drawn:
            ax.text(0.5, 0.5, "no run has a value", ha="center", va="center", fontsize=8,
                    transform=ax.transAxes, color="0.4")  # fmt: skip
        if m in FRACTIONS:
            ax.set_ylim(-0.03, 1.03)
        ax.set_ylabel(axis_label(m, UNITS.get(m)), fontsize=8)
        ax.set_xlabel(x_label, fontsize=8)
        ax.tick_params(labelsize=7)
        if not numeric:
            ax.set_xticks(list(xs.values()), [str(v)[-16:] for v in values], fontsize=7)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    legend_rows = 0
    if len(scenarios) > 1 and handles:
        ncol = min(len(labels), 2)
        legend_rows = math.ceil(len(labels) / ncol)
        fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    fig.suptitle(f"{key}: mean and 95 % interval (bootstrap; capture rate: Wilson)", fontsize=10)
    bottom = min(0.4, 0.25 * legend_rows / fig.get_figheight())
    top = 1.0 - 0.4 / fig.get_figheight()  # the title's own strip, above the panels
    fig.tight_layout(rect=(0.0, bottom, 1.0, top))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _range_errors(p: RunPlan) -> tuple[np.ndarray, np.ndarray]:
    """True range and range error of the valid estimates at the perception rows of a run."""
    names = ("est_x", "est_y", "true_x", "true_y", "est_valid")
    data = _columns(p.folder / "trajectory.csv", names)[:: p.config.rates.perception_every]
    data = data[data[:, 4] > 0.5]
    true_range = np.hypot(data[:, 2], data[:, 3])
    return true_range, np.hypot(data[:, 0], data[:, 1]) - true_range


def _plot_range_error(path: Path, plans: list[RunPlan], ok: set[int], width: float = 0.25) -> bool:
    """Binned RMS range error per (σ_d, B, f) against the stereo curve, over the runs without
    a calibration error; False if no data."""
    from stereotrack.sim.output.plots import pyplot  # matplotlib is slow to import

    plt = pyplot()

    groups: dict[tuple[float, float, float], list[tuple[np.ndarray, np.ndarray]]] = {}
    for p in plans:
        n = p.config.noise  # a calibration error is a bias the σ_Z model does not predict
        errors = (n.calib_yaw, n.calib_pitch, n.calib_roll, n.calib_cx_offset)
        calibrated = n.calib_baseline_scale == 1.0 and not any(errors)
        if p.index in ok and p.config.perception != "ideal" and calibrated:
            c = p.config
            groups.setdefault((c.noise.sigma_d, c.camera.baseline, c.camera.focal_px), []).append(
                _range_errors(p)
            )
    if not groups:
        return False
    fig, ax = plt.subplots(figsize=(9.0, 4.6))
    drawn = False
    for (sigma_d, baseline, f), parts in sorted(groups.items()):
        z = np.concatenate([a for a, _ in parts])
        err = np.concatenate([b for _, b in parts])
        if not len(z):
            continue
        bins = np.floor(z / width).astype(int)
        centres, rms = [], []
        for b in np.unique(bins):
            sel = bins == b
            if sel.sum() >= 5:
                centres.append((b + 0.5) * width)
                rms.append(math.sqrt(float(np.mean(err[sel] ** 2))))
        if not centres:
            continue
        line = ax.plot(centres, rms, "o", ms=4, label=f"σ_d={sigma_d:g} px, B={baseline:g} m")[0]
        zz = np.linspace(max(0.05, min(centres) - width), max(centres) + width, 100)
        model = StereoErrorModel(focal_px=f, baseline=baseline, sigma_d=sigma_d)
        ax.plot(zz, model.depth_sigma(zz), "-", color=line.get_color(), lw=1,
                label=f"Z²σ_d/(f·B), f={f:.0f} px")  # fmt: skip
        drawn = True
    if not drawn:
        plt.close(fig)
        return False
    ax.set_xlabel("true range Z [m]")
    ax.set_yscale("log")  # the error spans decades (and heavy tails at large σ_d)
    ax.set_ylabel("RMS range error [m]")
    ax.grid(True, alpha=0.3)
    # beside the axes, not on the data (the curves fill the panel)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title("perception range error against range", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
