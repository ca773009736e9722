"""Recorded stereo datasets and processing them offline: the same estimates as a live run.

A dataset is a folder (what ``stereotrack run --dump-images`` writes; any stereo recording can
be laid out so):

```
DATASET/
  calib.yaml          stereo calibration (or another format the folder holds, or --calib)
  left/000000.png …   left images (any OpenCV-readable format; sorted by name)
  right/000000.png …  right images, same names
  timestamps.csv      optional: frame,t
  ground_truth.csv    optional: frame,t,true_x,true_y (the target in the robot frame, metres;
                      datasets written before the rename say target_x,target_y)
  mask/000000.png …   optional: the target's ground-truth mask (non-zero = target), which
                      the ``oracle`` detector needs; simulated datasets have it
```

:func:`process_dataset` runs the perception pipeline over every pair and streams one CSV row
per frame. A bad frame (missing partner, unreadable or truncated image, size mismatch) becomes a
row with ``valid = 0`` and the reason; with ``strict`` the first one raises
:class:`DatasetError` instead.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereotrack.perception.calib import (
    Rectifier,
    StereoCalibration,
    check_image_size,
    load_calibration,
)
from stereotrack.perception.people.appearance import AppearanceParams
from stereotrack.perception.people.frames import PeopleFrames
from stereotrack.perception.people.pipeline import PeoplePipelineParams
from stereotrack.perception.people.track import IdentityParams, PeopleTracker, TrackerParams
from stereotrack.perception.stereo.pipeline import Estimate, PipelineConfig, StereoPipeline

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp"}
OUTPUT_COLUMNS = (
    "frame", "t", "est_x", "est_y", "range", "bearing", "valid", "reason", "n_pixels",
    "sigma_range", "surface_x", "surface_y", "disparity", "detector",
)  # fmt: skip
"""process output: estimates in the robot frame [m], bearing [rad, REP-103 left-positive];
err_x, err_y (estimate − ground truth) follow when the dataset has ground truth."""


class DatasetError(ValueError):
    """A dataset problem, as one line naming the file and what is wrong."""


@dataclass(frozen=True)
class FramePair:
    index: int
    name: str
    left: Path | None
    right: Path | None


def _images(folder: Path) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES}


def _read_table(
    path: Path, columns: tuple[str, ...], increasing: str | None = None
) -> dict[int, tuple[float, ...]]:
    """A CSV with a header naming at least ``columns`` (first is the int frame index, the rest
    finite numbers). A frame listed twice is refused (it would take another row's values), and
    so is a column named by ``increasing`` that does not rise strictly with the frame, and a
    row with more cells than the header names (its cells would not be where the header says).
    A UTF-8 byte-order mark (spreadsheets write one) and spaces after the commas are skipped.
    """
    if not path.exists():
        return {}
    if not path.is_file():
        raise DatasetError(f"{path}: not a file")
    out: dict[int, tuple[float, ...]] = {}
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f, skipinitialspace=True)
            names = [n.strip() for n in reader.fieldnames or []]
            reader.fieldnames = names
            missing = [c for c in columns if c not in names]
            if missing:
                raise DatasetError(f"{path}: missing column(s) {', '.join(missing)}")
            for line, row in enumerate(reader, start=2):
                if None in row:
                    raise DatasetError(
                        f"{path}: line {line}: more cells than the {len(names)} columns of the "
                        "header"
                    )
                try:
                    frame = int(row[columns[0]])
                    values = tuple(float(row[c]) for c in columns[1:])
                except (TypeError, ValueError):
                    raise DatasetError(f"{path}: line {line}: not a number") from None
                if not all(math.isfinite(v) for v in values):
                    raise DatasetError(f"{path}: line {line}: not a finite number")
                if frame in out:
                    raise DatasetError(f"{path}: line {line}: frame {frame} listed twice")
                out[frame] = values
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text CSV file (not UTF-8)") from None
    except csv.Error as exc:
        raise DatasetError(f"{path}: not a CSV file: {exc}") from None
    if increasing is not None and out:
        col = columns.index(increasing) - 1
        frames = sorted(out)
        for a, b in itertools.pairwise(frames):
            if not out[b][col] > out[a][col]:
                raise DatasetError(
                    f"{path}: {increasing} of frame {b} ({out[b][col]:g}) is not after "
                    f"frame {a}'s ({out[a][col]:g}); times must rise with the frame"
                )
    return out


def _truth_columns(root: Path) -> tuple[str, ...]:
    """ground_truth.csv's columns: ``true_x, true_y`` (the robot-frame names trajectory.csv
    uses); datasets written before the rename call them ``target_x, target_y``."""
    path = root / "ground_truth.csv"
    if path.is_file():
        with open(path, newline="", encoding="utf-8-sig", errors="replace") as f:
            header = [n.strip() for n in next(csv.reader(f), [])]  # not text: _read_table says so
        if "true_x" not in header and "target_x" in header:
            return ("frame", "t", "target_x", "target_y")
    return ("frame", "t", "true_x", "true_y")


def read_pair(left_path: Path, right_path: Path, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Two images as RGB uint8 of one size; DatasetError naming the file (or ``label``)."""
    images = []
    for path in (left_path, right_path):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise DatasetError(f"{path}: unreadable or truncated image")
        images.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    left, right = images
    if left.shape != right.shape:
        raise DatasetError(
            f"{label}: size mismatch (left {left.shape[1]}x{left.shape[0]}, "
            f"right {right.shape[1]}x{right.shape[0]})"
        )
    return left, right


class Dataset:
    """A recorded stereo dataset folder (see the module doc)."""

    def __init__(self, root: str | Path, calib: str | Path | None = None) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: no such dataset folder")
        left, right = _images(self.root / "left"), _images(self.root / "right")
        if not left and not right:
            hint = ""
            if (self.root / "frames" / "left").is_dir():
                hint = f" (a run's images are in {self.root / 'frames'}: process that folder)"
            raise DatasetError(f"{self.root}: no images in left/ and right/{hint}")
        for side, images in (("left", left), ("right", right)):  # every frame would be bad
            if not images:
                folder = self.root / side
                what = "no such folder"
                if folder.is_dir():
                    what = "no images in it"
                elif folder.exists():
                    what = "a file, not a folder"
                raise DatasetError(f"{folder}: {what}; a dataset holds its pairs in left/, right/")
        names = sorted(set(left) | set(right))
        self.pairs = [FramePair(i, n, left.get(n), right.get(n)) for i, n in enumerate(names)]
        self.masks = _images(self.root / "mask")
        calib_path = Path(calib) if calib is not None else self.root / "calib.yaml"
        if calib is None and not calib_path.exists():
            calib_path = self.root
        self.calib: StereoCalibration = load_calibration(calib_path)
        self.timestamps = {k: v[0] for k, v in _read_table(
            self.root / "timestamps.csv", ("frame", "t"), increasing="t").items()}  # fmt: skip
        self.ground_truth = _read_table(
            self.root / "ground_truth.csv", _truth_columns(self.root), increasing="t"
        )

    def __len__(self) -> int:
        return len(self.pairs)

    def frame_index(self, pair: FramePair) -> int:
        """The frame number: the image name if it is a number, else the position."""
        return int(pair.name) if pair.name.isdigit() else pair.index

    def mask(self, pair: FramePair) -> np.ndarray | None:
        """The ground-truth mask of a frame (bool), or None if the dataset has none for it."""
        path = self.masks.get(pair.name)
        if path is None:
            return None
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise DatasetError(f"{path}: unreadable or truncated mask")
        return img > 0

    def load(self, pair: FramePair) -> tuple[np.ndarray, np.ndarray]:
        """Both images as RGB uint8; DatasetError with the reason for a bad frame."""
        if pair.left is None or pair.right is None:
            side = "left" if pair.left is None else "right"
            raise DatasetError(f"frame {pair.name}: missing {side} image")
        left, right = read_pair(pair.left, pair.right, f"frame {pair.name}")
        w, h = self.calib.image_size
        if (left.shape[1], left.shape[0]) != (w, h):
            raise DatasetError(
                f"frame {pair.name}: image size {left.shape[1]}x{left.shape[0]} contradicts "
                f"the calibration's {w}x{h}"
            )
        return left, right


CAMERA_AT_ORIGIN = np.array(
    [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
"""The mount pose assumed when a dataset records none: the camera at the robot's origin,
looking along x (its X axis to the robot's right, Y down)."""


FRAME_RATE = 30.0
"""[Hz] the frame rate assumed where a dataset gives no time for a frame (people tracking)."""


class PeopleTarget:
    """Offline people perception behind the single-target pipeline's interface
    (``process --detector people``): everyone found from geometry, tracked and the person
    followed chosen and kept as in the loop (:class:`~.people.frames.PeopleFrames`, the
    loop's default tracker); each frame's :class:`Estimate` is the followed person's, its
    ``reason`` the tracker's state. A recording has no odometry here, so the camera is taken
    as standing still: a camera that moved makes the tracks' velocities the people's motion
    plus its own, and the tracker's gates may then lose people who walk steadily."""

    def __init__(
        self, K: np.ndarray, baseline: float, T_robot_cam: np.ndarray, params: PeoplePipelineParams
    ) -> None:
        self.frames = PeopleFrames(
            K, baseline, T_robot_cam, params,
            PeopleTracker(TrackerParams(), IdentityParams(), AppearanceParams()),
            AppearanceParams(),
        )  # fmt: skip
        self._t = -math.inf
        self._n = 0

    def reset(self) -> None:
        """A frame could not be read: the tracks coast over it."""

    def process(self, left, right, mask=None, t: float | None = None) -> Estimate:
        """One rectified pair at time t [s] (None: the frame's number over :data:`FRAME_RATE`;
        a time before the previous frame's is taken as the previous)."""
        t = self._n / FRAME_RATE if t is None else t
        self._n += 1
        self._t = max(self._t, t)
        people = self.frames.step(left, right, self._t)
        target = people.target
        if not target.valid:
            return Estimate(False, people.state, detector="people")
        det = self.frames.target_detection()
        if det is None:  # coasting: the track's prediction, no pixels of its own
            return Estimate(True, people.state, target.x, target.y, detector="people")
        return Estimate(
            True, people.state, target.x, target.y, det.surface_x, det.surface_y,
            det.disparity, det.sigma_range, int(np.count_nonzero(det.detection.mask)),
            "people", det.box,
        )  # fmt: skip


def pipeline_for(
    rectifier: Rectifier,
    calib: StereoCalibration,
    cfg: PipelineConfig,
    people: PeoplePipelineParams | None = None,
):
    """A pipeline on a calibration's rectified geometry, through its recorded mount pose
    (``T_robot_cam``, footprint frame) or :data:`CAMERA_AT_ORIGIN`; with ``people``, the
    people pipeline and tracker (:class:`PeopleTarget`) instead of ``cfg``'s detector.

    The pipeline triangulates in the *rectified* left frame, which ``stereoRectify`` turned by
    R1 from the left camera's own (``X_rect = R1·X_cam``): the mount pose is composed with
    R1ᵀ, so that a real calibration (R1 ≠ I) puts the estimates where the camera sees them."""
    T = calib.T_robot_cam if calib.T_robot_cam is not None else CAMERA_AT_ORIGIN
    if not np.array_equal(calib.R1, np.eye(3)):
        unrotate = np.eye(4)
        unrotate[:3, :3] = np.asarray(calib.R1).T
        T = T @ unrotate
    K = np.array([[rectifier.focal_px, 0, rectifier.cx], [0, rectifier.focal_px, rectifier.cy],
                  [0, 0, 1.0]])  # fmt: skip
    if people is not None:
        if rectifier.doffs != 0:
            raise DatasetError(
                f"detector 'people': needs a zero-disparity rectification (doffs = 0), the "
                f"calibration has doffs = {rectifier.doffs:g} px"
            )
        return PeopleTarget(K, rectifier.baseline, T, people)
    return StereoPipeline(K, rectifier.baseline, T, cfg, doffs=rectifier.doffs)


@dataclass(frozen=True)
class FrameJob:
    """One frame to process: its number and time cell, how to load its pair (raising
    DatasetError for a bad frame), its ground-truth mask loader (oracle detector) and truth
    (x, y) in the robot frame [m] (None: unknown), and extra cells for ``extra_columns``."""

    frame: int
    t: str
    load: Callable[[], tuple[np.ndarray, np.ndarray]]
    mask: Callable[[], np.ndarray | None] | None = None
    truth: tuple[float, float] | None = None
    extra: tuple[str, ...] = ()


def process_frames(
    jobs: Iterable[FrameJob],
    calib: StereoCalibration,
    cfg: PipelineConfig,
    out_csv: Path,
    *,
    has_gt: bool,
    extra_columns: tuple[str, ...] = (),
    strict: bool = False,
    people: PeoplePipelineParams | None = None,
) -> dict[str, int]:
    """Estimate the target in every frame pair (rectified with ``calib``; with ``people``, the
    person followed among everyone: :class:`PeopleTarget`); stream one row per
    job to ``out_csv``: :data:`OUTPUT_COLUMNS`, then ``err_x, err_y`` when ``has_gt``, then
    ``extra_columns``. Returns counts: ``frames``, ``valid``, ``bad``, and with ground truth
    ``accuracy`` (:func:`accuracy`, or None without a valid frame that has truth).

    The rows go to ``NAME.partial.csv`` beside ``out_csv``, renamed to ``out_csv`` once every
    job is done: an output that stopped early (``--strict``'s bad frame, Ctrl-C) says so by its
    name, and an earlier ``out_csv`` is kept until the new one is whole."""
    rectifier = Rectifier(calib)
    pipeline = pipeline_for(rectifier, calib, cfg, people)
    columns = OUTPUT_COLUMNS + (("err_x", "err_y") if has_gt else ()) + extra_columns
    partial = out_csv.with_name(f"{out_csv.stem}.partial{out_csv.suffix}")
    try:
        counts = _stream_rows(jobs, rectifier, pipeline, cfg, partial, columns, has_gt, strict)
    except DatasetError as exc:
        raise DatasetError(f"{exc} (the rows before it are in {partial})") from None
    except KeyboardInterrupt:
        raise KeyboardInterrupt(f"the rows so far are in {partial}") from None
    os.replace(partial, out_csv)
    return counts


def _seconds(t: str) -> float | None:
    """A job's time cell as seconds for the pipeline's motion test (None when unknown)."""
    try:
        value = float(t)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def accuracy(errors: list[tuple[float, float, float, float]]) -> dict[str, float] | None:
    """The estimates' accuracy against ground truth, from (est_x, est_y, true_x, true_y) [m]
    of the valid frames (robot frame): ``n``, ``range_bias`` and ``range_rmse`` [m] (estimated
    minus true range, as a run's ``perception`` block), ``position_rmse`` [m] (the distance
    between estimate and truth) and ``bearing_rmse_deg``; None for no frames."""
    if not errors:
        return None
    ex, ey, tx, ty = np.asarray(errors, dtype=float).T
    dr = np.hypot(ex, ey) - np.hypot(tx, ty)
    db = np.angle(np.exp(1j * (np.arctan2(ey, ex) - np.arctan2(ty, tx))))
    return {
        "n": float(len(dr)),
        "range_bias": float(np.mean(dr)),
        "range_rmse": float(np.sqrt(np.mean(dr**2))),
        "position_rmse": float(np.sqrt(np.mean((ex - tx) ** 2 + (ey - ty) ** 2))),
        "bearing_rmse_deg": float(np.degrees(np.sqrt(np.mean(db**2)))),
    }


def _stream_rows(jobs, rectifier, pipeline, cfg, path, columns, has_gt, strict) -> dict:
    counts: dict = {"frames": 0, "valid": 0, "bad": 0}
    truth: list[tuple[float, float, float, float]] = []
    with open(path, "w", newline="\n", encoding="utf-8") as f:
        f.write(",".join(columns) + "\n")
        for job in jobs:
            counts["frames"] += 1
            try:
                left, right = job.load()
                truth_mask = None
                if cfg.detector == "oracle":
                    truth_mask = job.mask() if job.mask is not None else None
                    if truth_mask is None:
                        raise DatasetError(f"frame {job.frame}: no ground-truth mask")
            except DatasetError as exc:
                if strict:
                    raise
                counts["bad"] += 1
                pipeline.reset()
                reason = str(exc).replace(",", ";")
                cells = [str(job.frame), job.t, *["nan"] * 4, "0", reason, "0",
                         *["nan"] * 4, ""]  # fmt: skip
                cells += ["nan", "nan"] if has_gt else []
                f.write(",".join([*cells, *job.extra]) + "\n")
                f.flush()
                continue
            left, right = rectifier.rectify(left, right)
            est = pipeline.process(left, right, truth_mask, t=_seconds(job.t))
            counts["valid"] += int(est.valid)
            cells = [
                str(job.frame), job.t, _g(est.x), _g(est.y), _g(est.range), _g(est.bearing),
                str(int(est.valid)), est.reason, str(est.n_pixels), _g(est.sigma_range),
                _g(est.surface_x), _g(est.surface_y), _g(est.disparity), est.detector,
            ]  # fmt: skip
            if has_gt:
                gt = job.truth
                if gt is None:
                    cells += ["nan", "nan"]
                else:
                    cells += [_g(est.x - gt[0]), _g(est.y - gt[1])]
                    if est.valid:
                        truth.append((est.x, est.y, gt[0], gt[1]))
            f.write(",".join([*cells, *job.extra]) + "\n")
            f.flush()
    if has_gt:
        counts["accuracy"] = accuracy(truth)
    return counts


def process_dataset(
    dataset: Dataset,
    cfg: PipelineConfig,
    out_csv: Path,
    *,
    strict: bool = False,
    progress: Callable[[Iterator], Iterator] | None = None,
    people: PeoplePipelineParams | None = None,
) -> dict[str, int]:
    """Estimate the target in every frame pair (with ``people``: the person followed among
    everyone, :class:`PeopleTarget`); stream rows to ``out_csv``.

    Returns counts: ``frames``, ``valid``, ``bad`` (frames that could not be read), and
    ``accuracy`` when the dataset has ground truth (see :func:`process_frames`).
    """
    if cfg.detector == "oracle" and not dataset.masks:
        raise DatasetError(
            f"{dataset.root}: detector 'oracle' needs ground-truth masks in mask/ (datasets "
            "written by run --dump-images have them)"
        )
    _check_calibration_size(dataset)
    pairs = dataset.pairs if progress is None else progress(dataset.pairs)

    def jobs() -> Iterator[FrameJob]:
        for pair in pairs:
            frame = dataset.frame_index(pair)
            gt = dataset.ground_truth.get(frame)
            yield FrameJob(
                frame=frame,
                t=_g(dataset.timestamps.get(frame, math.nan)),
                load=lambda pair=pair: dataset.load(pair),
                mask=lambda pair=pair: dataset.mask(pair),
                truth=None if gt is None else (gt[1], gt[2]),
            )

    return process_frames(
        jobs(), dataset.calib, cfg, out_csv, has_gt=bool(dataset.ground_truth), strict=strict,
        people=people,
    )  # fmt: skip


def _check_calibration_size(dataset: Dataset) -> None:
    """A calibration whose image size contradicts the recorded images is refused up front
    (CalibrationError, exit 2), not frame by frame: the first readable left image decides."""
    for pair in dataset.pairs:
        if pair.left is None:
            continue
        img = cv2.imread(str(pair.left), cv2.IMREAD_UNCHANGED)
        if img is not None:
            check_image_size(dataset.calib, (img.shape[1], img.shape[0]), str(pair.left))
            return


def _g(x: float) -> str:
    return f"{x:.12g}"
