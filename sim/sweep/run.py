"""Running a sweep: plan, skip what finished, run the rest on an executor (model-world runs in
batched chunks), keep results.csv current, then write the report.

Output (``--out DIR``): one folder per run, ``NNNN-<scenario>-<hash>`` (index, scenario, the first
8 hex digits of the SHA-256 of the resolved config.toml), holding what a run writes; a run is
finished when its summary.json parses and is not ``interrupted``. Re-running a spec into the
same DIR skips finished runs and re-runs the others from scratch. ``results.csv`` is rewritten
atomically as runs finish, rows sorted by index (so it does not depend on the executor), timing
in the trailing ``wall_time`` column only.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import functools
import io
import json
import math
import os
import shutil
import signal
import traceback
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from stereotrack.sim import batch, runner
from stereotrack.sim.build import build
from stereotrack.sim.output.files import write_text_atomic
from stereotrack.sim.results import IdentitySummary, PerceptionSummary, RunSummary
from stereotrack.sim.sweep.executors import make_executor
from stereotrack.sim.sweep.report import write_report
from stereotrack.sim.sweep.spec import RunPlan, SweepSpec, plan, toml_value

METRICS = tuple(k for k in RunSummary.__dataclass_fields__ if k not in ("seed", "wall_time", "d_d"))
_FLAT = {
    "perception": [f"perception.{f.name}" for f in dataclasses.fields(PerceptionSummary)],
    "identity": [
        *(
            f"identity.{f.name}"
            for f in dataclasses.fields(IdentitySummary)
            if f.name != "reacquire_times"
        ),
        "identity.reacquire_time_max",
    ],
}
METRICS = tuple(k for name in METRICS for k in _FLAT.get(name, [name]))
"""Summary figures copied into results.csv (``perception.*`` and ``identity.*`` flattened as
:meth:`RunSummary.flat` names them), in RunSummary's order."""
TIMING = ("wall_time",)
"""The only results.csv columns that differ between repeats of the same sweep."""


def read_finished(folder: Path) -> RunSummary | None:
    """The summary of a finished run in ``folder``, or None if it is missing or unfinished."""
    try:
        summary = RunSummary.read(folder / "summary.json")
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return None if summary.interrupted else summary


DISK_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
"""A write that fails with one of these is the machine's fault, not the run's: the sweep stops
(the runs after it would fail the same way) and says which file could not be written."""


def disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is a write that failed for want of space (or a file-size limit)."""
    return isinstance(exc, OSError) and exc.errno in DISK_FULL


def run_one(p: RunPlan) -> dict:
    """Run one plan into its (cleared) folder; a failure is a ``failed`` row with the error's
    one-line message (the traceback goes to the folder's error.txt), except a full disk,
    which is raised (:data:`DISK_FULL`)."""
    if p.folder.exists():
        shutil.rmtree(p.folder)  # partial files of an unfinished run
    try:
        result = runner.run(build(p.config), p.folder)
    except Exception as exc:
        if disk_full(exc):
            raise
        return _failed(p, exc)
    return _finished(p, result.summary)


def run_chunk(plans: list[RunPlan], batched: bool = True) -> list[dict]:
    """Run plans together through :func:`~stereotrack.sim.batch.run_batch` (one vectorised
    pass for those it supports, one by one for the others; each run's folder gets exactly
    what :func:`run_one` would write), or one by one with ``batched=False``. A run that fails
    is a ``failed`` row (error.txt in its folder), the others finish; if the batch engine
    itself breaks, the plans run one by one. A full disk is raised."""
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
    except Exception as exc:
        if disk_full(exc):
            raise
        return [run_one(p) for p in plans]
    for r in results:
        if disk_full(r):
            raise r
    return [
        _failed(p, r) if isinstance(r, BaseException) else _finished(p, r.summary)
        for p, r in zip(plans, results, strict=True)
    ]


def _finished(p: RunPlan, summary: RunSummary) -> dict:
    # exactly what summary.json holds
    summary = RunSummary.from_json(json.loads(json.dumps(summary.to_json())))
    status = "interrupted" if summary.interrupted else "ok"
    return _row(p, status, "", summary)


def _failed(p: RunPlan, exc: BaseException) -> dict:
    """A failed run's row; the traceback goes to its folder's error.txt."""
    p.folder.mkdir(parents=True, exist_ok=True)
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    (p.folder / "error.txt").write_text(text, encoding="utf-8")
    message = " ".join(f"{type(exc).__name__}: {exc}".split())
    return _row(p, "failed", message, None)


def _row(p: RunPlan, status: str, error: str, summary: RunSummary | None) -> dict:
    row: dict[str, Any] = {"index": p.index, "scenario": p.scenario, "seed": p.seed}
    row.update(p.params)
    row.update(status=status, error=error)
    flat = summary.flat() if summary is not None else {}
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
        return toml_value(v)
    return str(v)


def write_results(path: Path, spec: SweepSpec, rows: list[dict]) -> None:
    """results.csv, rows sorted by run index, written atomically (tmp file + rename)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = columns(spec)
    w.writerow(cols)
    for row in sorted(rows, key=lambda r: r["index"]):
        w.writerow([_cell(row.get(c)) for c in cols])
    write_text_atomic(path, buf.getvalue())


MAX_CHUNK = 256
"""Most runs in one batched task (a batch interrupted loses at most its runs in flight)."""


def tasks(todo: list[RunPlan], workers: int, *, batched: bool = True) -> list[list[RunPlan]]:
    """The units of work: plans that can share a batch (``batch.batch_key``) in chunks of
    at most :data:`MAX_CHUNK`, about one chunk per worker and group so that the workers stay
    busy; every other plan alone. Chunks keep the plans' index order."""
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


def _hold_sigint() -> Any:
    """Ignore further Ctrl-C while a pool winds down (a second one inside the executor's
    shutdown would hang it); returns what to restore, or None off the main thread."""
    try:
        return signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        return None


def _run_tasks(todo, executor, n, scheduler, batched, record, rows) -> list[list[RunPlan]]:
    """Run tasks on a new pool of ``n`` workers, passing each finished task's rows to
    ``record``; returns the tasks lost to a dead worker (BrokenProcessPool). Ctrl-C stops
    after the runs in flight, whose rows are recorded too, and is raised again."""
    pool = make_executor(executor, n, scheduler)
    run = functools.partial(run_chunk, batched=batched)
    futures = {}
    broken: list[list[RunPlan]] = []
    stopped = False
    try:
        for task in todo:
            key = f"runs-{task[0].folder.name}-{len(task)}"
            futures[pool.submit(run, task, key)] = task
        for fut in pool.as_completed(list(futures)):
            try:
                done = fut.result()
            except BrokenProcessPool:
                broken.append(futures[fut])
                continue
            except Exception as exc:  # a worker that failed otherwise (Dask: it died)
                if disk_full(exc):
                    raise
                message = " ".join(f"{type(exc).__name__}: {exc}".split())
                done = [_row(p, "failed", message, None) for p in futures[fut]]
            record(done)
    except KeyboardInterrupt:
        stopped = True
    finally:  # also on a full disk: the pool stops, what finished is recorded
        previous = _hold_sigint()
        try:
            pool.close()  # waits for the runs in flight (they stop on the Ctrl-C too)
            # runs that finished while the pool wound down are kept, so results.csv matches
            # what is on disk
            for fut, task in futures.items():
                if all(p.index in rows for p in task) or not fut.done() or fut.cancelled():
                    continue
                try:
                    done = fut.result()
                except Exception:  # lost to the interrupt (or the disk): re-run next time
                    continue
                record([r for r in done if r["index"] not in rows])
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
    if stopped:
        raise KeyboardInterrupt
    return broken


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
    then write the report. Ctrl-C stops after the runs in flight, keeping what finished. A
    full disk stops the sweep the same way (results.csv and the report for what finished, as
    far as they fit) and is raised: the runs it stopped run when the sweep is run again.

    With ``batch`` (the default) model-world runs that the batch engine supports go to the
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
        bar = tqdm(total=len(plans), initial=skipped, unit="run", desc="sweep", dynamic_ncols=True)
    interrupted = False
    full: OSError | None = None
    if todo:
        n = max(1, min(workers or os.cpu_count() or 1, len(todo)))

        def record(done: list[dict]) -> None:
            nonlocal interrupted
            for row in done:
                rows[row["index"]] = row
                interrupted = interrupted or row["status"] == "interrupted"
            write_results(results, spec, list(rows.values()))
            if bar is not None:
                bar.update(len(done))

        try:
            suspects = _run_tasks(tasks(todo, n, batched=batch), executor, n, scheduler, batch,
                                  record, rows)  # fmt: skip
            # a worker died (a crash in native code, the OOM killer, a kill) and took the
            # pool's pending tasks with it: they run again in a fresh pool; the ones lost
            # again run each alone, so only a task that kills its own worker is marked failed
            if suspects:
                suspects = _run_tasks(suspects, executor, n, scheduler, batch, record, rows)
            for task in suspects:
                for t in _run_tasks([task], executor, 1, scheduler, batch, record, rows):
                    message = "the worker process died while running it"
                    record([_row(q, "failed", message, None) for q in t])
        except KeyboardInterrupt:
            interrupted = True
        except OSError as exc:
            if not disk_full(exc):
                raise
            full = exc
        finally:
            if bar is not None:
                bar.close()
    all_rows = [rows[i] for i in sorted(rows)]
    previous = _hold_sigint()  # a Ctrl-C now would leave the report unwritten
    try:
        write_results(results, spec, all_rows)
        if report:
            write_report(out, spec, plans, all_rows)
    except OSError as exc:
        if full is None or not disk_full(exc):
            raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if full is not None:  # the runs not yet recorded run on the next sweep
        raise full
    return SweepOutcome(all_rows, len(rows) - skipped, skipped, interrupted)
