"""Many runs at once: the model-world runs that the compiled kernel covers go through it in
batches of lanes (one kernel call per batch: the same code path as a single run, which is one
lane), every other run through :func:`stereotrack.sim.runner.run`.

Which runs share a batch (:func:`~stereotrack.sim.engine.lanes.batch_key`): those with the same
loop rates, number of control steps and fuzzy systems; every other value may differ lane by
lane. A lane that goes non-finite is re-run singly, so that it fails as its single run fails.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path

from stereotrack.control.fuzzy import FuzzyController, shipped_fis_path
from stereotrack.sim import build, runner
from stereotrack.sim.config import ScenarioConfig, load_scenario
from stereotrack.sim.engine import lanes as engine
from stereotrack.sim.engine.lanes import batch_key, unsupported_reason
from stereotrack.sim.stop import sigint_flag

__all__ = ["batch_key", "batch_throughput", "make_lanes", "run_batch", "unsupported_reason"]

MAX_LANES = 4096
"""Lanes per kernel call at most (their state, random buffers and sightings stay small)."""

_CONTROLLERS: dict[tuple, FuzzyController] = {}


def _controller(spec: str, key: str) -> FuzzyController:
    """build.load_controller, kept per (file, size, mtime) in this process: building a fast
    table costs as much as many lane-seconds."""
    path = Path(spec)
    if not path.is_file():
        try:
            path = shipped_fis_path(spec)
        except ValueError:
            return build.load_controller(spec, key)  # raises the single run's error
    st = path.stat()
    ident = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if ident not in _CONTROLLERS:
        _CONTROLLERS[ident] = build.load_controller(str(path), key)
    return _CONTROLLERS[ident]


def _single(cfg: ScenarioConfig, out_dir: Path | None, keep: bool, return_exceptions: bool):
    try:
        return runner.run(build.build(cfg), out_dir, keep_trajectory=keep)
    except Exception as exc:
        if not return_exceptions:
            raise
        return exc


def run_batch(
    cfgs: Sequence[ScenarioConfig],
    out_dirs: Sequence[Path | None] | None = None,
    *,
    return_exceptions: bool = False,
    keep_data: bool = False,
    max_lanes: int | None = None,
) -> list:
    """Run many scenarios; the result of run i is ``runner.run(build(cfgs[i]), out_dirs[i])``'s
    (its summary's ``wall_time`` is its share of its batch's), with the same files in
    ``out_dirs[i]`` (None: write nothing). ``keep_data`` keeps each trajectory in
    ``RunResult.data``. With ``return_exceptions`` a failing run's exception takes its place in
    the list (the others finish either way before one is raised). ``max_lanes``: lanes per
    kernel call (default :data:`MAX_LANES`)."""
    cfgs = list(cfgs)
    dirs = list(out_dirs) if out_dirs is not None else [None] * len(cfgs)
    if len(dirs) != len(cfgs):
        raise ValueError(f"run_batch: {len(cfgs)} configs but {len(dirs)} output folders")
    results: list = [None] * len(cfgs)
    groups: dict[tuple, list[int]] = {}
    for i, cfg in enumerate(cfgs):
        if unsupported_reason(cfg) is None:
            groups.setdefault(batch_key(cfg), []).append(i)
        else:
            results[i] = _single(cfg, dirs[i], keep_data, True)
    per_call = max(1, max_lanes or MAX_LANES)
    with sigint_flag() as stop:
        for members in groups.values():
            try:
                c = cfgs[members[0]].controller
                distance = _controller(c.distance_fis, "distance_fis")
                angle = _controller(c.angle_fis, "angle_fis")
            except Exception:  # a bad .fis: every member fails as its single run does
                for i in members:
                    results[i] = _single(cfgs[i], dirs[i], keep_data, True)
                continue
            for s in range(0, len(members), per_call):
                part = members[s : s + per_call]
                got, _ = engine.run(
                    [cfgs[i] for i in part], distance, angle, [dirs[i] for i in part],
                    keep_data=keep_data, stop=lambda: bool(stop),
                )  # fmt: skip
                for i, r in zip(part, got, strict=True):
                    if r is None:  # went non-finite: fail as the single run fails
                        results[i] = _single(cfgs[i], dirs[i], keep_data, True)
                    else:
                        if dirs[i] is not None:
                            r.trajectory = dirs[i] / "trajectory.csv"
                        results[i] = r
    if not return_exceptions:
        for r in results:
            if isinstance(r, BaseException):
                raise r
    return results


def make_lanes(n_lanes: int, duration: float, scenario: str = "paper_circle",
               perception: str = "noisy") -> list[ScenarioConfig]:  # fmt: skip
    """The bench's batch: ``n_lanes`` runs of a shipped scenario in the model world, seeds
    0…n−1 and σ_d varied over the lanes."""
    overrides = [f'perception="{perception}"', f"duration={float(duration)!r}", 'world="model"']
    base = load_scenario(scenario, overrides)
    return [
        base.model_copy(update={"seed": i, "noise": dataclasses.replace(
            base.noise, sigma_d=0.25 + 0.01 * (i % 50))})
        for i in range(n_lanes)
    ]  # fmt: skip


def batch_throughput(cfgs: Sequence[ScenarioConfig]) -> tuple[float, float]:
    """(simulated robot-seconds, wall seconds) of one :func:`run_batch` call over ``cfgs``
    writing no files — what ``stereotrack bench`` reports as robot-s per wall-second. The wall
    time covers the whole call (packing, kernel, summaries), not the fuzzy tables' build."""
    c = cfgs[0].controller
    _controller(c.distance_fis, "distance_fis")
    _controller(c.angle_fis, "angle_fis")
    wall0 = time.perf_counter()
    results = run_batch(cfgs)
    wall = time.perf_counter() - wall0
    return sum(r.summary.duration for r in results), wall
