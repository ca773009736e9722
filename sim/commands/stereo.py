"""``stereotrack disparity`` (one pair → a disparity map) and ``stereotrack process`` (a
recorded dataset → target estimates)."""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from stereotrack.perception.bag import BagParams, StereoBag, is_bag, process_bag
from stereotrack.perception.calib import Rectifier, check_image_size, load_calibration
from stereotrack.perception.dataset import Dataset, DatasetError, process_dataset, read_pair
from stereotrack.perception.dispio import SUPPORTED_SUFFIXES, write_disparity, write_preview
from stereotrack.perception.people.pipeline import PeoplePipelineParams
from stereotrack.perception.stereo.matcher import (
    DisparityMatcher,
    MatcherConfig,
    matcher_for,
    to_gray,
)
from stereotrack.perception.stereo.pipeline import PipelineConfig
from stereotrack.sim.commands.common import check_output_file, progress
from stereotrack.sim.errors import UsageError


def main_disparity(args: argparse.Namespace) -> int:
    """One (rectified or rectified-here) pair to a float32 disparity map file."""
    if args.out.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise UsageError(f"--out {args.out}: use one of {', '.join(SUPPORTED_SUFFIXES)}")
    check_output_file(args.out)
    if args.preview is not None:
        check_output_file(args.preview, "--preview")
        if args.preview.suffix.lower() != ".png":
            raise UsageError(f"--preview {args.preview}: a .png file (the colour map is a PNG)")
    left, right = read_pair(args.left, args.right, f"{args.left} / {args.right}")
    calib = None
    if args.calib is not None:
        calib = load_calibration(args.calib)
        check_image_size(calib, (left.shape[1], left.shape[0]), str(args.calib))
        left, right = Rectifier(calib).rectify(left, right)
    cfg = matcher_for(args.matcher, getattr(calib, "ndisp", None), args.num_disparities)
    check_matchable((left.shape[1], left.shape[0]), cfg, args.left)
    disparity = DisparityMatcher(cfg).compute(to_gray(left), to_gray(right))
    write_disparity(args.out, disparity)
    if args.preview is not None:
        write_preview(args.preview, disparity, float(cfg.num_disparities))
    valid = np.isfinite(disparity)
    print(f"{args.out}: {disparity.shape[1]}x{disparity.shape[0]}, {cfg.num_disparities} "
          f"disparities ({args.matcher}), {valid.mean():.1%} valid")  # fmt: skip
    return 0


def check_matchable(size: tuple[int, int], cfg: MatcherConfig, source) -> None:
    """Refuse images (width, height) [px] smaller than the matcher's block: OpenCV's
    matchers fail on them (SGBM raises), and no block fits to match."""
    w, h = size
    if min(w, h) < cfg.block_size:
        raise DatasetError(
            f"{source}: image_size: {w}x{h} px is smaller than the {cfg.block_size} px "
            f"matching block of {cfg.kind}"
        )


def main_process(args: argparse.Namespace) -> int:
    """Target estimates for every frame pair of a recorded dataset, to a CSV file."""
    if is_bag(args.dataset):
        return main_process_bag(args)
    dataset = Dataset(args.dataset, args.calib)
    out = args.out or args.dataset / "estimates.csv"
    check_output_file(out)
    matcher = matcher_for(args.matcher, dataset.calib.ndisp, args.num_disparities)
    check_matchable(dataset.calib.image_size, matcher, dataset.root)
    cfg, people = _pipeline_config(args, matcher)

    def bar(items):
        return progress(items, "process", "frame")

    counts = process_dataset(dataset, cfg, out, strict=args.strict, progress=bar, people=people)
    print(f"{counts['frames']} frames: {counts['valid']} valid estimates, "
          f"{counts['bad']} bad frames skipped; wrote {out}")  # fmt: skip
    if "accuracy" in counts:
        print(accuracy_line(counts["accuracy"]))
    return 0


def _pipeline_config(
    args: argparse.Namespace, matcher: MatcherConfig
) -> tuple[PipelineConfig, PeoplePipelineParams | None]:
    """The single-target pipeline's configuration, and with ``--detector people`` the people
    pipeline's: its own matcher settings (96 px of disparity: people down to ~0.4 m) with the
    chosen kind and, if given, the disparity range."""
    if args.detector != "people":
        return PipelineConfig(matcher=matcher, detector=args.detector), None
    own = PeoplePipelineParams().matcher
    n = own.num_disparities if args.num_disparities is None else matcher.num_disparities
    people = PeoplePipelineParams(matcher=replace(own, kind=matcher.kind, num_disparities=n))
    return PipelineConfig(matcher=matcher), people


def accuracy_line(acc: dict[str, float] | None) -> str:
    """The accuracy summary against ground_truth.csv (``acc`` from
    :func:`~stereotrack.perception.dataset.accuracy`), one line."""
    if acc is None:
        return "against ground_truth.csv: no valid estimate of a frame with ground truth"
    return (
        f"against ground_truth.csv ({acc['n']:.0f} valid frames): range bias "
        f"{acc['range_bias']:+.4g} m, range RMSE {acc['range_rmse']:.4g} m, position RMSE "
        f"{acc['position_rmse']:.4g} m, bearing RMSE {acc['bearing_rmse_deg']:.4g} deg"
    )


def main_process_bag(args: argparse.Namespace) -> int:
    """``process BAG``: a ROS 1 bag, a ROS 2 bag folder or an MCAP file."""
    calib = load_calibration(args.calib) if args.calib is not None else None
    given = {
        k: getattr(args, k)
        for k in ("left_topic", "right_topic", "slop", "images")
        if getattr(args, k) is not None
    }
    params = BagParams(**given)
    bag = StereoBag.open(args.dataset, params, calib)
    folder = args.dataset.parent if args.dataset.is_file() else args.dataset
    out = args.out or folder / "estimates.csv"
    check_output_file(out)
    matcher = matcher_for(args.matcher, bag.calib.ndisp, args.num_disparities)
    check_matchable(bag.calib.image_size, matcher, args.dataset)
    cfg, people = _pipeline_config(args, matcher)

    def bar(items):
        return progress(items, "process", "pair")

    print(bag.describe())
    counts = process_bag(bag, cfg, out, strict=args.strict, progress=bar, people=people)
    print(f"{counts['frames']} frames: {counts['valid']} valid estimates, {counts['bad']} bad "
          f"frames skipped, {counts['unmatched']} unmatched images; wrote {out}")  # fmt: skip
    return 0
