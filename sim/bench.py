"""``stereotrack bench``: the project's performance figures, each against a baseline measured in
the same run on the same machine.

Every figure is a :class:`Figure` ``{value, baseline, ratio, target, unit}``: ``value`` is what
stereotrack achieves, ``baseline`` what it is compared with (another implementation, real time,
one worker, …, timed here and now), ``ratio`` the comparison the target applies to, and
``target`` the bound from the performance issue (``better`` says which side of it passes).
Absolute times are printed alongside for reference; tests never assert on them (shared
machines are noisy), only on the structure and on what is not a timing (e.g. the fuzzy
systems' largest difference from scikit-fuzzy).

Timings are the best of a few repeats (the minimum is the least noisy estimate of what the code
costs). Figures that depend on the process — peak memory, one-core throughput — are measured in
a fresh child Python process, so what this process has already loaded does not count.

The figures:

``fuzzy_call``
    One scalar evaluation of each shipped fuzzy system (the controllers' table path) against
    ``skfuzzy.control.ControlSystemSimulation.compute()`` on a system built from the same
    ``.fis`` (2001-point universes plus the sets' breakpoints; ``cache=False``, else skfuzzy
    replays repeated inputs). Ratio = skfuzzy time / ours, the worse of the two systems. Also
    the largest difference from skfuzzy over a grid of the input range (501 points plus the
    sets' breakpoints; skfuzzy's array compute costs ~1 ms a point), as a fraction of the
    output span.
``model_world_rtf``
    ``paper_circle``, model world, ideal perception, trajectory.csv written: simulated seconds
    per wall second of the run (the compiled kernel with one lane; its load is ``start_up``'s).
    Baseline: real time (1 s/s). Target ≥ 3000.
``batch_model_world`` (512 lanes; ``--quick``: 256) and ``batch_model_world_4096``
    512 and 4096 noisy ``paper_circle`` runs of 30 s in one compiled kernel call, in a child
    pinned to one core (the second of two calls; the first's figure printed too): simulated
    robot-seconds per wall second, against the numpy lane engine the kernel replaced
    (:mod:`.bench_baseline`, 512 lanes, measured in the same bench run). Target ≥ 10⁵.
``start_up``
    ``stereotrack run paper_circle --world model`` for one control step, from process start to
    exit, with a warm compile cache; baseline: with a cold (empty) one, whose extra time is the
    compile cost of a first use.
``loop_overhead``
    ``follow_circle`` as the single-target case (:data:`PROXY`: the orange proxy in the void,
    the colour detector; PyBullet world, stereo perception, 320×240 at 30 Hz): wall time of the
    whole loop divided by the time spent inside ``render_stereo`` (TinyRenderer on CPU). 1.0
    would mean everything else — matching, detection, triangulation, controllers, physics,
    logging — is free. The real-time factor and the perception share are printed too.
``people_render`` / ``people_loop_rtf``
    ``follow_crowd`` (a furnished room, four dressed walking humanoids; everyone detected from
    stereo geometry and tracked): the render time of its 320×240 pair against follow_circle's
    single-target pair measured in the same run, and its loop's real-time factor (target ≥ 0.5
    on the value; baseline the single-target loop's), with the time per frame inside
    perception, rendering and the rest.
``perception_vs_naive``
    Our pipeline against :mod:`stereotrack.perception.stereo.baseline` (full-frame stock SGBM
    + median over the detected blob) on the same 320×240 frames rendered here, decoded in memory, in
    sequence: the speed-up, and the range bias and RMSE of each against the true centre.
``offline_pairs_per_s``
    ``stereotrack process`` on 640×480 pairs rendered here (PNG on disk, 128 disparities,
    colour detector), in a child process pinned to one core with OpenCV single-threaded;
    baseline: the naive pipeline over the same files. Target ≥ 60 pairs/s.
``sweep_scaling``
    The same small sweep (8 PyBullet runs of 25 s, ideal perception; ``--quick``: 4 of 15 s)
    on the local pool with 2 workers against 1: wall time from the pool's start (worker
    start-up included) to the last result; the report, a fixed serial cost, is left out.
``memory_peak`` / ``memory_growth``
    Peak RSS of the ``follow_circle`` stereo run above (child process; baseline: the RSS of a
    fresh interpreter that has imported stereotrack, pybullet and OpenCV), and the RSS growth
    between simulated minute 1 and minute 10 of a long model-world run with every timing
    stage, the Kalman filter and trajectory.csv streaming on (target ≤ 20 MB). The stereo
    run's own growth between its 10th second and its end is printed alongside.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stereotrack.control.fuzzy import load_fis, shipped_fis_path
from stereotrack.perception.calib import Rectifier
from stereotrack.perception.dataset import Dataset, pipeline_for, process_dataset
from stereotrack.perception.stereo.baseline import NaivePipeline
from stereotrack.perception.stereo.matcher import matcher_for
from stereotrack.perception.stereo.pipeline import PipelineConfig
from stereotrack.sim.batch import batch_throughput, make_lanes, run_batch
from stereotrack.sim.bench_baseline import baseline_throughput
from stereotrack.sim.build import build
from stereotrack.sim.config import load_scenario
from stereotrack.sim.metrics import finite_or_none
from stereotrack.sim.output.recording import FrameRecorder
from stereotrack.sim.runner import run
from stereotrack.sim.sweep.run import run_sweep
from stereotrack.sim.sweep.spec import load_spec

FULL = {
    "fuzzy_calls": 20_000, "skfuzzy_calls": 40, "fuzzy_grid": 501,
    "model_duration": 60.0, "loop_duration": 60.0, "batch_lanes": (512, 4096),
    "batch_duration": 30.0,
    "perception_pairs": 60, "offline_pairs": 30, "sweep_runs": 8, "sweep_duration": 25.0,
    "long_duration": 600.0, "people_duration": 20.0, "smooth_duration": 40.0,
}  # fmt: skip
QUICK = {
    "fuzzy_calls": 5_000, "skfuzzy_calls": 15, "fuzzy_grid": 201,
    "model_duration": 15.0, "loop_duration": 4.0, "batch_lanes": (256,), "batch_duration": 10.0,
    "perception_pairs": 20, "offline_pairs": 12, "sweep_runs": 4, "sweep_duration": 15.0,
    "long_duration": 120.0, "people_duration": 3.0, "smooth_duration": 15.0,
}  # fmt: skip
"""Sizes of the measurements: the full bench takes ≤ 2 minutes here, ``--quick`` ≤ 30 s (with
``--quick`` the long run is 2 minutes and its growth is taken between minute 1 and 2)."""


@dataclass
class Figure:
    """One performance figure (the ``--json`` record is ``value, baseline, ratio, target,
    unit``; the rest is printed)."""

    name: str
    value: float
    baseline: float
    ratio: float
    target: float
    unit: str
    better: str  # "higher" or "lower": which side of ``target`` passes
    what: str  # one line: what value/baseline are
    extra: dict[str, Any] = field(default_factory=dict)
    target_on: str = "ratio"  # the target bounds the "ratio" or the "value" itself

    @property
    def meets(self) -> bool:
        x = self.ratio if self.target_on == "ratio" else self.value
        if not math.isfinite(x):
            return False
        return x >= self.target if self.better == "higher" else x <= self.target

    def record(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in ("value", "baseline", "ratio", "target")}
        d.update(unit=self.unit, better=self.better, target_on=self.target_on, meets=self.meets,
                 what=self.what)  # fmt: skip
        d.update(self.extra)
        return finite_or_none(d)  # JSON has no inf/NaN


def _best(fn, repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls of ``fn`` [s]."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# ------------------------------------------------------------------------------ fuzzy
def bench_fuzzy(n_calls: int, n_sk: int, n_grid: int) -> Figure:
    with warnings.catch_warnings():  # skfuzzy 0.5 calls np.maximum(a, b, out) positionally
        warnings.simplefilter("ignore", DeprecationWarning)
        return _bench_fuzzy(n_calls, n_sk, n_grid)


def _bench_fuzzy(n_calls: int, n_sk: int, n_grid: int) -> Figure:
    from skfuzzy import control as skc  # slow to import: only for this figure

    rng = np.random.default_rng(0)
    per: dict[str, tuple[float, float, float]] = {}
    for name in ("distance", "angle"):
        ctrl = load_fis(shipped_fis_path(name))
        lo, hi = ctrl.input_range
        xs = [float(x) for x in rng.uniform(lo, hi, n_calls)]

        def fast(xs=xs, ctrl=ctrl):
            for x in xs:
                ctrl(x)

        ours = _best(fast, 5) / n_calls
        sim = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001), cache=False)
        sk_xs = [float(x) for x in rng.uniform(lo, hi, n_sk)]

        def skfuzzy_calls(sim=sim, sk_xs=sk_xs, ctrl=ctrl):
            for x in sk_xs:  # cache=False: skfuzzy would otherwise replay repeated inputs
                sim.input[ctrl.input_name] = x
                sim.compute()

        theirs = _best(skfuzzy_calls, 3) / n_sk
        # the grid plus the input sets' breakpoints (where the control curve has its kinks)
        kinks = [p for mf in ctrl.input_mfs for p in mf.params if lo <= p <= hi]
        grid = np.unique(np.concatenate([np.linspace(lo, hi, n_grid), kinks]))
        sim_arr = skc.ControlSystemSimulation(ctrl.to_skfuzzy(2001))
        sim_arr.input[ctrl.input_name] = grid
        sim_arr.compute()
        ref = np.asarray(sim_arr.output[ctrl.output_name])
        span = ctrl.output_range[1] - ctrl.output_range[0]
        diff = float(np.max(np.abs(ctrl(grid) - ref)) / span)
        per[name] = (ours, theirs, diff)
    worst = min(per, key=lambda n: per[n][1] / per[n][0])
    ours, theirs, _ = per[worst]
    extra: dict[str, Any] = {}
    for name, (o, t, d) in per.items():
        extra[f"{name}_us"] = o * 1e6
        extra[f"{name}_skfuzzy_ms"] = t * 1e3
        extra[f"{name}_max_diff_of_span"] = d
    return Figure(
        "fuzzy_call", ours * 1e6, theirs * 1e6, theirs / ours, 1000.0, "us/call", "higher",
        f"fast fuzzy call vs skfuzzy ControlSystemSimulation.compute() ({worst}, the slower)",
        extra,
    )  # fmt: skip


# ------------------------------------------------------------------------------ model world
def bench_model_world(duration: float) -> Figure:
    cfg = load_scenario("paper_circle", [f"duration={duration}"])
    run(build(cfg))  # the compiled kernel loaded once (start-up is its own figure)
    with tempfile.TemporaryDirectory() as tmp:
        walls = []
        for i in range(3):
            walls.append(run(build(cfg), Path(tmp) / f"run{i}").summary.wall_time)
    bare = min(run(build(cfg)).summary.wall_time for _ in range(3))
    rtf = duration / min(walls)
    return Figure(
        "model_world_rtf", rtf, 1.0, rtf, 3000.0, "sim s/wall s", "higher",
        "paper_circle, model world, ideal perception, trajectory.csv written: simulated s per "
        "wall s (baseline: real time)",
        {"without_csv_rtf": duration / bare}, target_on="value",
    )  # fmt: skip


def child_batch(n_lanes: int, duration: float, baseline: bool) -> dict[str, Any]:
    """In a (one-core) child: robot-seconds per wall second of ``n_lanes`` noisy paper_circle
    runs in one batch — the compiled kernel (:func:`.batch.batch_throughput`, the second of two
    calls: the first loads the kernel and touches the memory) or, with ``baseline``, the numpy
    engine it replaced (:mod:`.bench_baseline`)."""
    cfgs = make_lanes(n_lanes, duration)
    if baseline:
        robot_s, wall, _ = baseline_throughput(cfgs)
        return {"robot_s": robot_s, "wall": wall}
    first = batch_throughput(cfgs)
    robot_s, wall = batch_throughput(cfgs)
    return {"robot_s": robot_s, "wall": wall, "first": first[0] / first[1]}


def bench_batch(lane_counts: tuple[int, ...], duration: float) -> list[Figure]:
    """The batched model world on one core against the numpy engine it replaced, run in this
    bench at the first lane count only (that engine keeps every lane's trajectory in memory)."""
    base = _call_child("child_batch", lane_counts[0], duration, True, one_core=True)
    base_rate = base["robot_s"] / base["wall"]
    figures = []
    for n in lane_counts:
        got = _call_child("child_batch", n, duration, False, one_core=True)
        rate = got["robot_s"] / got["wall"]
        name = "batch_model_world" if n == lane_counts[0] else f"batch_model_world_{n}"
        figures.append(Figure(
            name, rate, base_rate, rate / base_rate, 1e5, "robot s/wall s", "higher",
            f"{n} noisy paper_circle runs of {duration:g} s in one compiled kernel call, one "
            f"core, vs the numpy lane engine it replaced ({lane_counts[0]} lanes, same run)",
            {"lanes": n, "first_call": got["first"]}, target_on="value",
        ))  # fmt: skip
    return figures


def _start_up(cache_dir: str | None) -> float:
    """Wall time [s] of ``stereotrack run paper_circle --world model`` for one control step, from
    process start to exit, with numba's cache in ``cache_dir`` (None: the default, warm)."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "run")
        cmd = [sys.executable, "-m", "stereotrack.sim.cli", "run", "paper_circle", "--world",
               "model", "--duration", "0.008", "--no-plots", "--out", out]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, capture_output=True, check=True, timeout=600)
        return time.perf_counter() - t0


def bench_start_up() -> Figure:
    """Start-up of a model-world run with a warm compile cache against a cold one (the compile
    cost a first use pays once)."""
    _start_up(None)  # warm the default cache
    warm = min(_start_up(None) for _ in range(3))
    with tempfile.TemporaryDirectory() as empty:
        cold = _start_up(empty)
    return Figure(
        "start_up", warm, cold, cold - warm, math.inf, "s", "lower",
        "stereotrack run paper_circle --world model (one control step), process start to exit: "
        "warm compile cache vs cold (the difference is the compile time)",
        {"compile_s": cold - warm},
    )  # fmt: skip


# ------------------------------------------------------------------------------ child processes
def _child(code: str, *, one_core: bool = False, timeout: float = 600.0) -> dict[str, Any]:
    """Run ``code`` (which prints one JSON line last) in a fresh interpreter."""
    env = dict(os.environ)
    if one_core:
        env["STEREOTRACK_BENCH_ONE_CORE"] = "1"
    prelude = (
        "import os, json, sys\n"
        "if os.environ.get('STEREOTRACK_BENCH_ONE_CORE'):\n"
        "    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})\n"
        "    import cv2; cv2.setNumThreads(1)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", prelude + code],
        capture_output=True, text=True, env=env, timeout=timeout, check=False,
    )  # fmt: skip
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"bench child failed ({proc.returncode}): {tail[0]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def rss_bytes() -> int:
    """This process's resident set size now [bytes] (Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def peak_rss_bytes() -> int:
    """This process's peak resident set size [bytes]: VmHWM from /proc (``ru_maxrss`` would
    not do in a child: Linux keeps it across exec, so it starts at the parent's RSS)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("/proc/self/status has no VmHWM")


class RssSampler:
    """A run observer that records the RSS at given simulated times (sim seconds)."""

    def __init__(self, times: list[float]) -> None:
        self.times = sorted(times)
        self.samples: dict[float, int] = {}

    def __call__(self, t: float, truth, est) -> None:
        while self.times and t >= self.times[0]:
            self.samples[self.times.pop(0)] = rss_bytes()

    def close(self) -> None:
        pass


PROXY = ["tracker.enabled=false", 'scene.room.layout="none"', 'scene.human.shape="round"']
"""follow_circle as the single-target case (the orange proxy in the white void, the colour
detector): what the single-target figures measure, and the people figure's baseline."""


def child_stereo_loop(
    duration: float, out: str, scenario: str = "follow_circle", proxy: bool = True
) -> dict[str, Any]:
    """In a child: ``scenario`` with stereo perception for ``duration`` s (``proxy``: as the
    single-target case) — the time inside rendering and inside the perception pipeline from
    the world's and the stage's own counters, and the RSS sampled along the way; returns the
    figures (JSON-able)."""

    base = rss_bytes()
    cfg = load_scenario(scenario, [*(PROXY if proxy else []), f"duration={duration}"])
    parts = build(cfg)
    sampler = RssSampler([min(10.0, duration / 2), duration - 1.0 / cfg.rates.perception])
    res = run(parts, Path(out), observers=(sampler,))
    samples = list(sampler.samples.values())
    world, stage = parts.world, parts.perception
    return {
        "wall": res.summary.wall_time, "render": world.render_seconds,
        "frames": world.render_calls, "perception": stage.perception_seconds,
        "duration": duration, "base_rss": base, "peak_rss": peak_rss_bytes(),
        "growth": samples[-1] - samples[0] if samples else 0,
        "renderer": res.summary.renderer,
        "range_rmse": res.summary.flat()["perception.range_rmse"],
    }  # fmt: skip


def child_long_run(duration: float, out: str) -> dict[str, Any]:
    """In a child: a long model-world run with noisy perception, every timing stage, the
    Kalman filter and trajectory.csv streaming; the RSS at minute 1 and at the end."""
    overrides = [
        f"duration={duration}", "perception=noisy", "controller.d_d=1.0",
        "rates.perception=30.0", "noise.latency_frames=2", "noise.drop_p=0.1",
        "noise.jitter_frames=2.0", "filter.enabled=true",
    ]  # fmt: skip
    cfg = load_scenario("paper_circle", overrides)
    sampler = RssSampler([60.0, duration - 1.0])
    run(build(cfg), Path(out), observers=(sampler,))
    s = sampler.samples
    return {"minute1": s[60.0], "end": s[duration - 1.0], "peak": peak_rss_bytes()}


def child_long_people_run(duration: float, out: str) -> dict[str, Any]:
    """In a child: a long model-world run with people (follow_walker, noisy perception, the
    people tracker, people.csv and tracks.csv streamed, the identity block folded); the RSS at
    minute 1 and at the end."""
    overrides = [f"duration={duration}", "world=model", "perception=noisy"]
    cfg = load_scenario("follow_walker", overrides)
    sampler = RssSampler([60.0, duration - 1.0])
    run(build(cfg), Path(out), observers=(sampler,))
    s = sampler.samples
    return {"minute1": s[60.0], "end": s[duration - 1.0], "peak": peak_rss_bytes()}


def child_baseline_rss() -> dict[str, Any]:
    """In a child: the RSS of an interpreter with stereotrack's heavy imports loaded."""
    # imported here on purpose: what they take is what this measures
    import cv2  # noqa: F401

    from stereotrack.sim import runner  # noqa: F401
    from stereotrack.sim.worlds.bullet import p  # noqa: F401

    return {"rss": rss_bytes(), "peak": peak_rss_bytes()}


def _call_child(fn: str, *args: Any, one_core: bool = False) -> dict[str, Any]:
    code = f"from stereotrack.sim.bench import {fn}\nprint(json.dumps({fn}(*{args!r})))\n"
    return _child(code, one_core=one_core)


def bench_loop_and_memory(loop_duration: float, long_duration: float) -> list[Figure]:
    MB = 1024.0 * 1024.0
    with tempfile.TemporaryDirectory() as tmp:
        base = _call_child("child_baseline_rss")
        loop = _call_child("child_stereo_loop", loop_duration, str(Path(tmp) / "loop"))
        long = _call_child("child_long_run", long_duration, str(Path(tmp) / "long"))
        people = _call_child("child_long_people_run", long_duration, str(Path(tmp) / "people"))
    overhead = loop["wall"] / loop["render"]

    def growth(r: dict[str, Any]) -> float:
        return (r["end"] - r["minute1"]) / MB

    worst = max(long, people, key=growth)
    figures = [
        Figure(
            "loop_overhead", loop["wall"], loop["render"], overhead, 1.10, "s", "lower",
            f"follow_circle {loop_duration:g} s, PyBullet + stereo 320x240 @ 30 Hz: loop wall "
            "time / time rendering",
            {
                "rtf": loop["duration"] / loop["wall"],
                "render_ms_per_pair": 1e3 * loop["render"] / max(loop["frames"], 1),
                "perception_ms_per_frame": 1e3 * loop["perception"] / max(loop["frames"], 1),
                "perception_over_render": loop["perception"] / loop["render"],
                "renderer": loop["renderer"], "range_rmse": loop["range_rmse"],
            },
        ),
        Figure(
            "memory_peak", loop["peak_rss"] / MB, base["peak"] / MB,
            loop["peak_rss"] / base["peak"], math.inf, "MB", "lower",
            f"peak RSS of the {loop_duration:g} s stereo run vs an interpreter with the imports",
            {"stereo_run_growth_mb": loop["growth"] / MB},
        ),
        Figure(
            "memory_growth", (worst["end"] - worst["minute1"]) / MB, worst["minute1"] / MB,
            worst["end"] / worst["minute1"], 20.0, "MB", "lower",
            f"RSS growth from minute 1 to the end of a {long_duration / 60:g}-minute model run, "
            "the larger of two: paper_circle (noise stages, KF, CSV streamed) and follow_walker "
            "(people, the tracker, people.csv and tracks.csv streamed); baseline: its RSS at "
            "minute 1",
            {"single_target_growth_mb": growth(long), "people_growth_mb": growth(people)},
            target_on="value",
        ),
    ]  # fmt: skip
    return figures


def bench_people_loop(duration: float) -> list[Figure]:
    """follow_crowd rendered and everyone tracked from stereo geometry, against follow_circle's
    single target (the proxy in the void, the colour detector) in the same run."""
    with tempfile.TemporaryDirectory() as tmp:
        base = _call_child("child_stereo_loop", duration, str(Path(tmp) / "circle"))
        crowd = _call_child(
            "child_stereo_loop", duration, str(Path(tmp) / "crowd"), "follow_crowd", False
        )
    r_crowd = 1e3 * crowd["render"] / max(crowd["frames"], 1)
    r_base = 1e3 * base["render"] / max(base["frames"], 1)
    rtf = crowd["duration"] / crowd["wall"]
    return [
        Figure(
            "people_render", r_crowd, r_base, r_crowd / r_base, math.inf, "ms/pair", "lower",
            "follow_crowd's stereo pair at 320x240 (room, four dressed humanoids) vs "
            "follow_circle's (the proxy in the void)",
        ),
        Figure(
            "people_loop_rtf", rtf, base["duration"] / base["wall"],
            rtf / (base["duration"] / base["wall"]), 0.5, "x", "higher",
            f"follow_crowd {duration:g} s, stereo people detection and tracking: real-time factor "
            "(target on the value); baseline the single-target follow_circle",
            {
                "perception_ms_per_frame": 1e3 * crowd["perception"] / max(crowd["frames"], 1),
                "render_ms_per_pair": r_crowd,
                "other_ms_per_frame": 1e3 * (crowd["wall"] - crowd["render"]
                                             - crowd["perception"]) / max(crowd["frames"], 1),
            },
            target_on="value",
        ),
    ]  # fmt: skip


# ------------------------------------------------------------------------------ offline
def make_dataset(root: Path, n_pairs: int, width: int = 640, height: int = 480) -> Path:
    """Render ``n_pairs`` stereo pairs of follow_circle (the person 1 m ahead and walking
    away, then followed) at ``width``×``height`` into a recorded-dataset folder (what
    ``run --dump-images`` writes); returns that folder."""

    cfg = load_scenario(
        "follow_circle",
        [*PROXY, "perception=ideal", "rates.perception=30.0", f"duration={n_pairs / 30.0}",
         f"camera.width={width}", f"camera.height={height}"],
    )  # fmt: skip
    parts = build(cfg)
    ndisp = 128 if width >= 640 else 64  # the person at 1 m: ~70 px at 640x480, ~35 at 320x240
    recorder = FrameRecorder(root, parts.world, 30.0, dump=True, video=False, ndisp=ndisp)
    run(parts, root / "run", observers=(recorder,))
    return root / "frames"


def _pipelines(dataset, num_disparities: int | None):
    """(rectifier, our pipeline, the naive one, their config) for a dataset, on the same
    geometry; ``num_disparities`` None: the calibration's ndisp, as ``process`` does."""
    cfg = PipelineConfig(matcher=matcher_for("sgbm", dataset.calib.ndisp, num_disparities))
    rectifier = Rectifier(dataset.calib)
    ours = pipeline_for(rectifier, dataset.calib, cfg)
    naive = NaivePipeline(ours.K, ours.baseline, ours.T, cfg, doffs=ours.doffs)
    return rectifier, ours, naive, cfg


def compare_pipelines(
    frames: Path, num_disparities: int | None, repeats: int = 2
) -> dict[str, Any]:
    """Our pipeline against the naive one on the same decoded, rectified frames, in sequence
    (ours predicts each frame's disparity band from the previous estimate, as in the loop):
    seconds per frame (best of ``repeats`` passes) and the range error of each against the
    ground truth (the person's centre)."""

    dataset = Dataset(frames, None)
    rectifier, ours, naive, _ = _pipelines(dataset, num_disparities)
    pairs = [rectifier.rectify(*dataset.load(p)) for p in dataset.pairs]
    truth = [dataset.ground_truth[dataset.frame_index(p)] for p in dataset.pairs]
    out: dict[str, Any] = {"frames": len(pairs)}
    for name, pipe in (("ours", ours), ("naive", naive)):
        best, errors = math.inf, []
        for _ in range(repeats):
            if hasattr(pipe, "reset"):
                pipe.reset()
            t0 = time.perf_counter()
            estimates = [pipe.process(left, right) for left, right in pairs]
            best = min(best, time.perf_counter() - t0)
        for est, gt in zip(estimates, truth, strict=True):
            if est.valid:
                errors.append(math.hypot(est.x, est.y) - math.hypot(gt[1], gt[2]))
        e = np.array(errors)
        out[name] = {
            "s_per_frame": best / len(pairs), "valid": len(errors),
            "range_bias": float(e.mean()) if e.size else math.nan,
            "range_rmse": float(np.sqrt(np.mean(e**2))) if e.size else math.nan,
        }  # fmt: skip
    return out


def bench_perception(n_pairs: int) -> Figure:
    with tempfile.TemporaryDirectory() as tmp:
        frames = make_dataset(Path(tmp), n_pairs, 320, 240)
        got = compare_pipelines(frames, None)
    ours, naive = got["ours"], got["naive"]
    return Figure(
        "perception_vs_naive", 1e3 * ours["s_per_frame"], 1e3 * naive["s_per_frame"],
        naive["s_per_frame"] / ours["s_per_frame"], math.inf, "ms/frame", "higher",
        f"perception per frame vs full-frame stock SGBM + blob median, the same {got['frames']}"
        " rendered 320x240 frames (speed-up; range errors against the true centre)",
        {
            "ours_range_bias_m": ours["range_bias"], "ours_range_rmse_m": ours["range_rmse"],
            "naive_range_bias_m": naive["range_bias"], "naive_range_rmse_m": naive["range_rmse"],
            "ours_valid": ours["valid"], "naive_valid": naive["valid"],
        },
    )  # fmt: skip


def child_offline(frames: str, num_disparities: int | None) -> dict[str, Any]:
    """In a (one-core) child: ``process`` over a dataset (what the CLI runs: PNG decode,
    rectification, estimate, CSV row) and the naive pipeline over the same files; pairs per
    second of each, best of two."""

    dataset = Dataset(Path(frames), None)
    rectifier, _, naive, cfg = _pipelines(dataset, num_disparities)
    best, counts = math.inf, {}
    for _ in range(2):
        t0 = time.perf_counter()
        counts = process_dataset(dataset, cfg, Path(frames) / "estimates.csv")
        best = min(best, time.perf_counter() - t0)
    naive_best, naive_valid = math.inf, 0
    for _ in range(2):
        t0 = time.perf_counter()
        naive_valid = sum(
            naive.process(*rectifier.rectify(*dataset.load(p))).valid for p in dataset.pairs
        )
        naive_best = min(naive_best, time.perf_counter() - t0)
    return {"pairs": counts["frames"], "valid": counts["valid"], "seconds": best,
            "naive_seconds": naive_best, "naive_valid": naive_valid}  # fmt: skip


def bench_offline(n_pairs: int) -> Figure:
    with tempfile.TemporaryDirectory() as tmp:
        frames = make_dataset(Path(tmp), n_pairs)
        got = _call_child("child_offline", str(frames), None, one_core=True)
    rate, naive_rate = got["pairs"] / got["seconds"], got["pairs"] / got["naive_seconds"]
    return Figure(
        "offline_pairs_per_s", rate, naive_rate, rate / naive_rate, 60.0, "pairs/s", "higher",
        "stereotrack process, 640x480 PNG pairs, 128 disparities, one core, vs the naive "
        "pipeline (full-frame stock SGBM + blob median) over the same files",
        {"pairs": got["pairs"], "valid": got["valid"], "naive_valid": got["naive_valid"]},
        target_on="value",
    )  # fmt: skip


# ------------------------------------------------------------------------------ sweeps
def bench_sweep_scaling(n_runs: int, duration: float) -> Figure:

    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "scaling.toml"
        seeds = ", ".join(str(s) for s in range(n_runs))
        spec_path.write_text(
            f'scenario = "follow_circle"\nworld = "pybullet"\nperception = "ideal"\n'
            f"duration = {duration}\nseeds = [{seeds}]\n[grid]\n"
            '"tracker.enabled" = [false]\n"scene.room.layout" = ["none"]\n',
            encoding="utf-8",
        )
        spec = load_spec(spec_path)
        walls = {}
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            t0 = time.perf_counter()
            run_sweep(spec, out, executor="local", workers=workers, progress=False, report=False)
            walls[workers] = time.perf_counter() - t0
            shutil.rmtree(out)
    return Figure(
        "sweep_scaling", walls[2], walls[1], walls[1] / walls[2], 1.8, "s", "higher",
        f"the same sweep ({n_runs} PyBullet runs of {duration:g} s, ideal perception) with 2 "
        "workers vs 1 (wall time, pool start-up included, report excluded)",
    )  # fmt: skip


# ------------------------------------------------------------------------------ driver
def bench_smoothness(duration: float) -> list[Figure]:
    """The torques' smoothness after capture, follow_pace's controller (the smooth maps, the
    feed-forward, smoothed references) against the paper's in the same run: follow_circle in
    the model world with the analytic stereo noise, the single target, three seeds."""
    sets = ['world="model"', 'perception="noisy"', f"duration={duration}",
            "tracker.enabled=false", 'scene.room.layout="none"']  # fmt: skip
    pace = load_scenario("follow_pace").controller
    ours = [f'controller.distance_fis="{pace.distance_fis}"',
            f'controller.angle_fis="{pace.angle_fis}"', "controller.feedforward=true",
            f"controller.reference_tau={pace.reference_tau}"]  # fmt: skip
    cfgs = [load_scenario("follow_circle", [*sets, f"seed={k}", *extra])
            for extra in ([], ours) for k in range(3)]  # fmt: skip
    got = [r.summary for r in run_batch(cfgs)]

    def mean(key: str, part: list) -> float:
        values = [float(getattr(x, key)) for x in part if getattr(x, key) is not None]
        return sum(values) / len(values) if values else math.nan

    paper, follow = got[:3], got[3:]
    flips, flips0 = (
        mean("torque_sign_changes_per_s", follow),
        mean("torque_sign_changes_per_s", paper),
    )
    rate, rate0 = mean("torque_rate_rms", follow), mean("torque_rate_rms", paper)
    extra = {"rms_distance_error": mean("rms_distance_error", follow),
             "rms_distance_error_paper": mean("rms_distance_error", paper),
             "rms_bearing_error_deg": mean("rms_bearing_error_deg", follow),
             "rms_bearing_error_deg_paper": mean("rms_bearing_error_deg", paper)}  # fmt: skip
    what = ("follow_circle, model world, noisy perception, seeds 0-2, after capture: "
            "follow_pace's controller (value) against the paper's (baseline)")  # fmt: skip
    return [
        Figure("torque_sign_changes", flips, flips0, flips / flips0, 0.25, "1/s", "lower",
               "the busier wheel's torque sign changes per second; " + what, extra),
        Figure("torque_rate_rms", rate, rate0, rate / rate0, 0.25, "N·m/s", "lower",
               "RMS of dτ/dt over both wheels; " + what),
    ]  # fmt: skip


def run_bench(quick: bool = False, only: list[str] | None = None, log=print) -> list[Figure]:
    """Measure every figure (or those named in ``only``); ``log`` gets one line per figure."""
    sizes = QUICK if quick else FULL
    steps = {
        "fuzzy_call": lambda: [
            bench_fuzzy(sizes["fuzzy_calls"], sizes["skfuzzy_calls"], sizes["fuzzy_grid"])
        ],
        "model_world_rtf": lambda: [bench_model_world(sizes["model_duration"])],
        "batch_model_world": lambda: bench_batch(sizes["batch_lanes"], sizes["batch_duration"]),
        "start_up": lambda: [bench_start_up()],
        "loop_overhead": lambda: bench_loop_and_memory(
            sizes["loop_duration"], sizes["long_duration"]
        ),
        "people_loop": lambda: bench_people_loop(sizes["people_duration"]),
        "perception_vs_naive": lambda: [bench_perception(sizes["perception_pairs"])],
        "offline_pairs_per_s": lambda: [bench_offline(sizes["offline_pairs"])],
        "sweep_scaling": lambda: [
            bench_sweep_scaling(sizes["sweep_runs"], sizes["sweep_duration"])
        ],
        "smoothness": lambda: bench_smoothness(sizes["smooth_duration"]),
    }
    figures: list[Figure] = []
    for name, step in steps.items():
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        for fig in step():
            figures.append(fig)
            log(format_row(fig) + f"   [{time.perf_counter() - t0:.1f} s]")
    return figures


HEADER = (
    f"{'figure':<20} {'value':>12} {'baseline':>12} {'unit':<13} {'ratio':>9} {'target':>9}  ok"
)


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    return f"{x:.4g}" if abs(x) < 1e5 else f"{x:.3e}"


def format_row(f: Figure) -> str:
    sign = ">=" if f.better == "higher" else "<="
    on = "" if f.target_on == "ratio" else "v"  # "v": the target bounds the value
    target = f"{on}{sign}{_num(f.target)}" if math.isfinite(f.target) else "-"
    ok = ("yes" if f.meets else "NO") if math.isfinite(f.target) else ""
    return (
        f"{f.name:<20} {_num(f.value):>12} {_num(f.baseline):>12} {f.unit:<13} "
        f"{_num(f.ratio):>9} {target:>9}  {ok}"
    )


def format_details(figures: list[Figure]) -> str:
    lines = []
    for f in figures:
        lines.append(f"{f.name}: {f.what}")
        for k, v in f.extra.items():
            lines.append(f"    {k} = {_num(v) if isinstance(v, float) else v}")
    return "\n".join(lines)
