"""The sweep report: report.md with a table per swept key (mean and 95 % interval over seeds),
the worst runs, the failed runs, and plots."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from stereotrack.perception.model import StereoErrorModel
from stereotrack.sim.output.files import write_text_atomic
from stereotrack.sim.sweep.spec import RunPlan, SweepSpec, slug, toml_value

REPORT_METRICS = ("rms_distance_error", "std_distance_error", "max_distance_error",
                  "rms_bearing_error_deg", "valid_fraction", "lost_events",
                  "perception.range_rmse")  # fmt: skip
IDENTITY_METRICS = ("identity.wrong_follow_time", "identity.identity_switches",
                    "identity.reacquire_time_max", "identity.not_reacquired",
                    "identity.people_collisions")  # fmt: skip
"""Reported too when the sweep's runs tracked people."""


def t_interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and the 95 % Student-t confidence interval of the mean (nan bounds for n < 2)."""
    from scipy import stats  # slow to import: only for the report

    a = np.asarray(values, dtype=float)
    mean = float(np.mean(a))
    if len(a) < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.975, len(a) - 1) * np.std(a, ddof=1) / math.sqrt(len(a)))
    return mean, mean - half, mean + half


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
    from stereotrack.sim.output import plots  # noqa: F401  (selects matplotlib's Agg backend)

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
        "(Student t, n − 1 degrees of freedom) over seeds. Where the other swept keys have at "
        f"most {SPLIT_LIMIT} combinations, each combination is a row of its own (and a line in "
        "the plot); beyond that the cells pool over them too. Runs with no value (e.g. never "
        "captured) are left out and n counts the runs used.",
        "",
    ]
    for key in spec.grid:
        groups = _groups(rows, key, spec)
        lines += [f"## `{key}`", "", f"![{key}](plots/{slug(key)}.png)", ""]
        lines.append("| runs | " + key + " | " + " | ".join(metrics) + " |")
        lines.append("|---" * (2 + len(metrics)) + "|")
        stats_by_metric: dict[str, dict] = {m: {} for m in metrics}
        for (scen, value), members in groups.items():
            cells = []
            for m in metrics:
                vals = [r[m] for r in members if r[m] is not None]
                if not vals:
                    cells.append("– (n=0)")
                    continue
                mean, lo, hi = t_interval(vals)
                stats_by_metric[m][(scen, value)] = (mean, lo, hi)
                cells.append(f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}] (n={len(vals)})")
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
            "(f = (height/2)/tan(vfov/2)), one curve per (σ_d, B, f) in the sweep.",
            "",
            "![range error](plots/range_error.png)",
            "",
        ]
    write_text_atomic(out / "report.md", "\n".join(lines))


def _plot_key(path: Path, key: str, groups: dict, stats_by_metric: dict) -> None:
    import matplotlib.pyplot as plt  # slow to import: only when plotting

    values = list(dict.fromkeys(v for _, v in groups))
    try:
        xs = {v: float(v) for v in values}
        numeric = True
    except ValueError:
        xs = {v: float(i) for i, v in enumerate(values)}
        numeric = False
    scenarios = list(dict.fromkeys(s for s, _ in groups))
    metrics = list(stats_by_metric)
    cols = min(len(metrics), len(REPORT_METRICS))
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.4 * rows), squeeze=False)
    axes = axes.ravel()
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    for ax, m in zip(axes, metrics, strict=False):
        for scen in scenarios:
            pts = [(xs[v], *stats_by_metric[m][(s, v)]) for s, v in groups
                   if s == scen and (s, v) in stats_by_metric[m]]  # fmt: skip
            if not pts:
                continue
            x, mean, lo, hi = (np.array(c, dtype=float) for c in zip(*sorted(pts), strict=True))
            ax.plot(x, mean, "o-", lw=1.2, label=scen)
            ax.fill_between(x, lo, hi, alpha=0.2)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel(key, fontsize=8)
        if not numeric:
            ax.set_xticks(list(xs.values()), [str(v)[-16:] for v in values], fontsize=7)
        ax.grid(True, alpha=0.3)
    if len(scenarios) > 1:
        axes[0].legend(fontsize=6)
    fig.suptitle(f"{key}: mean and 95 % t interval", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _range_errors(p: RunPlan) -> tuple[np.ndarray, np.ndarray]:
    """True range and range error of the valid estimates at the perception rows of a run."""
    path = p.folder / "trajectory.csv"
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
    cols = [header.index(c) for c in ("est_x", "est_y", "true_x", "true_y", "est_valid")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    data = data[:: p.config.rates.perception_every]
    data = data[data[:, 4] > 0.5]
    true_range = np.hypot(data[:, 2], data[:, 3])
    return true_range, np.hypot(data[:, 0], data[:, 1]) - true_range


def _plot_range_error(path: Path, plans: list[RunPlan], ok: set[int], width: float = 0.25) -> bool:
    """Binned RMS range error per (σ_d, B, f) against the stereo curve; False if no data."""
    import matplotlib.pyplot as plt  # slow to import: only when plotting

    groups: dict[tuple[float, float, float], list[tuple[np.ndarray, np.ndarray]]] = {}
    for p in plans:
        if p.index in ok and p.config.perception != "ideal":
            c = p.config
            groups.setdefault((c.noise.sigma_d, c.camera.baseline, c.camera.focal_px), []).append(
                _range_errors(p)
            )
    if not groups:
        return False
    fig, ax = plt.subplots(figsize=(6.8, 4.6))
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
    ax.legend(fontsize=7)
    ax.set_title("perception range error against range", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
