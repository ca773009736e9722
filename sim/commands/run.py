"""``stereotrack run`` and ``stereotrack scenarios``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from stereotrack.sim import runner
from stereotrack.sim.build import build
from stereotrack.sim.commands.common import interactive, refuse_existing_run
from stereotrack.sim.commands.export import (
    check_export_targets,
    export_after_run,
    record_frames_for_export,
)
from stereotrack.sim.config import load_scenario, scenario_description, scenario_names
from stereotrack.sim.errors import EXIT_INTERRUPTED, UsageError
from stereotrack.sim.output.recording import FrameRecorder
from stereotrack.sim.sweep.spec import slug

DEFAULT_SCENARIO = "follow_circle"
"""What ``stereotrack run`` runs without a SCENARIO: the robot following the circling person
with stereo perception in the PyBullet world."""

REPORTED = (
    "capture_time", "rms_distance_error", "max_distance_error", "rms_bearing_error_deg",
    "valid_fraction", "lost_events", "dropped_frames", "collisions", "lateral_slip_max",
    "torque_rms", "torque_sign_changes_per_s", "torque_rate_rms", "wall_time",
)  # fmt: skip
"""The summary figures printed after a run (all are in summary.json)."""


NOT_MEASURED = {
    "capture_time": "never (the error did not settle in the band)",
    "rms_distance_error": "- (not captured)",
    "max_distance_error": "- (not captured)",
    "rms_bearing_error_deg": "- (not captured)",
    "torque_sign_changes_per_s": "- (not captured)",
    "torque_rate_rms": "- (not captured)",
    "collisions": "- (the model world has no bodies)",
}
"""What the summary prints for a figure the run has none of."""


def main_run(args: argparse.Namespace) -> int:
    """Run a scenario into a new output folder and print its summary."""
    overrides = list(args.overrides)
    for key in ("world", "perception", "duration", "seed"):
        value = getattr(args, key)
        if value is not None:
            overrides.append(f"{key}={value!r}" if isinstance(value, str) else f"{key}={value}")
    cfg = load_scenario(args.scenario, overrides)
    if (args.dump_images or args.video) and cfg.world != "pybullet":
        raise UsageError("--dump-images/--video need a rendering world (--world pybullet)")
    out = args.out or Path("runs") / f"{slug(cfg.name)}-{time.strftime('%Y%m%d-%H%M%S')}"
    refuse_existing_run(out)
    check_export_targets(args)
    parts = build(cfg)  # validates worlds, perception and .fis files before writing
    observers = ()
    if args.dump_images or args.video:
        out.mkdir(parents=True, exist_ok=True)
        recorder = FrameRecorder(
            out,
            parts.world,
            cfg.rates.perception,
            dump=args.dump_images,
            video=args.video,
            perception=parts.perception,
            ndisp=cfg.stereo.matcher.num_disparities,
        )
        observers = (recorder,)
    export_frames = None
    if (args.mcap or args.rerun) and cfg.world == "pybullet" and not args.dump_images:
        export_frames = record_frames_for_export(out, parts)
        observers = (*observers, export_frames)
    result = runner.run(parts, out, progress=interactive(), observers=observers)
    export_after_run(args, out, export_frames)
    if not args.no_plots:
        from stereotrack.sim.output.plots import plot_run  # matplotlib is slow to import

        plot_run(result, out / "plots")
    s = result.summary
    print(f"{cfg.name}: {cfg.world} world, {cfg.perception} perception, {s.duration:.2f} s")
    for key in REPORTED:
        value = getattr(s, key)
        if value is None:
            value = NOT_MEASURED.get(key, "-")
        print(f"  {key:24s} {value:.4g}" if isinstance(value, float) else f"  {key:24s} {value}")
    if s.perception is not None:
        for key, value in s.flat().items():
            if key.startswith("perception."):
                shown = "-" if value is None else f"{value:.4g}"
                print(f"  {key:24s} {shown}")
    print(f"  output                   {out}")
    if s.interrupted:
        print("interrupted: the output holds the run up to the stop", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def main_scenarios(_args: argparse.Namespace) -> int:
    """List the shipped scenarios, one line each."""
    names = scenario_names()
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:{width}s}  {scenario_description(name)}")
    return 0
