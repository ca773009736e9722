"""``stereotrack tune pd`` and ``stereotrack tune follow``: particle-swarm tuning into a
resumable output folder (:mod:`stereotrack.sim.tune`)."""

from __future__ import annotations

import argparse
import sys
import time

from tqdm import tqdm

from stereotrack.sim import tune
from stereotrack.sim.commands.common import interactive
from stereotrack.sim.errors import EXIT_INTERRUPTED

ROBOT_FLAGS = ("mass", "inertia", "com_offset", "wheel_radius", "half_axle")
"""RobotParams' fields, also given as ``--robot.FIELD`` (``--set robot.FIELD=…``)."""


def _progress(desc: str):
    """A per-generation tqdm bar on stderr when it is a terminal, else None."""
    if not interactive():
        return None
    return lambda gens: tqdm(gens, unit="gen", desc=desc, leave=False, dynamic_ncols=True)


def _report(problem: tune.Problem, outcome: tune.Outcome, out, wall: float) -> None:
    s = outcome.summary
    base = s["baseline"]
    best = s["best"]
    print(
        f"tune {problem.command}: {s['settings']['population']} particles x "
        f"{outcome.generations} generations, seed {s['settings']['seed']} "
        f"({outcome.ran} evaluated now, {outcome.generations - outcome.ran} replayed from {out})"
    )
    print(f"best cost {s['best_cost']:.6g} (generation {s['best_generation']}):")
    for k, v in best.items():
        was = base["values"].get(k)
        print(f"  {k} = {tune.text(v)}" + ("" if was is None else f"   (was {tune.text(was)})"))
    ratio = base["cost"] / s["best_cost"] if s["best_cost"] > 0 else float("inf")
    print(
        f"{base['what']}: cost {base['cost']:.6g}, {ratio:.4g}x the best; rank "
        f"{base['rank']} of {s['evaluations'] + 1} (the {s['evaluations']} candidates and it)"
    )
    sets = " ".join(f"--set {k}={tune.text(v)}" for k, v in best.items())
    print(f"use: {problem.run_hint} {sets}")
    names = (tune.HISTORY_FILE, tune.BEST_FILE, tune.SUMMARY_FILE, tune.PLOT_FILE, tune.EVAL_FILE)
    print(f"wrote {', '.join(str(out / n) for n in names)}")
    print(f"wall time {wall:.1f} s")


def _run(problem: tune.Problem, args: argparse.Namespace) -> int:
    wall0 = time.perf_counter()
    try:
        outcome = tune.optimise(
            problem, args.out, seed=args.seed, population=args.population,
            generations=args.generations, progress=_progress(f"tune {problem.command}"),
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"stereotrack: interrupted; the finished generations are in {args.out}: re-run the "
            "same command to continue",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    _report(problem, outcome, args.out, time.perf_counter() - wall0)
    return 0


def main_tune_pd(args: argparse.Namespace) -> int:
    """PSO over the PD gains on the step cost (the paper's Fig. 6 experiment)."""
    overrides = list(args.overrides)
    for name in ROBOT_FLAGS:
        value = getattr(args, f"robot.{name}")
        if value is not None:
            overrides.append(f"robot.{name}={value!r}")
    if args.torque_limit is not None:
        overrides.append(f"controller.torque_limit={args.torque_limit!r}")
    problem = tune.pd_problem(overrides, args.v_ref, args.omega_ref, args.duration)
    return _run(problem, args)


def main_tune_follow(args: argparse.Namespace) -> int:
    """PSO over scenario keys on the tracking cost, averaged over seeds."""
    specs = [s for item in args.params for s in item.split(",") if s.strip()]
    problem = tune.follow_problem(args.scenario, specs, list(args.overrides), args.seeds)
    return _run(problem, args)
