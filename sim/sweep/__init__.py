"""Parameter sweeps (``stereotrack sweep SPEC.toml``): many runs of the scenario runner, one
output folder each, in parallel on a local process pool or a Dask cluster.

A spec (TOML) names the scenario(s), optional ``world``/``perception``/``duration`` overrides,
the ``seeds`` and a ``[grid]`` of dotted config keys (the keys ``run --set`` takes), each with a
list of values; the sweep is the cartesian product scenario × grid × seed, in that order. Every
run's resolved config is validated before anything runs.

Output (``--out DIR``): one folder per run, ``NNNN-<scenario>-<hash>`` (index, scenario, the first
8 hex digits of the SHA-256 of the resolved config.toml), holding what ``runner.run`` writes; a
run is finished when its summary.json parses, has the expected keys and is not ``interrupted``.
Re-running a spec into the same DIR skips finished runs and re-runs the others from scratch.
``results.csv`` (rewritten atomically as runs finish; rows sorted by index, so it does not
depend on the executor; timing in the trailing ``wall_time`` column only), ``report.md`` and
``plots/``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import functools
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import shutil
import signal
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from stereotrack.perception.model import StereoErrorModel
from stereotrack.sim.config import ConfigError, ScenarioConfig, load_scenario, read_toml

SPEC_KEYS = ("scenario", "world", "perception", "duration", "seeds", "grid")
WORLDS = ("model", "pybullet")
PERCEPTIONS = ("ideal", "noisy", "stereo")
REQUIRED_SUMMARY = ("rms_distance_error", "rms_bearing_error_deg", "valid_fraction",
                    "lost_events", "perception", "seed", "interrupted")  # fmt: skip
METRICS = (
    "rms_distance_error", "rms_bearing_error_deg", "max_distance_error", "capture_time",
    "mean_distance_error", "std_distance_error", "valid_fraction", "lost_events", "torque_rms",
    "lateral_slip_max", "collisions", "duration",
    "interrupted", "world", "perception_mode", "renderer",
    "perception.range_bias", "perception.range_rmse", "perception.bearing_rmse_deg",
)  # fmt: skip
"""Summary metrics copied into results.csv (``perception.*`` flattened)."""
TIMING = ("wall_time",)
"""The only results.csv columns that differ between repeats of the same sweep."""
REPORT_METRICS = ("rms_distance_error", "std_distance_error", "max_distance_error",
                  "rms_bearing_error_deg", "valid_fraction", "lost_events",
                  "perception.range_rmse")  # fmt: skip
DASK_HINT = "install it: pip install 'stereotrack[dask]'"


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec; ``grid`` keeps the file's key order."""

    path: Path
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]]
    fixed: dict[str, Any]  # world / perception / duration overrides


@dataclass(frozen=True)
class RunPlan:
    """One run: where it goes and its fully resolved config (picklable)."""

    index: int
    scenario: str
    seed: int
    params: dict[str, Any]  # swept key → value
    config: ScenarioConfig
    folder: Path


def _fail(path: Path, key: str, reason: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {reason}")


def load_spec(path: Path | str) -> SweepSpec:
    """Read and strictly validate a sweep spec; problems are ``file: key: reason``."""
    path = Path(path)
    raw = read_toml(path)
    for key in raw:
        if key not in SPEC_KEYS:
            raise _fail(path, key, f"unknown key (expected one of {', '.join(SPEC_KEYS)})")
    scen = raw.get("scenario")
    if scen is None:
        raise _fail(path, "scenario", "missing (a scenario name or path, or a list of them)")
    scenarios = [scen] if isinstance(scen, str) else scen
    if not isinstance(scenarios, list) or not scenarios:
        raise _fail(path, "scenario", f"expected a name or a non-empty list, got {scen!r}")
    for s in scenarios:
        if not isinstance(s, str):
            raise _fail(path, "scenario", f"expected names or paths (strings), got {s!r}")
    # relative scenario paths are taken from the spec's folder when they exist there
    scenarios = [str(path.parent / s) if (path.parent / s).is_file() else s for s in scenarios]
    fixed: dict[str, Any] = {}
    for key, choices in (("world", WORLDS), ("perception", PERCEPTIONS)):
        if key in raw:
            if raw[key] not in choices:
                raise _fail(path, key, f"one of {', '.join(choices)}, got {raw[key]!r}")
            fixed[key] = raw[key]
    if "duration" in raw:
        d = raw["duration"]
        if isinstance(d, bool) or not isinstance(d, int | float) or not (0 < d < math.inf):
            raise _fail(path, "duration", f"a positive number of seconds, got {d!r}")
        fixed["duration"] = float(d)
    seeds = raw.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise _fail(path, "seeds", f"a non-empty list of whole numbers >= 0, got {seeds!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise _fail(path, "seeds", f"whole numbers >= 0, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise _fail(path, "seeds", f"repeated seed in {seeds!r}")
    grid = raw.get("grid", {})
    if not isinstance(grid, dict):
        raise _fail(path, "grid", "a table of dotted config keys, each a list of values")
    for key, values in grid.items():
        where = f"grid.{key}"
        if isinstance(values, dict):
            raise _fail(path, where, 'quote dotted keys ("noise.sigma_d" = [...]), not a table')
        if not isinstance(values, list):
            raise _fail(path, where, f"a list of values, got {values!r}")
        if not values:
            raise _fail(path, where, "empty list (give at least one value)")
        if key in ("seed", *fixed):
            raise _fail(path, where, f"set {key!r} at the top level of the spec, not in [grid]")
    spec = SweepSpec(path, tuple(scenarios), tuple(seeds), dict(grid), fixed)
    for s in spec.scenarios:  # a bad scenario or a bad grid value, named by its key
        base = _overrides(spec.fixed)
        try:
            load_scenario(s, base)
        except ConfigError as exc:
            raise _fail(path, "scenario", str(exc)) from None
        for key, values in spec.grid.items():
            for v in values:
                try:
                    load_scenario(s, [*base, *_overrides({key: v})])
                except ConfigError as exc:
                    raise _fail(path, f"grid.{key} = {_toml_value(v)}", str(exc)) from None
    return spec


def _toml_value(value: Any) -> str:
    """A value as one line of TOML (what ``--set`` parses back)."""
    if isinstance(value, list):
        return "[" + ", ".join(map(_toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return tomli_w.dumps({"v": value}).partition("=")[2].strip()


def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "-_" for c in key) else _toml_value(key)


def _overrides(values: dict[str, Any]) -> list[str]:
    """``--set`` items for dotted keys → values."""
    return [f"{k}={_toml_value(v)}" for k, v in values.items()]


def _slug(scenario: str) -> str:
    stem = Path(scenario).stem if scenario.endswith(".toml") else scenario
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in stem)


def plan(spec: SweepSpec, out: Path) -> list[RunPlan]:
    """Every run of the sweep (scenario × grid × seed), each config resolved and validated."""
    keys = list(spec.grid)
    plans = []
    combos = list(itertools.product(*spec.grid.values()))
    for scenario, combo, seed in itertools.product(spec.scenarios, combos, spec.seeds):
        params = dict(zip(keys, combo, strict=True))
        overrides = _overrides({**spec.fixed, **params, "seed": seed})
        try:
            cfg = load_scenario(scenario, overrides)
        except ConfigError as exc:
            where = ", ".join(f"{k}={_toml_value(v)}" for k, v in params.items())
            raise _fail(spec.path, f"grid ({where})", str(exc)) from None
        digest = hashlib.sha256(cfg.to_toml().encode()).hexdigest()[:8]
        index = len(plans)
        folder = out / f"{index:04d}-{_slug(scenario)}-{digest}"
        plans.append(RunPlan(index, scenario, seed, params, cfg, folder))
    return plans


def read_finished(folder: Path) -> dict | None:
    """The summary of a finished run in ``folder``, or None if it is missing or unfinished."""
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or any(k not in summary for k in REQUIRED_SUMMARY):
        return None
    return None if summary["interrupted"] else summary


def run_one(p: RunPlan) -> dict:
    """Run one plan into its (cleared) folder; never raises: a failure is a ``failed`` row with
    the error's one-line message (the traceback goes to the folder's error.txt)."""
    from stereotrack.sim import runner

    if p.folder.exists():
        shutil.rmtree(p.folder)  # partial files of an unfinished run
    try:
        result = runner.run(p.config, p.folder)
    except Exception as exc:
        return _failed(p, exc)
    return _finished(p, result.summary)


def run_chunk(plans: list[RunPlan], batched: bool = True) -> list[dict]:
    """Run plans together through :func:`.batch.run_batch` (one vectorised pass for those it
    supports, :func:`runner.run` for the others; each run's folder gets exactly what run_one
    would write), or one by one with ``batched=False``. Never raises: a run that fails is a
    ``failed`` row (error.txt in its folder), the others finish; if the batch engine itself
    breaks, the plans run one by one."""
    from stereotrack.sim import batch

    if not batched:
        return [run_one(p) for p in plans]
    for p in plans:
        if p.folder.exists():
            shutil.rmtree(p.folder)  # partial files of an unfinished run
    try:
        results = batch.run_batch(
            [p.config for p in plans],
            [p.folder for p in plans],
            return_exceptions=True,
            keep_data=False,
        )
    except Exception:
        return [run_one(p) for p in plans]
    return [
        _failed(p, r) if isinstance(r, BaseException) else _finished(p, r.summary)
        for p, r in zip(plans, results, strict=True)
    ]


def _finished(p: RunPlan, summary: dict) -> dict:
    summary = json.loads(json.dumps(summary))  # exactly what summary.json holds
    status = "interrupted" if summary["interrupted"] else "ok"
    return _row(p, status, "", summary)


def _failed(p: RunPlan, exc: BaseException) -> dict:
    """A failed run's row; the traceback goes to its folder's error.txt."""
    p.folder.mkdir(parents=True, exist_ok=True)
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    (p.folder / "error.txt").write_text(text, encoding="utf-8")
    message = " ".join(f"{type(exc).__name__}: {exc}".split())
    return _row(p, "failed", message, None)


def _row(p: RunPlan, status: str, error: str, summary: dict | None) -> dict:
    row: dict[str, Any] = {"index": p.index, "scenario": p.scenario, "seed": p.seed}
    row.update(p.params)
    row.update(status=status, error=error)
    flat: dict[str, Any] = {}
    for k, v in (summary or {}).items():
        if isinstance(v, dict):
            flat.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        elif k == "perception":  # null for ideal perception
            flat.update({m: None for m in METRICS if m.startswith("perception.")})
        else:
            flat[k] = v
    row.update({m: flat.get(m) for m in METRICS})
    row["folder"] = p.folder.name
    row["wall_time"] = flat.get("wall_time")
    return row


def columns(spec: SweepSpec) -> list[str]:
    """results.csv's header."""
    return ["index", "scenario", "seed", *spec.grid, "status", "error", *METRICS, "folder",
            *TIMING]  # fmt: skip


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list | dict):
        return _toml_value(v)
    return str(v)


def write_results(path: Path, spec: SweepSpec, rows: list[dict]) -> None:
    """results.csv, rows sorted by run index, written atomically (tmp file + rename)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = columns(spec)
    w.writerow(cols)
    for row in sorted(rows, key=lambda r: r["index"]):
        w.writerow([_cell(row.get(c)) for c in cols])
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(buf.getvalue(), encoding="utf-8")
    tmp.replace(path)


# ---------------------------------------------------------------- executors


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: an idle worker ignores it, a running one stops its
    # run cleanly (runner installs its own handler) and reports it as interrupted.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool:
    """A process pool with the 'spawn' start method (PyBullet/OpenCV dislike fork)."""

    def __init__(self, workers: int) -> None:
        self._pool = cf.ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
        )

    def submit(self, fn, arg, key: str):
        return self._pool.submit(fn, arg)

    def as_completed(self, futures):
        return cf.as_completed(futures)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskPool:
    """Runs on ``distributed.Client(scheduler)``, or on a LocalCluster of single-threaded worker
    processes when no scheduler is given."""

    def __init__(self, workers: int, scheduler: str | None) -> None:
        try:
            import distributed
        except ImportError:
            from stereotrack.sim.cli import UsageError

            msg = f"--executor dask: dask.distributed is not installed; {DASK_HINT}"
            raise UsageError(msg) from None
        self._distributed = distributed
        self._cluster = None
        if scheduler:
            self._client = distributed.Client(scheduler)
        else:
            import dask

            # dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers (and in this
            # process): it doubles the cost of a model-world run, which allocates many small
            # arrays. The sweep's runs hold little memory; keep glibc's default.
            with dask.config.set(
                {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
            ):
                self._cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                )
            self._client = distributed.Client(self._cluster)

    def submit(self, fn, arg, key: str):
        return self._client.submit(fn, arg, key=f"stereotrack-{key}-{os.getpid()}", pure=False)

    def as_completed(self, futures):
        return self._distributed.as_completed(futures)

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None):
    """``local`` (LocalPool) or ``dask`` (DaskPool)."""
    if kind == "dask":
        return DaskPool(workers, scheduler)
    if kind != "local":
        raise ConfigError(f"--executor: 'local' or 'dask', got {kind!r}")
    if scheduler:
        raise ConfigError("--scheduler: only with --executor dask")
    return LocalPool(workers)


# ---------------------------------------------------------------- the sweep

MAX_CHUNK = 256
"""Most runs in one batched task (a batch interrupted loses at most its runs in flight)."""


def tasks(todo: list[RunPlan], workers: int, *, batched: bool = True) -> list[list[RunPlan]]:
    """The units of work: plans that can share a batch (:func:`.batch.batch_key`) in chunks of
    at most :data:`MAX_CHUNK`, about one chunk per worker and group so that the workers stay
    busy; every other plan alone. Chunks keep the plans' index order."""
    from stereotrack.sim import batch

    if not batched:
        return [[p] for p in todo]
    singles: list[list[RunPlan]] = []
    groups: dict[tuple, list[RunPlan]] = {}
    for p in todo:
        if batch.unsupported_reason(p.config) is None:
            groups.setdefault(batch.batch_key(p.config), []).append(p)
        else:
            singles.append([p])
    chunks = []
    for members in groups.values():
        size = max(1, min(MAX_CHUNK, math.ceil(len(members) / max(1, workers))))
        chunks += [members[s : s + size] for s in range(0, len(members), size)]
    return chunks + singles


@dataclass
class SweepOutcome:
    rows: list[dict]
    ran: int
    skipped: int
    interrupted: bool


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
    report: bool = True,
    batch: bool = True,
) -> SweepOutcome:
    """Plan (validating every run), skip finished runs, run the rest, keep results.csv current,
    then write the report. Ctrl-C stops after the runs in flight, keeping what finished.

    With ``batch`` (the default) model-world runs that :mod:`.batch` supports go to the
    workers in chunks that run as one vectorised batch (:func:`tasks`); results.csv and every
    run folder are the same as without (only ``wall_time`` differs)."""
    plans = plan(spec, out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(spec.path, out / "sweep.toml")
    rows: dict[int, dict] = {}
    todo = []
    for p in plans:
        summary = read_finished(p.folder)
        if summary is None:
            todo.append(p)
        else:
            rows[p.index] = _row(p, "ok", "", summary)
    skipped = len(rows)
    results = out / "results.csv"
    write_results(results, spec, list(rows.values()))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plans), initial=skipped, unit="run", desc="sweep", dynamic_ncols=True)
    interrupted = False
    futures: dict = {}
    if todo:
        n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
        pool = make_executor(executor, n, scheduler)
        try:
            run = functools.partial(run_chunk, batched=batch)
            futures = {}
            for task in tasks(todo, n, batched=batch):
                key = f"runs-{task[0].folder.name}-{len(task)}"
                futures[pool.submit(run, task, key)] = task
            for fut in pool.as_completed(list(futures)):
                try:
                    done = fut.result()
                except Exception as exc:  # the worker died (a crash in native code, OOM …)
                    message = " ".join(f"{type(exc).__name__}: {exc}".split())
                    done = [_row(p, "failed", message, None) for p in futures[fut]]
                for row in done:
                    rows[row["index"]] = row
                    interrupted = interrupted or row["status"] == "interrupted"
                write_results(results, spec, list(rows.values()))
                if bar is not None:
                    bar.update(len(done))
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if bar is not None:
                bar.close()
            pool.close()  # waits for the runs in flight (workers ignore SIGINT)
        # runs that finished while the pool wound down (in flight, or already queued to a
        # worker) are kept too, so results.csv matches what is on disk
        for fut, task in futures.items():
            if all(p.index in rows for p in task) or not fut.done() or fut.cancelled():
                continue
            try:
                done = fut.result()
            except Exception:  # runs lost to the interrupt: the next sweep re-runs them
                continue
            for row in done:
                rows.setdefault(row["index"], row)
    all_rows = [rows[i] for i in sorted(rows)]
    write_results(results, spec, all_rows)
    if report:
        write_report(out, spec, plans, all_rows)
    return SweepOutcome(all_rows, len(rows) - skipped, skipped, interrupted)


def main_sweep(args: argparse.Namespace) -> int:
    """``stereotrack sweep`` (args: spec, workers, executor, scheduler, out)."""
    spec = load_spec(args.spec)
    out = args.out or Path("runs") / f"sweep-{_slug(spec.path.stem)}"
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {args.workers}")
    # Ctrl-C stops the sweep after the runs in flight, also when this process was started with
    # SIGINT ignored (a parent that ignores it, e.g. a test runner or a script's background
    # job: Python then installs no KeyboardInterrupt handler), as `stereotrack run` does
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        outcome = run_sweep(
            spec,
            out,
            executor=args.executor,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=sys.stderr.isatty(),
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    failed = sum(r["status"] == "failed" for r in outcome.rows)
    print(
        f"{len(outcome.rows)} runs in {out}: {outcome.ran} ran, {outcome.skipped} already "
        f"finished, {failed} failed; see {out / 'results.csv'} and {out / 'report.md'}"
    )
    if outcome.interrupted:
        print("interrupted: re-run the same command to finish the sweep", file=sys.stderr)
        return 130
    return 0


# ---------------------------------------------------------------- report


def t_interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and the 95 % Student-t confidence interval of the mean (nan bounds for n < 2)."""
    from scipy import stats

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
        label = _slug(r["scenario"])
        if split:
            label += ", " + ", ".join(f"{k}={_toml_value(r[k])}" for k in others)
        groups.setdefault((label, _toml_value(r[key])), []).append(r)
    return groups


def write_report(out: Path, spec: SweepSpec, plans: list[RunPlan], rows: list[dict]) -> None:
    """report.md and plots/ (one PNG per swept key, the range-error plot) in ``out``."""
    from stereotrack.sim.output import plots  # noqa: F401  (selects matplotlib's Agg backend)

    plot_dir = out / "plots"
    plot_dir.mkdir(exist_ok=True)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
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
        lines += [f"## `{key}`", "", f"![{key}](plots/{_slug(key)}.png)", ""]
        lines.append("| runs | " + key + " | " + " | ".join(REPORT_METRICS) + " |")
        lines.append("|---" * (2 + len(REPORT_METRICS)) + "|")
        stats_by_metric: dict[str, dict] = {m: {} for m in REPORT_METRICS}
        for (scen, value), members in groups.items():
            cells = []
            for m in REPORT_METRICS:
                vals = [r[m] for r in members if r[m] is not None]
                if not vals:
                    cells.append("– (n=0)")
                    continue
                mean, lo, hi = t_interval(vals)
                stats_by_metric[m][(scen, value)] = (mean, lo, hi)
                cells.append(f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}] (n={len(vals)})")
            lines.append(f"| {scen} | {value} | " + " | ".join(cells) + " |")
        lines.append("")
        _plot_key(plot_dir / f"{_slug(key)}.png", key, groups, stats_by_metric)

    def badness(r: dict) -> float:
        v = r["rms_distance_error"]
        return math.inf if v is None else v

    worst = sorted(ok, key=lambda r: (-badness(r), r["index"]))[:5]
    lines += ["## Worst runs (by rms_distance_error; never captured counts as worst)", ""]
    lines += ["| run | scenario | seed | params | rms_distance_error | capture_time |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for r in worst:
        params = ", ".join(f"{k}={_toml_value(r[k])}" for k in spec.grid)
        lines.append(f"| [{r['folder']}]({r['folder']}/) | {_slug(r['scenario'])} | {r['seed']} "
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
    tmp = out / "report.md.tmp"
    tmp.write_text("\n".join(lines), encoding="utf-8")
    tmp.replace(out / "report.md")


def _plot_key(path: Path, key: str, groups: dict, stats_by_metric: dict) -> None:
    import matplotlib.pyplot as plt

    values = list(dict.fromkeys(v for _, v in groups))
    try:
        xs = {v: float(v) for v in values}
        numeric = True
    except ValueError:
        xs = {v: float(i) for i, v in enumerate(values)}
        numeric = False
    scenarios = list(dict.fromkeys(s for s, _ in groups))
    fig, axes = plt.subplots(1, len(REPORT_METRICS), figsize=(3.2 * len(REPORT_METRICS), 3.4))
    for ax, m in zip(axes, REPORT_METRICS, strict=True):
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
    import matplotlib.pyplot as plt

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
        model = StereoErrorModel(f, baseline, sigma_d)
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
