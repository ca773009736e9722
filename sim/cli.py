"""The ``stereotrack`` command line: argument parsing and dispatch to :mod:`.commands`.

Bad input (an unknown option, a bad file, a bad value) ends with exit status 2 and one line
naming the file or field and what is wrong, never a traceback. Nothing is written before the
input has been validated, and an existing run folder is never overwritten. Nothing imports
this module; it imports the rest.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from importlib.metadata import version
from pathlib import Path
from typing import get_args

import pydantic

from stereotrack.control.fuzzy import FisError
from stereotrack.perception.bag import ImageKind
from stereotrack.perception.calib import CalibrationError
from stereotrack.perception.calib.chessboard import DetectorName as BoardDetector
from stereotrack.perception.calib.chessboard import DistortionModel
from stereotrack.perception.dataset import DatasetError
from stereotrack.perception.stereo.detect import DetectorName
from stereotrack.perception.stereo.matcher import MatcherKind
from stereotrack.sim import tune
from stereotrack.sim.build import ControllerError
from stereotrack.sim.commands.bench import main_bench
from stereotrack.sim.commands.calibrate import main_calibrate
from stereotrack.sim.commands.export import main_export
from stereotrack.sim.commands.fis import main_fis
from stereotrack.sim.commands.run import DEFAULT_SCENARIO, main_run, main_scenarios
from stereotrack.sim.commands.step import main_step
from stereotrack.sim.commands.stereo import main_disparity, main_process
from stereotrack.sim.commands.sweep import main_sweep
from stereotrack.sim.commands.tune import ROBOT_FLAGS, main_tune_follow, main_tune_pd
from stereotrack.sim.config import describe
from stereotrack.sim.config.load import read_toml, scenario_path
from stereotrack.sim.config.schema import PerceptionName, WorldName
from stereotrack.sim.errors import EXIT_INTERRUPTED, EXIT_USAGE, ConfigError, UsageError
from stereotrack.sim.output.mcap import RunFolderError
from stereotrack.sim.sweep.executors import ExecutorName


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not argparse's usage block
        raise UsageError(f"{self.prog}: {message} (see --help)")


def _path(text: str) -> Path:
    """A file or folder argument: not empty (``--out "$UNSET"`` would mean the current
    folder) and without a NUL byte (no file system takes one)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    if "\x00" in text:
        raise argparse.ArgumentTypeError(f"a NUL byte in the path {text!r}")
    return Path(text)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _default_torque_limit() -> str:
    """The default scenario's torque limit as the step command's help states it."""
    try:
        limit = read_toml(scenario_path(DEFAULT_SCENARIO)).get("controller", {})["torque_limit"]
    except (ConfigError, KeyError, TypeError, AttributeError, ValueError):
        return "none"
    return f"{limit:g} N·m"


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


MAX_DISPARITIES = 1024
"""The widest disparity search the matchers take [px] (OpenCV's block matchers slow with it)."""


def _disparities(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= MAX_DISPARITIES:
        raise argparse.ArgumentTypeError(f"must be 1 to {MAX_DISPARITIES} px, got {text!r}")
    return value


CALIBRATION_FORMATS = (
    "OpenCV FileStorage YAML (M1 D1 M2 D2 R T ...), a ROS camera_info pair (left.yaml / "
    "right.yaml), Middlebury calib.txt or KITTI calib_cam_to_cam.txt"
)


def _record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mcap", type=_path, metavar="FILE", help="write a ROS 2 MCAP file (Foxglove)")
    p.add_argument(
        "--rerun",
        type=_path,
        metavar="FILE",
        help="write a Rerun .rrd (needs the optional extra: pip install 'stereotrack[rerun]')",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="stereotrack",
        description="Stereo-vision person following with the fuzzy + PD controller of Pavlovic "
        "et al. (2017), in a model world and in PyBullet.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version('stereotrack')}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("run", help="run a scenario and write its output folder")
    p.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"shipped scenario name or TOML path (default: {DEFAULT_SCENARIO})",
    )
    p.add_argument("--world", choices=get_args(WorldName), help="override the scenario's world")
    p.add_argument(
        "--perception", choices=get_args(PerceptionName), help="override the perception mode"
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
    p.add_argument("--out", type=_path, help="output folder (default: runs/NAME-TIMESTAMP)")
    p.add_argument("--no-plots", action="store_true", help="skip plots/")
    p.add_argument(
        "--dump-images", action="store_true", help="write frames/, a dataset (PyBullet world)"
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="write video.mp4: left with the overlay | right | disparity, H.264 (PyBullet world)",
    )
    _record_arguments(p)
    p.set_defaults(func=main_run)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.set_defaults(func=main_scenarios)

    p = sub.add_parser("export", help="a run folder as a ROS 2 MCAP file (Foxglove) or Rerun")
    p.add_argument("run_dir", type=_path, help="a run folder (trajectory.csv, config.toml)")
    _record_arguments(p)
    p.set_defaults(func=main_export)

    p = sub.add_parser("step", help="step response of the PD speed loop (paper Fig. 6)")
    p.add_argument("--out", type=_path, default=Path("runs/step"), help="output folder")
    p.add_argument("--v-ref", type=_finite, default=1.0, help="linear velocity step [m/s]")
    p.add_argument("--omega-ref", type=_finite, default=1.0, help="angular velocity step [rad/s]")
    p.add_argument("--duration", type=_positive, default=2.0, help="simulated seconds")
    p.add_argument(
        "--scenario",
        default=DEFAULT_SCENARIO,
        help="take the robot, gains, rates and torque limit from this scenario (name or TOML; "
        f"default: {DEFAULT_SCENARIO}, torque limit {_default_torque_limit()})",
    )
    p.add_argument(
        "--torque-limit",
        type=_positive,
        metavar="N·m",
        help="per-wheel torque limit of the limited case (default: the scenario's "
        "controller.torque_limit); the paper's unlimited case is always shown too",
    )
    p.set_defaults(func=main_step)

    p = sub.add_parser("disparity", help="one stereo pair → a disparity map (.pfm, .npy, .png)")
    p.add_argument("left", type=_path, help="left image (any format OpenCV reads)")
    p.add_argument("right", type=_path, help="right image")
    p.add_argument(
        "--calib", type=_path, help=f"calibration to rectify the pair with: {CALIBRATION_FORMATS}"
    )
    p.add_argument("--matcher", choices=get_args(MatcherKind), default="sgbm")
    p.add_argument(
        "--num-disparities",
        type=_disparities,
        help="disparity search range [px], rounded up to a multiple of 16 (default: the "
        "calibration's ndisp, else 64)",
    )
    p.add_argument(
        "--out",
        type=_path,
        required=True,
        help=".pfm or .npy (float32 [px], invalid = +inf) or .png (KITTI 16-bit: disparity x 256,"
        " 0 = invalid)",
    )
    p.add_argument("--preview", type=_path, metavar="PNG", help="also a colour map with a bar")
    p.set_defaults(func=main_disparity)

    p = sub.add_parser("process", help="target estimates for every frame of a recorded dataset")
    p.add_argument(
        "dataset", type=_path, help="a folder with left/, right/ and a calibration (see README)"
    )
    p.add_argument(
        "--calib",
        type=_path,
        help=f"calibration (default: DATASET/calib.yaml): {CALIBRATION_FORMATS}",
    )
    p.add_argument("--matcher", choices=get_args(MatcherKind), default="sgbm")
    p.add_argument(
        "--detector",
        choices=(*get_args(DetectorName), "people"),
        default="color",
        help="color (an orange target), depth, oracle (a dataset's masks), or people: everyone "
        "found from geometry and tracked, the estimate the person followed (default: color)",
    )
    p.add_argument("--out", type=_path, help="output CSV (default: DATASET/estimates.csv)")
    p.add_argument("--strict", action="store_true", help="the first bad frame is an error")
    p.add_argument(
        "--num-disparities",
        type=_disparities,
        help="disparity search range [px], rounded up to a multiple of 16 (default: the "
        "calibration's ndisp, else 64)",
    )
    p.add_argument("--left-topic", help="bag: left image topic (default: the left/right pair)")
    p.add_argument("--right-topic", help="bag: right image topic")
    p.add_argument(
        "--slop",
        type=_positive,
        help="bag: largest stamp difference of a pair [s] (default: half the median frame period)",
    )
    p.add_argument(
        "--images",
        choices=get_args(ImageKind),
        help="bag: are the images rectified (default auto: the topic name says 'rect')",
    )
    p.set_defaults(func=main_process)

    p = sub.add_parser(
        "sweep",
        help="a parameter sweep: many runs, results.csv, report.md",
        description="Run every scenario x grid x seed combination of SPEC into --out, "
        "skipping runs that finished there before. Exit status: 0 all runs finished, 2 bad "
        "input, 1 a file could not be written (a full disk: the sweep stops there, keeping what "
        "finished), 3 some runs failed (their error is in results.csv), 130 interrupted "
        "(re-run the same command to finish).",
    )
    p.add_argument("spec", type=_path, help="sweep spec (TOML: scenario, seeds, [grid], ...)")
    p.add_argument("--workers", type=int, help="parallel runs (default: the number of CPUs)")
    p.add_argument("--executor", choices=get_args(ExecutorName), default="local")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="Dask scheduler (default: a local cluster)"
    )
    p.add_argument("--out", type=_path, help="output folder (default: runs/sweep-SPEC); resumes")
    p.set_defaults(func=main_sweep)

    _tune_parsers(sub)

    p = sub.add_parser("bench", help="performance figures, each against a same-run baseline")
    p.add_argument("--json", type=_path, metavar="FILE", help="also write the figures as JSON")
    p.add_argument("--quick", action="store_true", help="smaller measurements (<= 30 s)")
    p.set_defaults(func=main_bench)

    p = sub.add_parser("calibrate", help="stereo calibration from chessboard image pairs")
    p.add_argument("left", help="folder or glob of the left camera's chessboard images")
    p.add_argument("right", help="folder or glob of the right camera's images")
    p.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners, e.g. 9x6")
    p.add_argument(
        "--square", required=True, type=_positive, metavar="METRES", help="square side [m]"
    )
    p.add_argument(
        "--detector", choices=get_args(BoardDetector), help="corner detector (default: both)"
    )
    p.add_argument("--distortion", choices=get_args(DistortionModel), help="default: plumb_bob")
    p.add_argument("--k-coefficients", type=int, help="radial terms estimated (default: 2)")
    p.add_argument(
        "--out",
        type=_path,
        default=Path("calib.yaml"),
        help="OpenCV YAML; ROS camera_info left.yaml and right.yaml go beside it",
    )
    p.add_argument(
        "--plot", action="store_true", help="also write calib_errors.png, calib_rectified.png"
    )
    p.set_defaults(func=main_calibrate)

    p = sub.add_parser("fis", help="print a fuzzy system and plot it")
    p.add_argument("file", help="a .fis file, or a shipped system name (distance, angle)")
    p.add_argument("--plot", type=_path, metavar="PNG", help="plot sets and control curve here")
    p.set_defaults(func=main_fis)
    return parser


def _whole(text: str) -> int:
    value = _seed(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _tune_parsers(sub) -> None:
    """``tune pd`` and ``tune follow`` (the costs: README, Tuning)."""
    p = sub.add_parser(
        "tune",
        help="particle-swarm tuning of the PD gains or of any scenario keys",
        description="PSO (nevergrad) over parameters, a generation evaluated as one batch; "
        "writes history.csv, best.toml, summary.json, convergence.png into --out and resumes "
        "there (re-run the same command). The same --seed gives the same files.",
    )
    tsub = p.add_subparsers(dest="tune_command", required=True, parser_class=_Parser)
    common = _Parser(add_help=False)
    common.add_argument("--out", type=_path, required=True, help="output folder; resumes")
    common.add_argument("--seed", type=_seed, default=0, help="the swarm's seed (default: 0)")
    common.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a dotted config key (repeatable)",
    )  # fmt: skip

    p = tsub.add_parser(
        "pd",
        parents=[common],
        help="the PD gains K_pv, K_dv, K_pω, K_dω on the step response (paper Fig. 6)",
        description="PSO over K_pv, K_dv, K_pω, K_dω (log-uniform, paper's gains /10 to x10) "
        "on the step response of eq. 19-20 with the robot model, v_ref and ω_ref stepped from "
        "rest. Cost J = ITAE of (v_ref-v)/v_ref + ITAE of (ω_ref-ω)/ω_ref "
        f"+ {tune.W_TORQUE:g} s/(N·m)² x ∫(τ_R²+τ_L²)dt + {tune.W_SAT:g} x (time at "
        "controller.torque_limit) [s²]. Prints where the paper's gains rank on it. --set takes "
        "robot.*, rates.* and controller.torque_limit.",
    )
    for name in ROBOT_FLAGS:
        p.add_argument(f"--robot.{name}", type=_positive, metavar="X",
                       help=f"= --set robot.{name}=X")  # fmt: skip
    p.add_argument("--torque-limit", type=_positive, metavar="NM",
                   help="= --set controller.torque_limit=NM (|τ| per wheel)")  # fmt: skip
    p.add_argument("--v-ref", type=_finite, default=1.0, help="linear velocity step [m/s]")
    p.add_argument("--omega-ref", type=_finite, default=1.0, help="angular velocity step [rad/s]")
    p.add_argument("--duration", type=_positive, default=2.0, help="simulated seconds")
    p.add_argument("--generations", type=_whole, default=100, help="default: 100")
    p.add_argument("--population", type=_whole, default=40, help="particles (default: 40)")
    p.set_defaults(func=main_tune_pd)

    p = tsub.add_parser(
        "follow",
        parents=[common],
        help="any numeric scenario keys on the tracking cost, averaged over seeds",
        description="PSO over numeric scenario keys on a tracking cost averaged over seeds "
        "0..N-1, in the model world with noisy (analytic stereo) perception unless --set "
        "world=/perception= says otherwise. Per run: after capture, rms e_d/0.1 m + rms "
        "e_φ/10° + capture time/T; never captured: 25; plus 2 x (time without a valid "
        "estimate)/T + 2 x (wrong-follow time)/T (T the duration; a failed run costs 100).",
    )
    p.add_argument("scenario", help="shipped scenario name or TOML path")
    p.add_argument(
        "--params", action="append", required=True, metavar="KEY[=LO:HI],...",
        help="dotted keys to tune, comma-separated (repeatable); default bounds "
        "[value/4, value*4] for a positive value, else give LO:HI",
    )  # fmt: skip
    p.add_argument("--seeds", type=_whole, default=3, help="runs per candidate (default: 3)")
    p.add_argument("--generations", type=_whole, default=15, help="default: 15")
    p.add_argument("--population", type=_whole, default=12, help="particles (default: 12)")
    p.set_defaults(func=main_tune_follow)


EXIT_SYSTEM = 1
"""Exit status when the machine failed the run (disk full, no permission): not bad input."""

BAD_INPUT = (UsageError, ConfigError, FisError, CalibrationError, DatasetError, RunFolderError)
"""The errors that are the user's input, reported as one line with exit status 2."""


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``stereotrack`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (
        UsageError,
        ConfigError,
        FisError,
        CalibrationError,
        DatasetError,
        RunFolderError,
    ) as exc:
        print(f"stereotrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except pydantic.ValidationError as exc:  # a parameter given on the command line
        key, reason = describe(exc)
        print(f"stereotrack: error: {key}: {reason}", file=sys.stderr)
        return EXIT_USAGE
    except ControllerError as exc:  # a user's controller raised or returned nonsense mid-run
        print(f"stereotrack: error: {exc}", file=sys.stderr)
        return EXIT_SYSTEM
    except KeyboardInterrupt as exc:  # Ctrl-C outside a run's own handler (start-up, process)
        said = f": {exc}" if str(exc) else ""
        print(f"stereotrack: interrupted{said}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `stereotrack … | head -1`: the reader has what it wanted
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's own flush at exit must not fail again
        return 0
    except OSError as exc:  # the machine's, not the input's: a full disk, a file-size limit
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"stereotrack: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_SYSTEM


if __name__ == "__main__":
    sys.exit(main())
