"""The ``stereotrack`` command line (CONTRACT's CLI section).

Bad input — an unknown option, a bad file, a bad value — ends with exit status 2 and one line
naming the file or field and what is wrong; never a traceback. Nothing is written before the
input has been validated, and an existing run folder is never overwritten.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from stereotrack.control.fuzzy import FisError, load_fis, shipped_fis_path
from stereotrack.sim.config import ConfigError, load_scenario, scenario_description, scenario_names

DEFAULT_SCENARIO = "follow_circle"
"""What ``stereotrack run`` runs without a SCENARIO (CONTRACT): the robot following the circling
human in the PyBullet world (with ideal perception until stereo perception lands)."""

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not argparse's usage block
        raise UsageError(f"{self.prog}: {message} (see --help)")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="stereotrack",
        description="Stereo-vision human tracking with the fuzzy + PD controller of Pavlovic et al."
        " (2017), in a model world and in PyBullet.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("run", help="run a scenario and write its output folder")
    p.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"shipped scenario name or TOML path (default: {DEFAULT_SCENARIO})",
    )
    p.add_argument("--world", choices=("model", "pybullet"), help="override the scenario's world")
    p.add_argument(
        "--perception", choices=("ideal", "noisy", "stereo"), help="override the perception mode"
    )
    p.add_argument("--duration", type=_positive, help="simulated seconds")
    p.add_argument("--seed", type=_seed, help="seed of the run's random generator")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a dotted config key, e.g. --set controller.d_d=1.0 (repeatable)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: runs/NAME-TIMESTAMP)")
    p.add_argument("--no-plots", action="store_true", help="skip plots/")
    p.add_argument("--dump-images", action="store_true", help="write frames/ (PyBullet world)")
    p.add_argument("--video", action="store_true", help="write video.mp4 (PyBullet world)")
    _add_record_arguments(p)

    sub.add_parser("scenarios", help="list the shipped scenarios")

    p = sub.add_parser("export", help="a run folder as a ROS 2 MCAP file (Foxglove) or Rerun")
    p.add_argument("run_dir", type=Path, help="a run folder (trajectory.csv, config.toml)")
    _add_record_arguments(p)

    p = sub.add_parser("step", help="step response of the PD speed loop (paper Fig. 6)")
    p.add_argument("--out", type=Path, default=Path("runs/step"), help="output folder")
    p.add_argument("--v-ref", type=_finite, default=1.0, help="linear velocity step [m/s]")
    p.add_argument("--omega-ref", type=_finite, default=1.0, help="angular velocity step [rad/s]")
    p.add_argument("--duration", type=_positive, default=2.0, help="[s]")

    p = sub.add_parser("disparity", help="one stereo pair → a disparity map (.pfm, .npy, .png)")
    p.add_argument("left", type=Path)
    p.add_argument("right", type=Path)
    p.add_argument("--calib", type=Path, help="calibration (any CONTRACT format); rectifies")
    p.add_argument("--matcher", choices=("bm", "sgbm"), default="sgbm")
    p.add_argument("--num-disparities", type=int, help="default: the calibration's ndisp or 64")
    p.add_argument(
        "--out", type=Path, required=True,
        help=".pfm, .npy (invalid = +inf) or .png (KITTI 16-bit: d x 256, 0 = invalid)",
    )  # fmt: skip
    p.add_argument("--preview", type=Path, metavar="PNG", help="also a colour map with a bar")

    p = sub.add_parser("process", help="target estimates for every frame of a recorded dataset")
    p.add_argument("dataset", type=Path)
    p.add_argument("--calib", type=Path, help="calibration (default: DATASET/calib.yaml)")
    p.add_argument("--matcher", choices=("bm", "sgbm"), default="sgbm")
    p.add_argument("--detector", choices=("color", "depth", "oracle"), default="color")
    p.add_argument("--out", type=Path, help="output CSV (default: DATASET/estimates.csv)")
    p.add_argument("--strict", action="store_true", help="the first bad frame is an error")
    _add_bag_arguments(p)

    p = sub.add_parser("sweep", help="a parameter sweep: many runs, results.csv, report.md")
    p.add_argument("spec", type=Path, help="sweep spec (TOML: scenario, seeds, [grid], ...)")
    p.add_argument("--workers", type=int, help="parallel runs (default: os.cpu_count())")
    p.add_argument("--executor", choices=("local", "dask"), default="local")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (default: LocalCluster)")
    p.add_argument("--out", type=Path, help="output folder (default: runs/sweep-SPEC); resumes")

    p = sub.add_parser("bench", help="performance figures, each against a same-run baseline")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON")
    p.add_argument("--quick", action="store_true", help="smaller measurements (<= 30 s)")

    _add_calibrate_parser(sub)

    p = sub.add_parser("fis", help="print a fuzzy system and plot it")
    p.add_argument("file", help="a .fis file, or a shipped system name (distance, angle)")
    p.add_argument("--plot", type=Path, metavar="PNG", help="plot sets and control curve here")
    return parser


def _refuse_existing_run(out: Path) -> None:
    for name in ("trajectory.csv", "summary.json", "step.csv"):
        if (out / name).exists():
            raise UsageError(
                f"--out {out}: already holds a run ({name}); choose another folder or remove it"
            )
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")


def cmd_run(args: argparse.Namespace) -> int:
    from stereotrack.sim import runner

    overrides = list(args.overrides)
    for key in ("world", "perception", "duration", "seed"):
        value = getattr(args, key)
        if value is not None:
            overrides.append(f"{key}={value!r}" if isinstance(value, str) else f"{key}={value}")
    cfg = load_scenario(args.scenario, overrides)
    if args.dump_images or args.video:
        if cfg.world != "pybullet":
            raise UsageError("--dump-images/--video need a rendering world (--world pybullet)")
    out = args.out or Path("runs") / f"{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    _refuse_existing_run(out)
    _check_export_targets(args)
    parts = runner.build(cfg)  # validates worlds, perception and .fis files before writing
    observers = ()
    if args.dump_images or args.video:
        from stereotrack.sim.output.recording import FrameRecorder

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
    mcap_frames = None
    if (args.mcap or args.rerun) and cfg.world == "pybullet" and not args.dump_images:
        mcap_frames = _record_frames_for_export(out, parts, cfg)
        observers = (*observers, mcap_frames)
    result = runner.run(cfg, out, progress=sys.stderr.isatty(), parts=parts, observers=observers)
    _export_after_run(args, out, mcap_frames)
    if not args.no_plots:
        from stereotrack.sim.output.plots import plot_run

        plot_run(result, out / "plots")
    s = result.summary
    print(f"{cfg.name}: {cfg.world} world, {cfg.perception} perception, {s['duration']:.2f} s")
    for key in (
        "capture_time", "rms_distance_error", "max_distance_error", "rms_bearing_error_deg",
        "valid_fraction", "lost_events", "collisions", "lateral_slip_max", "torque_rms",
        "wall_time",
    ):  # fmt: skip
        value = s[key]
        print(f"  {key:24s} {value:.4g}" if isinstance(value, float) else f"  {key:24s} {value}")
    if s["perception"]:
        for key, value in s["perception"].items():
            print(f"  perception.{key:13s} {value:.4g}" if value is not None else f"  {key} -")
    print(f"  output                   {out}")
    if s["interrupted"]:
        print("interrupted: the output holds the run up to the stop", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def cmd_scenarios(_args: argparse.Namespace) -> int:
    names = scenario_names()
    width = max(map(len, names), default=0)
    for name in names:
        print(f"{name:{width}s}  {scenario_description(name)}")
    return 0


def cmd_step(args: argparse.Namespace) -> int:

    from stereotrack.control.pd import PDGains
    from stereotrack.control.robot import RobotParams
    from stereotrack.sim.output.plots import plot_step
    from stereotrack.sim.step import (
        STEP_COLUMNS,
        analytic_metrics,
        continuous_response,
        step_metrics,
    )
    from stereotrack.sim.step import step_response as response

    if args.v_ref == 0 and args.omega_ref == 0:
        raise UsageError("step: --v-ref and --omega-ref are both 0; nothing to step")
    _refuse_existing_run(args.out)
    robot, gains = RobotParams(), PDGains()
    rows = response(args.v_ref, args.omega_ref, args.duration, robot, gains)
    t = rows[:, 0]
    v_c, w_c = continuous_response(t, args.v_ref, args.omega_ref, robot, gains)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "step.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(STEP_COLUMNS)
        w.writerows([repr(float(x)) for x in row] for row in rows)
    plot_step(rows, (v_c, w_c), args.out / "step.png")
    analytic = analytic_metrics(robot, gains)
    print("PD speed loop step response (model world, 120 Hz control, 240 Hz physics)")
    print(f"{'':8s}{'rise 10-90% [s]':>18s}{'overshoot [%]':>16s}{'settling 2% [s]':>18s}")
    after = t > 0.02
    for name, col, ref, cont in (
        ("v", 2, args.v_ref, v_c),
        ("omega", 4, args.omega_ref, w_c),
    ):
        if ref == 0:
            continue
        m = step_metrics(t, rows[:, col], ref)
        a = analytic[name]
        dev = float(np.max(np.abs(rows[after, col] - cont[after]) / np.abs(cont[after])))
        print(f"{name:8s}{_fmt(m.rise_time):>18s}{m.overshoot:16.2f}{_fmt(m.settling_time):>18s}")
        print(f"{'  analytic':8s}{a.rise_time:16.4f}{a.overshoot:16.2f}{a.settling_time:18.4f}")
        print(f"  max relative deviation from the continuous loop after 20 ms: {dev:.2e}")
    print(f"wrote {args.out / 'step.csv'} and {args.out / 'step.png'}")
    return 0


def _matcher_config(kind: str, calib, num_disparities: int | None):
    from stereotrack.perception.stereo.matcher import MatcherConfig

    n = num_disparities or getattr(calib, "ndisp", None) or 64
    n = int(-(-n // 16) * 16)  # OpenCV wants a multiple of 16: round up, so ndisp is covered
    return MatcherConfig(kind=kind, num_disparities=n)


def cmd_disparity(args: argparse.Namespace) -> int:

    from stereotrack.perception.calib import Rectifier, check_image_size, load_calibration
    from stereotrack.perception.dataset import read_pair
    from stereotrack.perception.dispio import write_disparity
    from stereotrack.perception.stereo.matcher import DisparityMatcher, to_gray

    if args.out.suffix.lower() not in (".pfm", ".npy", ".png"):
        raise UsageError(f"--out {args.out}: use .pfm, .npy or .png")
    left, right = read_pair(args.left, args.right, f"{args.left} / {args.right}")
    calib = None
    if args.calib is not None:
        calib = load_calibration(args.calib)
        check_image_size(calib, (left.shape[1], left.shape[0]), str(args.calib))
        left, right = Rectifier(calib).rectify(left, right)
    cfg = _matcher_config(args.matcher, calib, args.num_disparities)
    disparity = DisparityMatcher(cfg).compute(to_gray(left), to_gray(right))
    write_disparity(args.out, disparity)
    if args.preview is not None:
        from stereotrack.perception.dispio import write_preview

        write_preview(args.preview, disparity, float(cfg.num_disparities))
    valid = np.isfinite(disparity)
    print(f"{args.out}: {disparity.shape[1]}x{disparity.shape[0]}, {cfg.num_disparities} "
          f"disparities ({args.matcher}), {valid.mean():.1%} valid")  # fmt: skip
    return 0


def cmd_process(args: argparse.Namespace) -> int:
    from stereotrack.perception.bag import is_bag
    from stereotrack.perception.dataset import Dataset, process_dataset
    from stereotrack.perception.stereo.pipeline import PipelineConfig

    if is_bag(args.dataset):
        return cmd_process_bag(args)

    dataset = Dataset(args.dataset, args.calib)
    out = args.out or args.dataset / "estimates.csv"
    matcher = _matcher_config(args.matcher, dataset.calib, args.num_disparities)
    cfg = PipelineConfig(matcher=matcher, detector=args.detector)
    progress = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        def progress(items):
            return tqdm(items, unit="frame", desc="process", leave=False)

    counts = process_dataset(dataset, cfg, out, strict=args.strict, progress=progress)
    print(f"{counts['frames']} frames: {counts['valid']} valid estimates, "
          f"{counts['bad']} bad frames skipped; wrote {out}")  # fmt: skip
    return 0


# --------------------------------------------------------------------- run --mcap, export
def _add_record_arguments(p) -> None:
    p.add_argument("--mcap", type=Path, metavar="FILE", help="write a ROS 2 MCAP file (Foxglove)")
    p.add_argument(
        "--rerun", type=Path, metavar="FILE", help="write a Rerun .rrd (pip install "
        "'stereotrack[rerun]')"
    )  # fmt: skip


def _check_export_targets(args: argparse.Namespace) -> None:
    """--mcap / --rerun are checked before anything runs: their folder exists, rerun-sdk is
    installed."""
    for flag in ("mcap", "rerun"):
        path = getattr(args, flag)
        if path is not None and not path.parent.is_dir():
            raise UsageError(f"--{flag} {path}: no such folder {path.parent}")
        if path is not None and path.is_dir():
            raise UsageError(f"--{flag} {path}: is a folder; give a file name")
    if args.rerun is not None:
        import importlib.util

        if importlib.util.find_spec("rerun") is None:
            raise UsageError(
                "--rerun needs the optional rerun-sdk: pip install 'stereotrack[rerun]'"
            )


def _record_frames_for_export(out: Path, parts, cfg):
    """The frames an export needs when --dump-images did not ask for frames/: a dataset in a
    hidden folder of the run, removed after the export."""
    from stereotrack.sim.output.recording import FrameRecorder

    out.mkdir(parents=True, exist_ok=True)
    return FrameRecorder(
        out, parts.world, cfg.rates.perception, dump=True, video=False,
        perception=parts.perception, ndisp=cfg.stereo.matcher.num_disparities,
        frames_dir=out / ".export-frames",
    )  # fmt: skip


def _export_after_run(args: argparse.Namespace, out: Path, recorder) -> None:
    if not (args.mcap or args.rerun):
        return
    import shutil

    frames_dir = recorder.frames_dir if recorder is not None else None
    try:
        _export(args, out, frames_dir)
    finally:
        if frames_dir is not None:
            shutil.rmtree(frames_dir, ignore_errors=True)


def _export(args: argparse.Namespace, run_dir: Path, frames_dir: Path | None) -> None:
    if args.mcap:
        from stereotrack.sim.output.mcap import export_mcap

        counts = export_mcap(run_dir, args.mcap, frames_dir)
        print(f"wrote {args.mcap}: {sum(counts.values())} messages on {len(counts)} topics")
    if args.rerun:
        from stereotrack.sim.output.rerun import export_rerun

        export_rerun(run_dir, args.rerun, frames_dir)
        print(f"wrote {args.rerun}")


def cmd_export(args: argparse.Namespace) -> int:
    """``export RUN_DIR --mcap FILE [--rerun FILE]``: a finished run folder, re-read."""
    if not (args.mcap or args.rerun):
        raise UsageError("export: nothing to write; give --mcap FILE and/or --rerun FILE")
    _check_export_targets(args)
    _export(args, args.run_dir, None)
    return 0


# --------------------------------------------------------------------- process BAG
def _add_bag_arguments(p) -> None:
    from typing import get_args

    from stereotrack.perception.bag import ImageKind

    p.add_argument("--left-topic", help="bag: left image topic (default: the left/right pair)")
    p.add_argument("--right-topic", help="bag: right image topic")
    p.add_argument(
        "--slop", type=float, help="bag: largest stamp difference of a pair [s] (default: half "
        "the median frame period)"
    )  # fmt: skip
    p.add_argument(
        "--images", choices=get_args(ImageKind),
        help="bag: are the images rectified (default auto: the topic name says 'rect')",
    )  # fmt: skip
    p.add_argument("--num-disparities", type=int, help="default: the calibration's ndisp or 64")


def cmd_process_bag(args: argparse.Namespace) -> int:
    """``process BAG``: a ROS 1 / ROS 2 bag or an MCAP file (perception.bag)."""
    from stereotrack.perception.bag import BagParams, StereoBag, process_bag
    from stereotrack.perception.calib import load_calibration
    from stereotrack.perception.stereo.pipeline import PipelineConfig

    calib = load_calibration(args.calib) if args.calib is not None else None
    given = {
        k: getattr(args, k)
        for k in ("left_topic", "right_topic", "slop", "images")
        if getattr(args, k) is not None
    }
    try:
        params = BagParams(**given)
    except ValueError as exc:
        raise UsageError(f"process: {_one_line(exc)}") from None
    bag = StereoBag.open(args.dataset, params, calib)
    out = args.out or (args.dataset.parent if args.dataset.is_file() else args.dataset) / (
        "estimates.csv"
    )
    matcher = _matcher_config(args.matcher, bag.calib, args.num_disparities)
    cfg = PipelineConfig(matcher=matcher, detector=args.detector)
    progress = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        def progress(items):
            return tqdm(items, total=len(bag.pairs), unit="pair", desc="process", leave=False)

    print(bag.describe())
    counts = process_bag(bag, cfg, out, strict=args.strict, progress=progress)
    print(f"{counts['frames']} frames: {counts['valid']} valid estimates, {counts['bad']} bad "
          f"frames skipped, {counts['unmatched']} unmatched images; wrote {out}")  # fmt: skip
    return 0


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def cmd_fis(args: argparse.Namespace) -> int:
    path = Path(args.file)
    ctrl = load_fis(path if path.is_file() else shipped_fis_path(args.file))
    print(ctrl.describe())
    if args.plot:
        from stereotrack.sim.output.plots import plot_fis

        plot_fis(ctrl, args.plot)
        print(f"wrote {args.plot}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from stereotrack.sim.sweep import main_sweep  # lazy: sweep imports UsageError from here

    return main_sweep(args)


def cmd_bench(args: argparse.Namespace) -> int:
    from stereotrack.sim.bench import main_bench

    return main_bench(args)


# --------------------------------------------------------------------- calibrate
def _add_calibrate_parser(sub) -> None:
    from typing import get_args

    from stereotrack.perception.calib.chessboard import DetectorName, DistortionModel

    p = sub.add_parser("calibrate", help="stereo calibration from chessboard image pairs")
    p.add_argument("left", help="folder or glob of the left camera's chessboard images")
    p.add_argument("right", help="folder or glob of the right camera's images")
    p.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    p.add_argument(
        "--square", required=True, type=_positive, metavar="METRES", help="square side [m]"
    )
    p.add_argument("--detector", choices=get_args(DetectorName), help="default: auto (both)")
    p.add_argument("--distortion", choices=get_args(DistortionModel), help="default: plumb_bob")
    p.add_argument("--k-coefficients", type=int, help="radial terms estimated (default: 2)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("calib.yaml"),
        help="OpenCV YAML; ROS camera_info left.yaml, right.yaml go beside it",
    )
    p.add_argument(
        "--plot", action="store_true", help="also write calib_errors.png, calib_rectified.png"
    )


def cmd_calibrate(args: argparse.Namespace) -> int:
    from stereotrack.perception.calib.chessboard import (
        ChessboardParams,
        calibrate_stereo,
        pair_images,
        parse_board,
        write_calibration,
    )

    try:
        cols, rows = parse_board(args.board)
        given = {
            k: getattr(args, k)
            for k in ("detector", "distortion", "k_coefficients")
            if getattr(args, k) is not None
        }
        params = ChessboardParams(cols=cols, rows=rows, square=float(args.square), **given)
    except ValueError as exc:
        raise UsageError(f"calibrate: {_one_line(exc)}") from None
    pairs, unmatched = pair_images(args.left, args.right)
    progress = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        def progress(items):
            return tqdm(items, unit="pair", desc="corners", leave=False)

    result = calibrate_stereo(pairs, params, unmatched=unmatched, progress=progress)
    written = write_calibration(result, args.out)
    if args.plot:
        from stereotrack.sim.output.calib_plots import plot_calibration

        written += plot_calibration(result, args.out.parent)
    print(result.report())
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _one_line(exc: Exception) -> str:
    text = str(exc)
    if hasattr(exc, "errors"):  # pydantic: the first error, as "field: message"
        err = exc.errors()[0]
        loc = ".".join(str(part) for part in err.get("loc", ()))
        msg = str(err.get("msg", text)).removeprefix("Value error, ")
        text = f"{loc}: {msg}" if loc else msg
    return " ".join(text.split())


COMMANDS = {
    "bench": cmd_bench,
    "run": cmd_run,
    "scenarios": cmd_scenarios,
    "step": cmd_step,
    "fis": cmd_fis,
    "disparity": cmd_disparity,
    "process": cmd_process,
    "sweep": cmd_sweep,
    "calibrate": cmd_calibrate,
    "export": cmd_export,
}


def _domain_errors() -> tuple[type[Exception], ...]:
    """Bad-input errors of the perception layer (imported lazily: cheap commands stay cheap)."""
    from stereotrack.perception.calib import CalibrationError
    from stereotrack.perception.dataset import DatasetError
    from stereotrack.sim.output.mcap import RunFolderError

    return (CalibrationError, DatasetError, RunFolderError)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``stereotrack`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return COMMANDS[args.command](args)
    except (UsageError, ConfigError, FisError, *_domain_errors()) as exc:
        print(f"stereotrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
