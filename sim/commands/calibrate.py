"""``stereotrack calibrate``: a stereo calibration from chessboard image pairs."""

from __future__ import annotations

import argparse

import pydantic

from stereotrack.perception.calib.chessboard import (
    ChessboardParams,
    calibrate_stereo,
    pair_images,
    parse_board,
    write_calibration,
)
from stereotrack.sim.commands.common import check_output_file, progress
from stereotrack.sim.config import describe
from stereotrack.sim.errors import UsageError


def main_calibrate(args: argparse.Namespace) -> int:
    """Corners, per-camera and stereo calibration, rectification; the files and a report."""
    try:
        cols, rows = parse_board(args.board)
    except ValueError as exc:
        raise UsageError(f"calibrate: {exc}") from None
    given = {
        k: getattr(args, k)
        for k in ("detector", "distortion", "k_coefficients")
        if getattr(args, k) is not None
    }
    try:
        params = ChessboardParams(cols=cols, rows=rows, square=float(args.square), **given)
    except pydantic.ValidationError as exc:  # an option's value: name it as typed
        key, reason = describe(exc)
        raise UsageError(f"calibrate: --{key.replace('_', '-')}: {reason}") from None
    check_output_file(args.out)  # before the corners (minutes for many pictures)
    pairs, unmatched = pair_images(args.left, args.right)

    def bar(items):
        return progress(items, "corners", "pair")

    result = calibrate_stereo(pairs, params, unmatched=unmatched, progress=bar)
    written = write_calibration(result, args.out)
    if args.plot:
        from stereotrack.sim.output.calib_plots import plot_calibration  # matplotlib: slow

        written += plot_calibration(result, args.out.parent)
    print(result.report())
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
