"""Scenario configurations packed into lane arrays, and the kernel driven over them block by block.

A lane is one model-world run. Its parameters come from the same parameter classes the Python
loop's objects are built from (:func:`pack_robot`, :func:`pack_speed_loop`,
:func:`pack_follower`, :func:`pack_perception`), its random numbers from the generators its run
would own (:func:`stereotrack.sim.build.generators`, then ``NoiseStages.build``): each lane's
normals and uniforms are pre-drawn from its own generators in blocks (``standard_normal(n)``
gives the same numbers as n successive draws) and consumed in the reference's order, so a lane's
numbers never depend on the other lanes. Target positions are evaluated by the paths' own
``positions`` (once per distinct path and block).

:func:`simulate` runs lanes that share :func:`batch_key` to the end and returns each lane's
summary (from running metrics), its rows if asked, and writes each lane's config.toml,
trajectory.csv and summary.json where an output folder is given.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stereotrack.control.fuzzy import FuzzyController
from stereotrack.perception.noise import FrameDrops, Latency
from stereotrack.sim import build, metrics
from stereotrack.sim.config.schema import ScenarioConfig
from stereotrack.sim.engine import laws
from stereotrack.sim.engine.csv import encode, write_rows
from stereotrack.sim.engine.laws import N_COLUMNS, run_block
from stereotrack.sim.engine.pack import (
    pack_follower,
    pack_perception,
    pack_robot,
    pack_speed_loop,
    tables,
)  # fmt: skip
from stereotrack.sim.results import RunResult

BLOCK_STEPS = 1024
"""Control steps per block (of pre-drawn random numbers and target positions)."""
ROW_BYTES = 48 * 2**20
"""At most this much of trajectory rows per block; a block with rows is shortened to fit."""


def unsupported_reason(cfg: ScenarioConfig) -> str | None:
    """Why the kernel cannot run ``cfg`` (None if it can); such runs go through the Python
    loop of :func:`stereotrack.sim.runner.run`, which calls the same compiled laws."""
    if cfg.world != "model":
        return f"world {cfg.world!r} (the kernel is the model world)"
    if cfg.perception not in ("ideal", "noisy"):
        return f"perception {cfg.perception!r} (the kernel has ideal and noisy perception)"
    s = cfg.scene
    if cfg.tracker.enabled or s.people or s.crowd.count or s.room.layout != "none":
        return "people (the tracker, the safety stop and people's paths run in Python)"
    if cfg.filter.enabled:
        return "the Kalman filter (filter.enabled)"
    if cfg.controller.kind != "paper":
        return "a controller of your own (controller.kind)"
    if cfg.noise.image_enabled:
        return "image noise (needs rendered images; the single run reports the error)"
    if cfg.noise.jitter_frames > 0:
        return "camera-rate jitter (noise.jitter_frames)"
    return None


def batch_key(cfg: ScenarioConfig) -> tuple:
    """Runs with equal keys can share a kernel call: the same loop rates, number of control
    steps and fuzzy systems."""
    r = cfg.rates
    n_steps = max(1, round(cfg.duration * r.control))
    return (r.physics, r.control, r.perception, n_steps, cfg.controller.distance_fis,
            cfg.controller.angle_fis)  # fmt: skip


@dataclass
class Lanes:
    """Lanes sharing a :func:`batch_key`, packed, with each lane's generators."""

    cfgs: list[ScenarioConfig]
    p: np.ndarray  # (lanes, N_P)
    s: np.ndarray  # (lanes, N_S)
    a: np.ndarray  # (lanes, N_A)
    hist: np.ndarray  # (lanes, 3, cap): the follower's sightings
    ring: np.ndarray  # (lanes, 3, latency + 1)
    perception_rngs: list[np.random.Generator | None]
    drop_rngs: list[np.random.Generator | None]
    paths: list  # distinct target paths
    lane_target: np.ndarray  # (lanes,) index into paths
    n_steps: int
    every: int
    substeps: int
    control_rate: float
    physics_dt: float
    tables: tuple[np.ndarray, ...] = field(default_factory=tuple)


def lane_generators(
    seed: int, noisy: bool, drops: bool
) -> tuple[np.random.Generator | None, np.random.Generator | None]:
    """The two generators a kernel lane draws from — the noisy perception's and the frame
    drops' (None where unused) — as :func:`stereotrack.sim.build.generators` and
    ``NoiseStages.build`` spawn them (the same seed sequences in the same order), without the
    five generators a lane never draws from (making one costs more than a lane-second)."""
    root = np.random.SeedSequence(seed)
    perception_seq, noise_seq = root.spawn(2)
    _, drop_seq = noise_seq.spawn(2)  # (image, drops); jitter's comes after
    make = lambda seq: np.random.Generator(np.random.PCG64(seq))  # noqa: E731
    return (make(perception_seq) if noisy else None), (make(drop_seq) if drops else None)


def pack(cfgs: Sequence[ScenarioConfig], distance: FuzzyController, angle: FuzzyController):
    """Lanes for configurations that share :func:`batch_key` and are supported."""
    cfgs = list(cfgs)
    lanes = len(cfgs)
    c0 = cfgs[0]
    r0 = c0.rates
    p = np.zeros((lanes, laws.N_P))
    s = laws.new_state(lanes)
    p_rngs: list[np.random.Generator | None] = [None] * lanes
    d_rngs: list[np.random.Generator | None] = [None] * lanes
    keys: dict[str, int] = {}
    paths = []
    lane_target = np.zeros(lanes, dtype=np.int64)
    for i, c in enumerate(cfgs):
        row = p[i]
        pack_robot(row, c.robot, c.rates.physics, c.rates.control)
        pack_speed_loop(row, c.robot, c.controller, 1.0 / c.rates.control)
        pack_follower(row, c.controller)
        n = c.noise
        perception_rng, drop_rng = lane_generators(c.seed, c.perception == "noisy", n.drop_p > 0)
        stages: list = []
        if drop_rng is not None:
            stages.append(FrameDrops(n.drop_p, n.drop_burst_p_stay, drop_rng))
        if n.latency_frames > 0:
            stages.append(Latency(n.latency_frames))
        noisy = None if perception_rng is None else build.noisy_perception(c, perception_rng)
        pack_perception(row, c, noisy, stages)
        p_rngs[i], d_rngs[i] = perception_rng, drop_rng
        row[laws.P_START_X], row[laws.P_START_Y] = c.start.x, c.start.y
        row[laws.P_START_TH] = c.start.theta
        key = repr((c.target, c.scene.sidestep if c.scene.sidestep.enabled else None))
        if key not in keys:
            keys[key] = len(paths)
            paths.append(build.make_target(c))
        lane_target[i] = keys[key]
    s[:, laws.S_X], s[:, laws.S_Y] = p[:, laws.P_START_X], p[:, laws.P_START_Y]
    s[:, laws.S_TH] = p[:, laws.P_START_TH]
    every = r0.perception_every
    # sightings within the last second, plus margin, in a ring of a power of two
    cap = 1 << (int(r0.control / every) + 8 - 1).bit_length()
    ring = int(p[:, laws.P_LATENCY].max(initial=0.0)) + 1
    ring_init = np.full((lanes, 3, ring), math.nan)
    ring_init[:, 2] = 0.0
    return Lanes(
        cfgs=cfgs, p=p, s=s, a=laws.new_metrics(lanes), hist=np.zeros((lanes, 3, cap)),
        ring=ring_init, perception_rngs=p_rngs, drop_rngs=d_rngs, paths=paths,
        lane_target=lane_target, n_steps=max(1, round(c0.duration * r0.control)), every=every,
        substeps=r0.substeps, control_rate=r0.control, physics_dt=1.0 / r0.physics,
        tables=tables(distance, angle),
    )  # fmt: skip


# ---------------------------------------------------------------- running
@dataclass
class Outcome:
    """What :func:`simulate` gives per lane: its summary (None if it failed: re-run it through
    the Python loop for the reference's error) and its rows if they were kept."""

    summaries: list
    data: list
    interrupted: bool
    wall_time: float


def simulate(
    lanes: Lanes,
    out_dirs: Sequence[Path | None] | None = None,
    *,
    keep_data: bool = False,
    stop: Callable[[], bool] = lambda: False,
    progress: Callable[[int], None] | None = None,
) -> Outcome:
    """Run the lanes to the end (or until ``stop()`` between blocks). With ``out_dirs[i]``
    lane i's config.toml, trajectory.csv (streamed block by block) and summary.json are
    written there; ``keep_data`` keeps each lane's rows (an array in COLUMNS order)."""
    n = len(lanes.cfgs)
    dirs = list(out_dirs) if out_dirs is not None else [None] * n
    wants_rows = keep_data or any(d is not None for d in dirs)
    every, n_steps = lanes.every, lanes.n_steps
    block = every * max(1, -(-BLOCK_STEPS // every))
    if wants_rows:  # rows of a block fit ROW_BYTES
        fit = ROW_BYTES // (n * N_COLUMNS * 8)
        block = every * max(1, min(4 * block, fit) // every)
    frames = block // every
    normals = np.zeros((n, 2 * frames + 2))
    uniforms = np.zeros((n, frames))
    for i, rng in enumerate(lanes.perception_rngs):
        if rng is not None:
            normals[i] = rng.standard_normal(normals.shape[1])
    rows = np.empty((n, block, N_COLUMNS)) if wants_rows else np.empty((0, 0, 0))
    streams = {}
    for i, d in enumerate(dirs):
        if d is not None:
            d.mkdir(parents=True, exist_ok=True)
            (d / "config.toml").write_text(lanes.cfgs[i].to_toml(), encoding="utf-8")
            streams[i] = open(d / "trajectory.csv", "wb", buffering=0)
    kept: list[list[np.ndarray]] = [[] for _ in range(n)] if keep_data else []
    p, s, a = lanes.p, lanes.s, lanes.a
    tile = np.zeros((laws.N_T, laws.TILE))
    _load_compiled(lanes, rows, tile)  # a first use in a process loads the kernel: not timed
    wall0 = time.perf_counter()
    k = 0
    try:
        header = True
        while k < n_steps:
            if stop():
                break
            m = min(block, n_steps - k)
            _refill(lanes, normals, uniforms, k > 0)
            times = (np.arange(k, k + m, dtype=np.int64) * lanes.substeps) * lanes.physics_dt
            targets = np.empty((len(lanes.paths), m, 2))
            for j, path in enumerate(lanes.paths):
                targets[j, :, 0], targets[j, :, 1] = path.positions(times)
            run_block(
                p, s, a, lanes.hist, lanes.ring, normals, uniforms, targets, lanes.lane_target,
                k, m, every, lanes.substeps, lanes.control_rate, metrics.CAPTURE_TOLERANCE,
                *lanes.tables, rows, tile,
            )  # fmt: skip
            for i, f in streams.items():
                write_rows(f, rows[i, :m], header)
            header = False
            if keep_data:
                for i in range(n):
                    kept[i].append(rows[i, :m].copy())
            k += m
            if progress is not None:
                progress(m)
    finally:
        for f in streams.values():
            f.close()
    wall = time.perf_counter() - wall0
    interrupted = k < n_steps
    summaries: list = []
    data: list = []
    for i, c in enumerate(lanes.cfgs):
        if s[i, laws.S_FAILED]:
            summaries.append(None)
            data.append(None)
            continue
        summary = metrics.running_summary(
            a[i], control_rate=c.rates.control, seed=c.seed, world=c.world,
            perception_mode=c.perception, d_d=c.controller.d_d, wall_time=wall / n,
            interrupted=interrupted, collisions=None, renderer=None,
        )  # fmt: skip
        if dirs[i] is not None:
            summary.write(dirs[i])
        summaries.append(summary)
        if keep_data:
            data.append(np.concatenate(kept[i]) if kept[i] else np.empty((0, N_COLUMNS)))
        else:
            data.append(None)
    return Outcome(summaries, data, interrupted, wall)


def _load_compiled(lanes: Lanes, rows: np.ndarray, tile: np.ndarray) -> None:
    """Load the compiled kernel (and the row formatter) for these argument types: a call with no
    lanes and no steps (the compile cache's load is what a process pays at its first use)."""
    p0 = lanes.p[:0]
    run_block(
        p0, lanes.s[:0], lanes.a[:0], lanes.hist[:0], lanes.ring[:0], np.zeros((0, 2)),
        np.zeros((0, 1)), np.zeros((1, 1, 2)), lanes.lane_target[:0], 0, 0, lanes.every,
        lanes.substeps, lanes.control_rate, metrics.CAPTURE_TOLERANCE, *lanes.tables, rows[:0],
        tile,
    )  # fmt: skip
    if rows.shape[0]:
        encode(rows[0, :0])


def _refill(lanes: Lanes, normals: np.ndarray, uniforms: np.ndarray, shift: bool) -> None:
    """The next block's random numbers: each noisy lane's unused normals move to the front and
    its own generator draws as many as were used; each dropping lane draws one uniform per
    frame of the block."""
    s = lanes.s
    if shift:
        for i, rng in enumerate(lanes.perception_rngs):
            if rng is None:
                continue
            u = int(s[i, laws.S_USED])
            if u:
                normals[i, :-u] = normals[i, u:]
                normals[i, -u:] = rng.standard_normal(u)
    s[:, laws.S_USED] = 0.0
    for i, rng in enumerate(lanes.drop_rngs):
        if rng is not None:
            uniforms[i] = rng.random(uniforms.shape[1])
    s[:, laws.S_UNIFORM] = 0.0


def run(
    cfgs: Sequence[ScenarioConfig],
    distance: FuzzyController,
    angle: FuzzyController,
    out_dirs: Sequence[Path | None] | None = None,
    **kw,
) -> tuple[list[RunResult | None], Outcome]:
    """Pack and simulate; lane i's :class:`RunResult`, or None where it failed."""
    outcome = simulate(pack(cfgs, distance, angle), out_dirs, **kw)
    results = [
        None if summary is None else RunResult(c, d, summary)
        for c, summary, d in zip(cfgs, outcome.summaries, outcome.data, strict=True)
    ]
    return results, outcome
