"""Parameter sweeps: executors agree, resume, failures, bad specs, the report."""

import csv
import math
import os
import re
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from stereotrack.sim.cli import UsageError
from stereotrack.sim.config import ConfigError
from stereotrack.sim.sweep.executors import make_executor
from stereotrack.sim.sweep.run import TIMING, run_sweep, tasks
from stereotrack.sim.sweep.spec import load_spec, plan

SPEC = """\
scenario = "circle.toml"
world = "model"
perception = "noisy"
duration = 3.0
seeds = [0, 1]
[grid]
"noise.sigma_d" = [0.25, 1.0]
"""


SHIPPED = Path(__file__).parents[2] / "data" / "scenarios"


def write_spec(folder: Path, text: str = SPEC, name: str = "spec.toml") -> Path:
    """The spec, beside ``circle.toml``: follow_circle with the single target (no people
    tracker, no room), which the model world's kernel runs in batches."""
    path = folder / name
    path.write_text(text, encoding="utf-8")
    circle = (SHIPPED / "follow_circle.toml").read_text(encoding="utf-8")
    circle = circle.replace('name = "follow_circle"', 'name = "circle"')
    circle = circle.replace('layout = "room"', 'layout = "none"') + "\n[tracker]\nenabled = false\n"
    (folder / "circle.toml").write_text(circle, encoding="utf-8")
    return path


def read_results(path: Path, drop=TIMING):
    """results.csv without its timing columns, as (header, rows)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, c in enumerate(rows[0]) if c not in drop]
    return [[r[i] for i in keep] for r in rows]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    spec = load_spec(write_spec(folder))
    outcome = run_sweep(spec, folder / "out", workers=2)
    return spec, folder / "out", outcome


def test_local_sweep_runs_every_combination(local_sweep):
    _, out, outcome = local_sweep
    assert (outcome.ran, outcome.skipped, outcome.interrupted) == (4, 0, False)
    rows = read_results(out / "results.csv")
    header, body = rows[0], rows[1:]
    assert header[:4] == ["index", "scenario", "seed", "noise.sigma_d"]
    assert "perception.range_rmse" in header and "wall_time" not in header
    col = {c: i for i, c in enumerate(header)}
    assert [(r[col["seed"]], r[col["noise.sigma_d"]]) for r in body] == [
        ("0", "0.25"), ("1", "0.25"), ("0", "1.0"), ("1", "1.0"),
    ]  # fmt: skip
    assert all(r[col["status"]] == "ok" for r in body)
    for r in body:
        assert (out / r[col["folder"]] / "summary.json").is_file()
        assert (out / r[col["folder"]] / "trajectory.csv").is_file()
    # σ_d = 1 px gives a worse range estimate than 0.25 px; the seeds differ
    rmse = [float(r[col["perception.range_rmse"]]) for r in body]
    assert min(rmse[2:]) > max(rmse[:2])
    assert body[0][col["rms_distance_error"]] != body[1][col["rms_distance_error"]]


def test_dask_cluster_gives_the_same_results(local_sweep, tmp_path):
    pytest.importorskip("distributed")
    spec, out, _ = local_sweep
    outcome = run_sweep(spec, tmp_path / "dask", executor="dask", workers=2, report=False)
    assert outcome.ran == 4
    assert read_results(tmp_path / "dask" / "results.csv") == read_results(out / "results.csv")


def test_same_seeds_same_results_and_timing_is_the_only_difference(local_sweep, tmp_path):
    spec, out, _ = local_sweep
    run_sweep(spec, tmp_path / "again", workers=1, report=False)
    a, b = out / "results.csv", tmp_path / "again" / "results.csv"
    assert read_results(a) == read_results(b)
    assert read_results(a, drop=()) != read_results(b, drop=())  # wall_time differs
    for name in ("0000", "0003"):
        (run_a,) = out.glob(f"{name}-*")
        (run_b,) = (tmp_path / "again").glob(f"{name}-*")
        assert run_a.name == run_b.name
        assert (run_a / "trajectory.csv").read_bytes() == (run_b / "trajectory.csv").read_bytes()


def test_resume_reruns_only_unfinished_runs(tmp_path):
    spec = load_spec(write_spec(tmp_path))
    out = tmp_path / "out"
    run_sweep(spec, out, workers=2, report=False)
    before = read_results(out / "results.csv")
    folders = sorted(p for p in out.iterdir() if p.is_dir())
    mtimes = {p: (p / "summary.json").stat().st_mtime_ns for p in folders}
    victim = folders[2]
    (victim / "summary.json").unlink()
    (victim / "partial.tmp").write_text("left over")
    outcome = run_sweep(spec, out, workers=2, report=False)
    assert (outcome.ran, outcome.skipped) == (1, 3)
    assert not (victim / "partial.tmp").exists()
    for p in folders:
        changed = (p / "summary.json").stat().st_mtime_ns != mtimes[p]
        assert changed == (p == victim), p.name
    assert read_results(out / "results.csv") == before
    # an interrupted run's summary does not count as finished
    summary = folders[0] / "summary.json"
    summary.write_text(summary.read_text().replace('"interrupted": false', '"interrupted": true'))
    assert run_sweep(spec, out, workers=1, report=False).ran == 1


def test_a_failing_run_is_recorded_and_the_others_finish(tmp_path):
    bad = tmp_path / "broken.fis"
    bad.write_text("[System]\nName='broken'\nthis is not a fuzzy system\n")
    spec = load_spec(
        write_spec(
            tmp_path,
            SPEC.split("[grid]")[0] + f'[grid]\n"controller.distance_fis" = '
            f'["distance", "{bad}"]\n',
        )
    )  # the path exists, so the config is valid; reading the .fis fails at run time
    outcome = run_sweep(spec, tmp_path / "out", workers=2)
    status = [(r["index"], r["status"]) for r in outcome.rows]
    assert status == [(0, "ok"), (1, "ok"), (2, "failed"), (3, "failed")]
    failed = outcome.rows[2]
    assert "broken.fis" in failed["error"] and "\n" not in failed["error"]
    assert failed["rms_distance_error"] is None
    assert (tmp_path / "out" / failed["folder"] / "error.txt").is_file()
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Failed runs" in report and failed["folder"] in report


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (SPEC + "\n[extra]\nx = 1\n", "extra: unknown key"),
        (SPEC.replace("[0.25, 1.0]", "[]"), "grid.noise.sigma_d: empty list"),
        (SPEC.replace("[0.25, 1.0]", "0.5"), "grid.noise.sigma_d: a list of values"),
        (SPEC.replace('"circle.toml"', '"no_such_scenario"'), "scenario: "),
        (SPEC.replace("noise.sigma_d", "noise.sigma_dd"), "grid.noise.sigma_dd = 0.25: "),
        (SPEC.replace("[0.25, 1.0]", "[0.25, -1.0]"), "grid.noise.sigma_d = -1.0: "),
        (SPEC.replace("seeds = [0, 1]", "seeds = []"), "seeds: "),
        (SPEC.replace('world = "model"', 'world = "mars"'), "world: "),
        (SPEC + '"seed" = [1, 2]\n', "grid.seed: "),
    ],
)
def test_bad_spec_is_one_line_naming_file_and_key(tmp_path, text, key):
    path = write_spec(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_spec(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}"), message
    assert "\n" not in message


def test_combinations_are_validated_before_anything_runs(tmp_path):
    # each value is valid alone, but control 60 Hz is not a whole multiple of perception 40 Hz
    text = SPEC.split("[grid]")[0] + (
        '[grid]\n"rates.control" = [120.0, 60.0]\n"rates.perception" = [30.0, 40.0]\n'
    )
    spec = load_spec(write_spec(tmp_path, text.replace("seeds = [0, 1]", "seeds = [0]")))
    (tmp_path / "out").mkdir()
    with pytest.raises(
        ConfigError, match=r"spec.toml: grid \(rates.control=60.0, rates.perception=40.0\): "
    ):
        run_sweep(spec, tmp_path / "out")
    assert list((tmp_path / "out").iterdir()) == []


def test_folder_names_are_deterministic(tmp_path):
    spec = load_spec(write_spec(tmp_path))
    a, b = plan(spec, tmp_path), plan(spec, tmp_path / "elsewhere")
    assert [p.folder.name for p in a] == [p.folder.name for p in b]
    assert a[0].folder.name.startswith("0000-circle-")
    assert len({p.folder.name for p in a}) == 4


def test_report_names_every_key_and_has_real_plots(local_sweep):
    spec, out, _ = local_sweep
    report = (out / "report.md").read_text()
    for key in spec.grid:
        assert f"`{key}`" in report
    assert "95 %" in report and "bootstrap" in report and "Wilson" in report
    assert report.count("](0") >= 4  # links to the worst runs' folders
    for name in ("noise_sigma_d.png", "range_error.png"):
        png = out / "plots" / name
        assert f"plots/{name}" in report
        assert png.stat().st_size > 10_000
        image = matplotlib.image.imread(png)
        assert np.std(image[..., :3]) > 0.05  # not a blank canvas


def test_dask_missing_is_a_usage_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(UsageError, match=r"pip install 'stereotrack\[dask\]'"):
        make_executor("dask", 1)


def test_external_dask_scheduler_gives_the_same_results(local_sweep, tmp_path):
    """--scheduler ADDRESS: the runs go to a cluster started elsewhere (here a LocalCluster
    the test starts, reached only through its TCP address)."""
    distributed = pytest.importorskip("distributed")
    spec, out, _ = local_sweep
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        outcome = run_sweep(
            spec, tmp_path / "ext", executor="dask", scheduler=address, report=False
        )
    assert outcome.ran == 4
    assert read_results(tmp_path / "ext" / "results.csv") == read_results(out / "results.csv")


@pytest.mark.slow
def test_ctrl_c_keeps_finished_runs_and_resume_finishes(tmp_path):
    """SIGINT to `stereotrack sweep`: exit 130, every finished run kept (results.csv rows and
    complete summaries, including the runs that were in flight and finished while the pool
    wound down), nothing half-written counted; the same command then finishes the sweep,
    running only what was missing."""
    import signal
    import subprocess
    import time

    spec = write_spec(
        tmp_path,
        'scenario = "follow_circle"\nworld = "pybullet"\nperception = "ideal"\n'
        "duration = 20.0\nseeds = [0, 1, 2, 3, 4, 5, 6, 7]\n[grid]\n",
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "stereotrack.sim.cli", "sweep", str(spec), "--workers", "1",
           "--out", str(out)]  # fmt: skip
    # started with SIGINT ignored, as under some test runners and for a script's background
    # jobs: the sweep must still stop on it (Python installs no KeyboardInterrupt handler then)
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(out.glob("*/summary.json"))) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    finished = [r for r in rows if r["status"] == "ok"]
    assert 2 <= len(finished) < 8
    for r in finished:  # what results.csv calls finished is complete on disk
        assert (out / r["folder"] / "summary.json").is_file()
    on_disk = {p.parent.name for p in out.glob("*/summary.json")}
    assert {r["folder"] for r in finished} == on_disk  # runs that finished while winding down too
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"{len(finished)} already finished" in done.stdout
    with open(out / "results.csv", newline="") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["ok"] * 8


def test_batched_and_unbatched_sweeps_agree(local_sweep, tmp_path):
    spec, out, _ = local_sweep
    plans = plan(spec, out)
    assert [len(t) for t in tasks(plans, 2)] == [2, 2]  # model world: two batches of two
    assert [len(t) for t in tasks(plans, 2, batched=False)] == [1, 1, 1, 1]
    outcome = run_sweep(spec, tmp_path / "single", workers=2, report=False, batch=False)
    assert outcome.ran == 4
    assert read_results(tmp_path / "single" / "results.csv") == read_results(out / "results.csv")
    for p in plans:
        for name in ("config.toml", "trajectory.csv"):
            single = tmp_path / "single" / p.folder.name / name
            assert single.read_bytes() == (out / p.folder.name / name).read_bytes()


def test_report_splits_by_the_other_keys(tmp_path):
    """With few combinations of the other swept keys, each is a row (and a plot line) of its
    own and the interval is over seeds only: the cell is the mean of exactly those runs."""
    text = SPEC.replace("[grid]\n", '[grid]\n"noise.drop_p" = [0.0, 0.2]\n')
    spec = load_spec(write_spec(tmp_path, text))
    out = tmp_path / "out"
    run_sweep(spec, out, workers=1)
    report = (out / "report.md").read_text()
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    section = report.split("## `noise.sigma_d`")[1].split("## ")[0]
    for drop in ("0.0", "0.2"):
        for sigma in ("0.25", "1.0"):
            runs = [r for r in rows if r["noise.drop_p"] == drop and r["noise.sigma_d"] == sigma]
            assert len(runs) == 2  # the two seeds
            mean = np.mean([float(r["valid_fraction"]) for r in runs])
            line = next(
                ln for ln in section.splitlines()
                if f"noise.drop_p={drop} | {sigma} |" in ln
            )  # fmt: skip
            cells = line.split(" | ")
            valid_cell = cells[3 + 4]  # runs, key, capture_rate, REPORT_METRICS (the 5th)
            assert valid_cell.startswith(f"{mean:.4g}") and "(n=2)" in valid_cell


def _children(pid: int) -> set[int]:
    """The pids whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux's")
def test_workers_end_when_the_sweep_is_killed(tmp_path):
    """SIGKILL of the sweep's main process (no handler can run): its workers end too, instead
    of running on re-parented to init."""
    import signal
    import subprocess
    import time

    spec = write_spec(
        tmp_path,
        'scenario = "follow_circle"\nworld = "pybullet"\nperception = "ideal"\n'
        "duration = 600.0\nseeds = [0, 1]\n[grid]\n",
    )
    cmd = [sys.executable, "-m", "stereotrack.sim.cli", "sweep", str(spec), "--workers", "2",
           "--out", str(tmp_path / "out")]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    workers: set[int] = set()
    while time.monotonic() < deadline and len(workers) < 2:
        workers = {
            c for c in _children(proc.pid)
            if b"multiprocessing" in Path(f"/proc/{c}/cmdline").read_bytes()
            and b"resource_tracker" not in Path(f"/proc/{c}/cmdline").read_bytes()
        }  # fmt: skip
        time.sleep(0.1)
    assert len(workers) == 2, "the sweep's workers never started"
    time.sleep(2.0)  # the workers are running their runs now
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:  # do not leave them behind whatever the outcome
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived the sweep"


def test_a_closed_pipe_ends_quietly(tmp_path):
    """`stereotrack scenarios | head -1`: the reader went away; no BrokenPipeError."""
    import subprocess

    proc = subprocess.Popen([sys.executable, "-m", "stereotrack.sim.cli", "scenarios"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    proc.stdout.close()  # before anything is written: every write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and "Traceback" not in err and "Broken" not in err, err


CONSOLE_SCRIPT = [sys.executable, "-c", "import sys; from stereotrack.sim.launch import main; "
                  "sys.exit(main())"]  # fmt: skip
"""What the ``stereotrack`` console script runs."""


def _importing_numpy(pid: int) -> bool:
    """Whether process ``pid`` has loaded numpy's core extension: the console script's own
    imports have begun (Python's start-up before them is the interpreter's, not ours)."""
    try:
        return "_multiarray_umath" in open(f"/proc/{pid}/maps").read()
    except OSError:
        return False


@pytest.mark.parametrize("delay", [0.0, 0.4, 1.0, 3.0])
def test_ctrl_c_at_any_moment_is_one_line(delay, tmp_path):
    """Ctrl-C during start-up (the imports), before the run or in it: exit 130, one line of
    its own on stderr, never a traceback. The delays count from the start of the console
    script's imports, so a loaded machine's slow interpreter start-up does not move them."""
    import signal
    import subprocess
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [*CONSOLE_SCRIPT, "run", "follow_circle", "--duration", "5", "--out", str(out),
         "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120.0
    while not _importing_numpy(proc.pid) and proc.poll() is None:
        assert time.monotonic() < deadline, "the console script never started its imports"
        time.sleep(0.002)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    lines = [x for x in err.splitlines() if not x.startswith("pybullet build time")]
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert len(lines) == 1 and "interrupted" in lines[0], err


def _sweep_process(tmp_path, seeds: int, duration: float, workers: int):
    import signal
    import subprocess

    spec = write_spec(
        tmp_path,
        'scenario = "follow_circle"\nworld = "pybullet"\nperception = "ideal"\n'
        f"duration = {duration}\nseeds = {list(range(seeds))}\n[grid]\n",
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "stereotrack.sim.cli", "sweep", str(spec), "--workers",
           str(workers), "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    return proc, out


def _wait_for(condition, proc, seconds=300.0):
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and proc.poll() is None and not condition():
        time.sleep(0.05)
    return condition()


def test_a_killed_worker_costs_no_run(tmp_path):
    """SIGKILL of one worker mid-sweep: the pool is rebuilt, the runs it took down run again,
    every run finishes and the sweep exits 0."""
    import signal

    proc, out = _sweep_process(tmp_path, seeds=6, duration=4.0, workers=2)
    workers: set[int] = set()

    def started():
        workers.update(
            c for c in _children(proc.pid)
            if b"resource_tracker" not in Path(f"/proc/{c}/cmdline").read_bytes()
            and b"multiprocessing" in Path(f"/proc/{c}/cmdline").read_bytes()
        )  # fmt: skip
        return len(workers) >= 2 and len(list(out.glob("*/summary.json"))) >= 1

    assert _wait_for(started, proc), "the sweep never got going"
    os.kill(min(workers), signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows), rows
    assert len(list(out.glob("*/summary.json"))) == 6 and (out / "report.md").is_file()


@pytest.mark.parametrize("presses", [2, 5])
def test_any_number_of_ctrl_c_stops_the_sweep_and_keeps_what_finished(presses, tmp_path):
    """Ctrl-C pressed again and again while the sweep winds down: it still stops (exit 130),
    results.csv lists every run that finished, report.md is written, and a re-run resumes."""
    import signal
    import time

    proc, out = _sweep_process(tmp_path, seeds=8, duration=6.0, workers=2)
    assert _wait_for(lambda: len(list(out.glob("*/summary.json"))) >= 1, proc)
    for _ in range(presses):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.2)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    with open(out / "results.csv", newline="") as f:
        finished = {r["folder"] for r in csv.DictReader(f) if r["status"] == "ok"}
    assert finished == {p.parent.name for p in out.glob("*/summary.json")
                        if '"interrupted": false' in p.read_text()}  # fmt: skip
    assert 1 <= len(finished) < 8 and (out / "report.md").is_file()


def test_interval_helpers_against_closed_forms():
    from stereotrack.sim.sweep.report import bootstrap_interval, wilson_interval

    # Wilson for 0 of n: [0, z²/(n + z²)]; for n of n: [n/(n + z²), 1]
    z2 = 1.959963984540054**2
    assert wilson_interval(0, 3) == pytest.approx((0.0, 0.0, z2 / (3 + z2)))
    assert wilson_interval(5, 5) == pytest.approx((1.0, 5 / (5 + z2), 1.0))
    rate, lo, hi = wilson_interval(3, 10)
    assert lo < rate == 0.3 < hi and 0 <= lo and hi <= 1
    # a bootstrap interval never leaves the values' range: counts stay >= 0
    mean, lo, hi = bootstrap_interval([0, 0, 0, 0, 4])
    assert mean == 0.8 and 0.0 <= lo <= mean <= hi <= 4.0
    assert bootstrap_interval([2.0, 2.0]) == (2.0, 2.0, 2.0)


def test_runs_that_never_capture_are_counted_not_dropped(tmp_path):
    """A sweep where the robot cannot move at one grid value: that value's capture rate is 0
    with its Wilson interval, its tracking errors are the whole-run errors of its runs (not
    missing), and no interval goes below zero."""
    import re

    spec = write_spec(
        tmp_path,
        'scenario = "paper_circle"\nduration = 20.0\nseeds = [0, 1, 2]\n'
        '[grid]\n"controller.torque_limit" = [1e-6, 10.0]\n',
    )
    out = tmp_path / "out"
    run_sweep(load_spec(spec), out, workers=1)
    report = (out / "report.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| paper_circle |")]
    stuck = next(r for r in rows if "| 1e-06 |" in r)
    moving = next(r for r in rows if "| 10.0 |" in r)
    z2 = 1.959963984540054**2
    assert f"0 [0, {z2 / (3 + z2):.4g}] (0/3)" in stuck
    assert "1 [" in moving and "(3/3)" in moving
    # the stuck runs' RMS error is there, over the whole run, and large
    cells = stuck.split(" | ")
    rms = float(cells[3].split()[0])
    assert "(n=3, c=3)" in cells[3] and rms > 1.0
    bounds = [float(x) for r in rows for x in re.findall(r"\[(-?[\d.e+-]+),", r)]
    assert bounds and min(bounds) >= 0.0


SUPPORT = {"capture_rate": (0.0, 1.0), "valid_fraction": (0.0, 1.0)}
"""The range of the fractions; every other reported quantity (errors, RMS, counts, times,
rates per second) is nonnegative."""


def _support(name: str) -> tuple[float, float]:
    return SUPPORT.get(name, (0.0, math.inf))


def test_report_figures_of_a_sweep_where_some_runs_never_capture(tmp_path, monkeypatch):
    """A real model-world sweep in which heavy disparity noise keeps runs from capturing: the
    report's figures show the capture rate (that of results.csv at each σ_d), and no drawn
    interval — nor any interval in report.md — leaves its quantity's range."""
    import matplotlib.axes

    bands: list[tuple[object, np.ndarray, np.ndarray]] = []
    fill = matplotlib.axes.Axes.fill_between

    def recording(self, x, lo, hi, *args, **kwargs):
        bands.append((self, np.asarray(lo, float), np.asarray(hi, float)))
        return fill(self, x, lo, hi, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "fill_between", recording)
    spec = write_spec(tmp_path, SPEC.replace("duration = 3.0", "duration = 20.0")
                      .replace("seeds = [0, 1]", "seeds = [0, 1, 2]")
                      .replace("[0.25, 1.0]", "[0.25, 8.0]"))  # fmt: skip
    out = tmp_path / "out"
    run_sweep(load_spec(spec), out, workers=1)
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    captured = {v: sum(r["capture_time"] != "" for r in rows if r["noise.sigma_d"] == v)
                for v in ("0.25", "8.0")}  # fmt: skip
    assert captured["0.25"] == 3 and captured["8.0"] < 3, captured  # some never capture
    by_metric: dict[str, list] = {}
    for ax, lo, hi in bands:
        by_metric.setdefault(ax.get_ylabel().split(" [")[0], []).append((ax, lo, hi))
    assert {"capture_rate", "lost_time", "rms_distance_error", "dropped_frames"} <= set(by_metric)
    for name, drawn in by_metric.items():
        low, high = _support(name)
        for _, lo, hi in drawn:
            ok = np.isfinite(lo) & np.isfinite(hi)
            assert np.all(lo[ok] >= low) and np.all(hi[ok] <= high), (name, lo, hi)
    ((ax, _, _),) = by_metric["capture_rate"]
    (line,) = ax.get_lines()
    rate = dict(zip(line.get_xdata(), line.get_ydata(), strict=True))
    assert rate == pytest.approx({0.25: 1.0, 8.0: captured["8.0"] / 3})
    assert ax.get_ylim()[0] <= 0.0 and ax.get_ylim()[1] >= 1.0  # the whole range is shown
    assert (out / "plots" / "noise_sigma_d.png").stat().st_size > 10_000
    # report.md: every "mean [lo, hi]" cell within its column's range
    table = [line.split(" | ") for line in (out / "report.md").read_text().splitlines()
             if line.startswith("| runs |") or line.startswith("| circle |")]  # fmt: skip
    header, cells = table[0], table[1:]
    assert len(cells) == 2
    for row in cells:
        for name, cell in zip(header, row, strict=True):
            bounds = re.match(r"([-\d.e+]+) \[([-\d.e+]+), ([-\d.e+]+)\]", cell)
            if bounds:
                low, high = _support(name.strip("| "))
                mean, lo, hi = map(float, bounds.groups())
                assert low <= lo <= mean <= hi <= high, (name, cell)


def test_lost_time_is_the_time_beyond_the_hold_of_each_gap(tmp_path):
    """A crossing occluder hides the target for width/speed = 0.4 s three times in 20 s: the
    report's lost_time is 3·(0.4 s − hold) to a frame per crossing, the hold's share of each
    gap being bridged (dropped frames, not lost time)."""
    from stereotrack.sim.metrics import lost_time

    spec = write_spec(
        tmp_path,
        SPEC.replace("duration = 3.0", "duration = 20.0").replace("seeds = [0, 1]", "seeds = [0]")
        .split("[grid]")[0] + '[grid]\n"controller.hold_time" = [0.15, 0.25]\n'
        '"scene.crossing.period" = [6.0]\n"scene.crossing.first" = [4.05]\n'
        '"scene.crossing.width" = [0.6]\n"scene.crossing.speed" = [1.5]\n',
    )  # fmt: skip
    out = tmp_path / "out"
    run_sweep(load_spec(spec), out, workers=1)
    report = (out / "report.md").read_text().splitlines()
    header = next(line for line in report if line.startswith("| runs | controller.hold_time"))
    column = header.split(" | ").index("lost_time")
    frame = 1 / 30
    for hold in (0.15, 0.25):
        row = next(r for r in report if r.startswith("| circle") and f" | {hold} | " in r)
        got = float(row.split(" | ")[column].split()[0])
        assert abs(got - 3 * (0.4 - hold)) <= 3 * frame + 1e-9, (hold, got)
    # closed forms: never seen → the whole run but the hold; seen throughout → 0
    t = np.arange(300) * frame
    assert lost_time(t, np.zeros(300, bool), 0.5) == pytest.approx((300 - 16) * frame)
    assert lost_time(t, np.ones(300, bool), 0.5) == 0.0


def test_a_sweep_with_a_failed_run_exits_3_as_its_help_says(tmp_path, capsys):
    """`sweep --help` states the exit statuses; a sweep in which one run failed ends with the
    one it gives for that, and says where the error is."""
    from stereotrack.sim.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "3 some runs failed" in help_text
    bad = tmp_path / "broken.fis"
    bad.write_text("[System]\nName='broken'\nthis is not a fuzzy system\n")
    spec = write_spec(tmp_path, SPEC.replace("seeds = [0, 1]", "seeds = [0]").split("[grid]")[0]
                      + f'[grid]\n"controller.distance_fis" = ["distance", "{bad}"]\n')  # fmt: skip
    assert main(["sweep", str(spec), "--workers", "1", "--out", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err
    assert "1 run(s) failed" in err and "Traceback" not in err
