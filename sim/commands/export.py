"""``stereotrack export`` and ``run --mcap/--rerun``: a run as a ROS 2 MCAP file (Foxglove) or a
Rerun recording."""

from __future__ import annotations

import argparse
import importlib.util
import shutil
from pathlib import Path

from stereotrack.sim.build import Parts
from stereotrack.sim.commands.common import check_output_file
from stereotrack.sim.errors import UsageError
from stereotrack.sim.output.mcap import export_mcap
from stereotrack.sim.output.recording import FrameRecorder


def check_export_targets(args: argparse.Namespace) -> None:
    """--mcap / --rerun are checked before anything runs: their folder exists, rerun-sdk is
    installed."""
    for flag in ("mcap", "rerun"):
        path = getattr(args, flag)
        if path is not None and not path.parent.is_dir():
            raise UsageError(f"--{flag} {path}: no such folder {path.parent}")
        if path is not None:
            check_output_file(path, f"--{flag}")
    if args.rerun is not None and importlib.util.find_spec("rerun") is None:
        raise UsageError("--rerun needs the optional rerun-sdk: pip install 'stereotrack[rerun]'")


def record_frames_for_export(out: Path, parts: Parts) -> FrameRecorder:
    """The frames an export needs when --dump-images did not ask for frames/: a dataset in a
    hidden folder of the run, removed after the export."""
    cfg = parts.config
    out.mkdir(parents=True, exist_ok=True)
    return FrameRecorder(
        out, parts.world, cfg.rates.perception, dump=True, video=False,
        perception=parts.perception, ndisp=cfg.stereo.matcher.num_disparities,
        frames_dir=out / ".export-frames",
    )  # fmt: skip


def export_after_run(args: argparse.Namespace, out: Path, recorder: FrameRecorder | None) -> None:
    """Write what --mcap / --rerun asked for, then drop the hidden frames."""
    if not (args.mcap or args.rerun):
        return
    frames_dir = recorder.frames_dir if recorder is not None else None
    try:
        export(args, out, frames_dir)
    finally:
        if frames_dir is not None:
            shutil.rmtree(frames_dir, ignore_errors=True)


def export(args: argparse.Namespace, run_dir: Path, frames_dir: Path | None) -> None:
    if args.mcap:
        counts = export_mcap(run_dir, args.mcap, frames_dir)
        print(f"wrote {args.mcap}: {sum(counts.values())} messages on {len(counts)} topics")
    if args.rerun:
        # needs the optional extra (rerun-sdk): imported only when asked for
        from stereotrack.sim.output.rerun import export_rerun

        export_rerun(run_dir, args.rerun, frames_dir)
        print(f"wrote {args.rerun}")


def main_export(args: argparse.Namespace) -> int:
    """``export RUN_DIR --mcap FILE [--rerun FILE]``: a finished run folder, re-read."""
    if not (args.mcap or args.rerun):
        raise UsageError("export: nothing to write; give --mcap FILE and/or --rerun FILE")
    check_export_targets(args)
    export(args, args.run_dir, None)
    return 0
