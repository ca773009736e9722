"""``stereotrack sweep``: a parameter sweep (many runs, results.csv, report.md); resumable."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from stereotrack.sim.commands.common import check_output_folder, interactive
from stereotrack.sim.errors import EXIT_INTERRUPTED, EXIT_RUNS_FAILED, ConfigError
from stereotrack.sim.sweep.run import run_sweep
from stereotrack.sim.sweep.spec import load_spec, slug


def main_sweep(args: argparse.Namespace) -> int:
    """Run (or finish) a sweep into its output folder and print where its results are."""
    spec = load_spec(args.spec)
    out = args.out or Path("runs") / f"sweep-{slug(spec.path.stem)}"
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {args.workers}")
    if args.scheduler and args.executor != "dask":  # before the folder is made
        raise ConfigError("--scheduler: only with --executor dask")
    check_output_folder(out)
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
            progress=interactive(),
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
        return EXIT_INTERRUPTED
    if failed:
        print(f"{failed} run(s) failed: see the error column of results.csv", file=sys.stderr)
        return EXIT_RUNS_FAILED
    return 0
