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
from stereotrack.sim.config import (
    load_scenario,
    scenario_description,
    scenario_names,
    scenario_path,
)
from stereotrack.sim.config.load import blame
from stereotrack.sim.errors import EXIT_INTERRUPTED, ConfigError, DivergedError, UsageError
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


UNSTABLE = ("robot.", "controller.k", "rates.")
"""The keys whose --set items a diverged run names (the robot, the PD gains, the rates)."""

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
    labels = {}  # the options that became overrides, named as the user typed them
    for key in ("world", "perception", "duration", "seed"):
        value = getattr(args, key)
        if value is not None:
            item = f"{key}={value!r}" if isinstance(value, str) else f"{key}={value}"
            overrides.append(item)
            labels[item] = f"--{key} {value}"
    cfg = load_scenario(args.scenario, overrides, labels)
    source = str(scenario_path(args.scenario))
    if (args.dump_images or args.video) and cfg.world != "pybullet":
        raise UsageError("--dump-images/--video need a rendering world (--world pybullet)")
    out = args.out or Path("runs") / f"{slug(cfg.name)}-{time.strftime('%Y%m%d-%H%M%S')}"
    refuse_existing_run(out)
    check_export_targets(args)
    try:
        parts = build(cfg)  # validates worlds, perception and .fis files before writing
    except ConfigError as exc:  # "key: reason": name who set the key
        loc = str(exc).partition(":")[0]
        raise ConfigError(f"{blame(loc, source, overrides, labels)}: {exc}") from None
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
    try:
        result = runner.run(parts, out, progress=interactive(), observers=observers)
    except DivergedError as exc:
        given = [labels.get(i, f"--set {i!r}") for i in overrides if i.startswith(UNSTABLE)]
        raise DivergedError(
            f"{', '.join(given) or source}: {exc}; robot.*, the controller's gains and the "
            f"rates make an unstable loop (the rows so far are in {out / 'trajectory.csv'})"
        ) from None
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
