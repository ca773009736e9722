"""``stereotrack sweep --executor dask`` against a real cluster: a ``dask scheduler`` and two
``dask worker`` processes started here on 127.0.0.1, one of them killed while the sweep runs.
The sweep must finish with every run in results.csv exactly once, and the same results as a
local sweep of the same spec."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stereotrack.sim.sweep.run import TIMING, run_sweep
from stereotrack.sim.sweep.spec import load_spec

distributed = pytest.importorskip("distributed")

SPEC = """\
scenario = "follow_circle"
world = "model"
perception = "noisy"
duration = 20.0
seeds = [0, 1, 2, 3, 4, 5]
[grid]
"noise.sigma_d" = [0.25, 1.0]
"noise.drop_p" = [0.0, 0.3]
"""
RUNS = 24


def _dask() -> str:
    exe = Path(sys.executable).with_name("dask")
    if not exe.exists():
        found = shutil.which("dask")
        if found is None:
            pytest.skip("the dask command is not installed")
        return found
    return str(exe)


def _results(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(f)]


def _wait_for(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers without nannies (a killed worker stays
    dead), each its own process; their address through the scheduler file."""
    dask = _dask()
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(sched_file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True,
    )]  # fmt: skip
    try:
        _wait_for(sched_file.exists, 60, "the scheduler file")
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                 "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", name],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                start_new_session=True,
            ))  # fmt: skip
        address = json.loads(sched_file.read_text())["address"]
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_worker_killed_mid_sweep_loses_nothing_and_runs_nothing_twice(cluster, tmp_path):
    address, procs = cluster
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC, encoding="utf-8")
    out = tmp_path / "dask"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "stereotrack.sim.cli", "sweep", str(spec_path), "--executor",
         "dask", "--scheduler", address, "--workers", "12", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    results = out / "results.csv"
    _wait_for(lambda: results.exists() and len(_results(results)) >= 1, 300, "a first result")
    assert len(_results(results)) < RUNS, "the sweep finished before the worker could be killed"
    victim = procs[1]
    os.killpg(victim.pid, signal.SIGKILL)
    victim.wait(timeout=20)
    _, stderr = sweep.communicate(timeout=600)
    assert sweep.returncode == 0, stderr[-2000:]
    rows = _results(results)
    assert sorted(int(r["index"]) for r in rows) == list(range(RUNS))  # each run once
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["error"]]
    # the same results as a local sweep of the same spec
    local = tmp_path / "local"
    run_sweep(load_spec(spec_path), local, workers=1, report=False)
    assert rows == _results(local / "results.csv")
    for r in rows:  # and every run's folder holds its finished run
        assert (out / r["folder"] / "summary.json").is_file()
        assert (out / r["folder"] / "trajectory.csv").is_file()
